"""Greedy rollouts of tables: the architecture's greedy read, a goal within
the tolerance at the start, chained goals and recorded paths."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from builders import build, tiny

from dmarl_jax.core.kinematics import position_single
from dmarl_jax.train import greedy


def test_greedy_actions_first_max_and_random_ties():
    spec, _ = build(tiny({"observation.joint_bins": 0, "actions.increments": [-1.0, 0.0, 1.0, 2.0]}))
    q = jnp.zeros((3, 27, 4)).at[0, 0].set(jnp.asarray([0.0, 3.0, 3.0, 1.0])).at[1, 0].set(-1.0)
    obs = jnp.zeros(3, jnp.int32)
    words = jnp.zeros(3, jnp.uint32)
    assert greedy.greedy_actions(spec, q, obs, words, "first").tolist() == [1, 0, 0]  # first of the maxima
    ws = jax.random.bits(jax.random.key(0), (256, 3), jnp.uint32)
    picks = np.asarray(jax.vmap(lambda w: greedy.greedy_actions(spec, q, obs, w, "random"))(ws))
    assert set(picks[:, 0].tolist()) == {1, 2}  # only maximal actions, both of them
    assert set(picks[:, 1].tolist()) == {0, 1, 2, 3}


def test_centralized_greedy_reads_the_joint_action():
    spec, _ = build(tiny({"agent.architecture": "centralized", "observation.joint_bins": 0}))
    q = jnp.zeros((1, 27, 125)).at[0, 13, 1 + 2 * 5 + 4 * 25].set(1.0)
    acts = greedy.greedy_actions(spec, q, jnp.full(3, 13, jnp.int32), jnp.zeros(4, jnp.uint32))
    assert acts.tolist() == [1, 2, 4]


def test_goal_within_tolerance_takes_no_step_and_paths_chain():
    spec, p = build(tiny({"env.tolerance": 1.0, "env.max_steps": 6}))
    home = p.env.robot.home
    goal = np.asarray(position_single(p.env.robot, home))[None] + np.float32([[0.5, 0, 0]])
    q = jnp.zeros(spec.table_shape)
    keys = jax.random.split(jax.random.key(0), 1)
    out = greedy.rollouts(spec)(q, p.env, jnp.asarray(goal), home[None], keys)
    assert out.steps.tolist() == [0] and out.success.tolist() == [True]
    goals = greedy.sample_goals(spec, p.env, jax.random.key(5), 3)
    run = greedy.rollouts(spec, record=True, chained=True)(q, p.env, goals, home, jax.random.split(keys[0], 3))
    assert run.path.shape == (3, 7, 3)
    for i in range(3):
        n = int(run.steps[i])
        assert not np.isnan(run.path[i, : n + 1]).any() and np.isnan(run.path[i, n + 1 :]).all()
        np.testing.assert_array_equal(run.path[i, n], run.q_final[i])
        if i:  # each episode starts where the last one ended
            np.testing.assert_array_equal(run.path[i, 0], run.q_final[i - 1])
    with pytest.raises(ValueError, match="tie_break"):
        greedy.rollouts(spec, tie_break="last")(
            q, p.env, goals, jnp.broadcast_to(home, (3, 3)), jax.random.split(keys[0], 3)
        )
