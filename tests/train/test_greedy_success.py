"""The greedy controller's success rule is the env's: a goal within the
tolerance at the start ends the episode with no step only where the reward
kind's success rule holds there (the authors' kind: also the elbow at or
above 0), and an episode succeeds on the step limit's own step."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from builders import build, tiny

from dmarl_jax.core.env import EnvState, ReachEnv
from dmarl_jax.core.kinematics import position_single
from dmarl_jax.train import greedy


def _scara_authors():
    return build(
        tiny(
            {"robot.name": "scara", "observation.joint_bins": 2, "reward.kind": "authors"},
            env={"tolerance": 1.0, "max_steps": 6},
        )
    )


@pytest.mark.parametrize("q_elbow, holds", [(0.3, True), (0.0, True), (-0.3, False)])
def test_a_start_within_the_tolerance_succeeds_at_once_only_where_the_elbow_condition_holds(q_elbow, holds):
    spec, p = _scara_authors()
    q0 = jnp.asarray(p.env.robot.home).at[1].set(jnp.float32(q_elbow))
    goal = position_single(p.env.robot, q0)  # the tool is at the goal: d = 0
    q = jnp.zeros(spec.table_shape)
    out = greedy.rollouts(spec)(q, p.env, goal[None], q0[None], jax.random.split(jax.random.key(0), 1))
    env = ReachEnv(spec.env)
    assert bool(env.evaluate(EnvState(q=q0, goal=goal, t=jnp.int32(0)), p.env).terminated) == holds
    if holds:
        assert out.steps.tolist() == [0] and out.success.tolist() == [True]
    else:
        assert int(out.steps[0]) >= 1
        end = EnvState(q=jnp.asarray(out.q_final[0]), goal=goal, t=out.steps[0])
        assert bool(out.success[0]) == bool(env.evaluate(end, p.env).terminated)


def test_a_greedy_episode_succeeds_on_the_step_limits_own_step():
    """One action (+1 x step on every joint): the path is known, and a goal
    where the tool is after s steps is reached at step s; with the limit L:
    s = L succeeds in L steps, s = L + 1 fails in L, s = L - 1 succeeds in L - 1."""
    L = 5
    spec, p = build(
        tiny(
            env={"max_steps": L, "tolerance": 1e-3},
            actions={"increments": [1.0], "step": 0.15},
            observation={"joint_bins": 0},
        )
    )
    home = np.asarray(p.env.robot.home, np.float32)
    at = lambda s: np.asarray(position_single(p.env.robot, jnp.asarray(home + 0.15 * s, jnp.float32)))
    reach = [L, L + 1, L - 1]
    goals = jnp.asarray(np.stack([at(s) for s in reach]))
    q = jnp.zeros(spec.table_shape)
    out = greedy.rollouts(spec)(
        q, p.env, goals, jnp.broadcast_to(jnp.asarray(home), (3, 3)), jax.random.split(jax.random.key(1), 3)
    )
    assert out.steps.tolist() == [L, L, L - 1]
    assert out.success.tolist() == [True, False, True]
