"""The joints as agents in a PettingZoo ParallelEnv: PettingZoo's own
parallel_api_test on three shipped arms, the episode's end for every agent
at once, seeding, the numpy values against the multi-agent env's, the
refused actions and the rendering."""

import jax
import numpy as np
import pytest

pytest.importorskip("pettingzoo")
from gymnasium import spaces as gym_spaces
from pettingzoo.test import parallel_api_test

import dmarl_jax
from dmarl_jax.interop.pettingzoo_env import ReachParallelEnv


@pytest.mark.slow  # three arms' compiles and a thousand steps each (seconds)
@pytest.mark.parametrize("name", ["paper_planar", "paper_scara", "puma560"])
def test_pettingzoos_parallel_api_test_passes(name):
    env = dmarl_jax.parallel_env(name)
    assert isinstance(env, ReachParallelEnv) and env.possible_agents == env.env.agents
    parallel_api_test(env, num_cycles=1000)


def test_parallel_api_test_passes_with_continuous_observations_and_short_episodes():
    parallel_api_test(dmarl_jax.parallel_env("paper_scara", env={"max_steps": 20}, observation={"kind": "continuous"}))


def _env(**over):
    return dmarl_jax.parallel_env("paper_planar", env={"max_steps": 6, **over})


def test_spaces_are_gymnasiums_one_object_per_agent():
    env = _env()
    for a in env.possible_agents:
        assert env.action_space(a) is env.action_space(a)
        assert env.action_space(a) == gym_spaces.Discrete(5)
        sp = env.observation_space(a)
        assert isinstance(sp, gym_spaces.Box) and sp.shape == (1,) and sp.dtype == np.int32
        assert int(sp.high[0]) == env.env.env.spec.n_states - 1


def test_an_episode_ends_for_every_agent_at_the_step_limit_and_step_then_needs_a_reset():
    env = _env()
    obs, infos = env.reset(seed=3)
    assert env.agents == env.possible_agents and set(obs) == set(infos) == set(env.agents)
    for t in range(6):
        assert env.agents == env.possible_agents
        obs, rew, term, trunc, info = env.step({a: 2 for a in env.agents})
        assert len(set(rew.values())) == 1 and isinstance(rew["joint_0"], float)
        assert all(trunc.values()) == (t == 5) and not any(term.values())
        assert set(info["joint_1"]) == {"distance", "success"}
    assert env.agents == []
    with pytest.raises(RuntimeError, match="call reset"):
        env.step({})


def test_the_values_are_the_multi_agent_envs_and_a_seed_repeats_the_goals():
    env = _env()
    ma = env.env
    obs, _ = env.reset(seed=11)
    key = jax.random.split(jax.random.key(11))[1]
    obs_ma, st = ma.reset(key)
    np.testing.assert_array_equal(np.asarray(env.state.goal), np.asarray(st.goal))
    for a in ma.agents:
        assert isinstance(obs[a], np.ndarray) and obs[a].dtype == np.int32
        np.testing.assert_array_equal(obs[a], np.asarray(obs_ma[a]))
    acts = {"joint_0": 4, "joint_1": np.int64(0), "joint_2": np.array([1])}
    obs, rew, _, _, info = env.step(acts)
    obs_ma, st, r, _, i = jax.jit(ma.step_env)(
        jax.random.key(0), st, {a: np.int32(np.asarray(v).reshape(())) for a, v in acts.items()}
    )
    np.testing.assert_array_equal(np.asarray(env.state.q), np.asarray(st.q))
    assert rew["joint_2"] == float(r["joint_2"]) and info["joint_0"]["distance"] == float(i["distance"][0])
    goals = []
    for seed in (11, None, 11, None):
        env.reset(seed=seed)
        goals.append(np.asarray(env.state.goal))
    np.testing.assert_array_equal(goals[0], goals[2])
    np.testing.assert_array_equal(goals[1], goals[3])
    assert not np.array_equal(goals[0], goals[1])


def test_bad_actions_are_refused_naming_the_agent():
    env = _env()
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions\['joint_1'\] must be in 0 \.\. 4, got 5"):
        env.step({"joint_0": 0, "joint_1": 5, "joint_2": 0})
    with pytest.raises(ValueError, match=r"actions\['joint_2'\] must be one integer"):
        env.step({"joint_0": 0, "joint_1": 0, "joint_2": 0.5})
    with pytest.raises(ValueError, match="one entry per live agent"):
        env.step({"joint_0": 0})
    with pytest.raises(ValueError, match="render_mode"):
        dmarl_jax.parallel_env("paper_planar", render_mode="human")


def test_rgb_array_renders_the_arm():
    env = dmarl_jax.parallel_env("paper_planar", render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8 and img.std() > 0
    assert dmarl_jax.parallel_env("paper_planar").render() is None
