"""ReachEnv in gymnax 1.1's protocol: dmarl_jax.make, the automatic reset
and final_observation, the spaces, the continuous observation against NumPy,
and gymnax's own LogWrapper and FlattenObservationWrapper driving 64 envs."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnax.environments import spaces as gx_spaces
from gymnax.wrappers.purerl import FlattenObservationWrapper, LogWrapper

import dmarl_jax
from dmarl_jax import config as C
from dmarl_jax.core import spaces
from dmarl_jax.core.env import EnvState
from dmarl_jax.core.kinematics import position_single
from dmarl_jax.core.robots import reach_bound


@pytest.mark.parametrize("name", C.shipped())
def test_make_builds_every_shipped_config(name):
    env, params = dmarl_jax.make(name)
    cfg = C.load(name)
    assert env.name == name and env.default_params is params
    J = C.n_joints(cfg)
    assert env.num_actions == len(cfg["actions"]["increments"])
    assert env.action_space(params).shape == (J,)
    assert env.observation_space(params).shape == (J,)
    obs, state = env.reset(jax.random.key(0))
    assert obs.shape == (J,) and bool(env.observation_space(params).contains(obs))
    assert int(state.time) == 0


def test_make_takes_overrides_per_section_or_dotted_and_names_bad_ones():
    env, p = dmarl_jax.make("paper_planar", env={"tolerance": 0.5}, **{"reward.beta": 2.0})
    assert float(p.tolerance) == 0.5 and float(p.reward.goal_beta) == 2.0
    with pytest.raises(C.ConfigError, match="env.tolerans"):
        dmarl_jax.make("paper_planar", env={"tolerans": 0.5})
    with pytest.raises(C.ConfigError, match="env.tolerance"):
        dmarl_jax.make("paper_planar", env={"tolerance": -1.0})
    with pytest.raises(C.ConfigError, match="neither a section"):
        dmarl_jax.make("paper_planar", tolerance=0.5)
    with pytest.raises(ValueError, match="no default params"):
        type(env)(env.spec).reset(jax.random.key(0))


def _planar(**over):
    return dmarl_jax.make("paper_planar", env={"max_steps": 5, **over})


def test_step_resets_at_the_step_limit_and_hands_back_the_final_observation():
    env, p = _planar()
    _, st = env.reset(jax.random.key(0))
    st = st._replace(t=jnp.int32(4))
    act = jnp.asarray([4, 4, 4])
    key = jax.random.key(7)
    obs, new, r, term, trunc, info = env.step(key, st, act)
    obs_raw, _stepped, r_raw, _term_raw, _raw_info = env.step_env(None, st, act, p)
    assert bool(trunc) and not bool(term) and bool(info["truncated"])
    np.testing.assert_array_equal(np.asarray(info["final_observation"]), np.asarray(obs_raw))
    assert float(r) == float(r_raw)
    obs_reset, fresh = env.reset_env(jax.random.split(key)[1], p)
    np.testing.assert_array_equal(np.asarray(obs), np.asarray(obs_reset))
    np.testing.assert_array_equal(np.asarray(new.goal), np.asarray(fresh.goal))
    assert int(new.t) == 0 and not np.array_equal(np.asarray(new.goal), np.asarray(st.goal))


def test_step_resets_at_the_goal_and_goes_on_elsewhere():
    env, p = _planar(tolerance=100.0)
    _, st = env.reset(jax.random.key(0))
    obs, new, _, term, trunc, info = env.step(jax.random.key(1), st, jnp.asarray([2, 2, 2]))
    assert bool(term) and not bool(trunc) and int(new.t) == 0
    assert float(env.discount(env.step_env(None, st, jnp.asarray([2, 2, 2]), p)[1], p)) == 0.0
    env, p = _planar()
    _, st = env.reset(jax.random.key(0))
    obs, new, _, term, trunc, info = env.step(jax.random.key(1), st, jnp.asarray([4, 0, 2]))
    assert not bool(term | trunc) and int(new.t) == 1
    np.testing.assert_array_equal(np.asarray(obs), np.asarray(info["final_observation"]))
    np.testing.assert_array_equal(np.asarray(new.goal), np.asarray(st.goal))
    assert not bool(env.is_terminal(new, p)) and float(env.discount(new, p)) == 1.0
    np.testing.assert_array_equal(np.asarray(env.get_obs(new, p)), np.asarray(obs))


@pytest.mark.parametrize("name", ["paper_planar", "paper_scara", "puma560"])
def test_the_continuous_observation_against_numpy(name):
    env, p = dmarl_jax.make(name, observation={"kind": "continuous"})
    J = env.spec.n_joints
    space = env.observation_space(p)
    assert isinstance(space, gx_spaces.Box) and space.shape == (2 * J + 9,)
    rng = np.random.default_rng(0)
    robot = jax.tree.map(np.asarray, p.robot)
    _, st = env.reset(jax.random.key(3))
    for _ in range(5):
        q = rng.uniform(robot.lower, robot.upper).astype(np.float32)
        state = EnvState(q=jnp.asarray(q), goal=st.goal, t=jnp.int32(0))
        got = np.asarray(env.get_obs(state, p), np.float64)
        pos = np.asarray(position_single(p.robot, jnp.asarray(q)), np.float64)
        goal = np.asarray(st.goal, np.float64)
        reach = reach_bound(robot)
        travel = 2 * (q - robot.lower) / np.maximum(robot.upper - robot.lower, 1e-12) - 1
        joints = np.stack(
            [np.where(robot.prismatic, travel, np.cos(q)), np.where(robot.prismatic, 0.0, np.sin(q))], -1
        ).ravel()
        want = np.concatenate([joints, pos / reach, goal / reach, (goal - pos) / reach])
        np.testing.assert_allclose(got, want, atol=2e-6)
        assert bool(space.contains(jnp.asarray(got, jnp.float32)))


def test_the_spaces_sample_what_they_contain():
    a = spaces.MultiDiscrete([5, 3, 2])
    x = jax.vmap(a.sample)(jax.random.split(jax.random.key(0), 2000))
    assert x.shape == (2000, 3) and x.dtype == jnp.int32
    np.testing.assert_array_equal(np.asarray(x).max(0), [4, 2, 1])
    np.testing.assert_array_equal(np.asarray(x).min(0), [0, 0, 0])
    assert bool(a.contains(jnp.asarray([4, 2, 1]))) and not bool(a.contains(jnp.asarray([5, 0, 0])))
    assert not bool(a.contains(jnp.asarray([1, 1])))
    b = spaces.Box(-1.0, 2.0, (4,))
    y = b.sample(jax.random.key(1))
    assert bool(b.contains(y)) and not bool(b.contains(y + 3.0))
    with pytest.raises(ValueError, match="nvec"):
        spaces.MultiDiscrete([3, 0])


def test_gymnax_wrappers_drive_64_envs_for_thousands_of_steps():
    """LogWrapper over FlattenObservationWrapper, vmapped over 64 envs for
    2,000 random steps: every completed episode's length and return agree
    with the steps and rewards counted here, no episode outlives the step
    limit, and every observation lies in the space."""
    env, p = dmarl_jax.make("paper_planar", observation={"kind": "continuous"}, env={"max_steps": 60, "tolerance": 3.0})
    wrapped = LogWrapper(FlattenObservationWrapper(env))
    space = wrapped.observation_space(p)
    assert isinstance(space, gx_spaces.Box) and space.shape == (15,)
    n = 64
    _, st = jax.vmap(wrapped.reset, in_axes=(0, None))(jax.random.split(jax.random.key(0), n), p)

    def body(carry, key):
        st, ret, length = carry
        k_act, k_step = jax.random.split(key)
        act = jax.vmap(env.action_space(p).sample)(jax.random.split(k_act, n))
        obs, st, r, term, trunc, info = jax.vmap(wrapped.step, in_axes=(0, 0, 0, None))(
            jax.random.split(k_step, n), st, act, None
        )
        ret, length = ret + r, length + 1
        done = term | trunc
        out = (
            done,
            info["returned_episode_lengths"],
            info["returned_episode_returns"],
            length,
            ret,
            jax.vmap(space.contains)(obs),
            term & trunc,
        )
        return (st, jnp.where(done, 0.0, ret), jnp.where(done, 0, length)), out

    init = (st, jnp.zeros(n), jnp.zeros(n, jnp.int32))
    _, (done, lens, rets, my_len, my_ret, inside, both) = jax.jit(
        lambda c: jax.lax.scan(body, c, jax.random.split(jax.random.key(1), 2000))
    )(init)
    done = np.asarray(done)
    assert done.sum() > 500 and np.asarray(inside).all() and not np.asarray(both).any()
    np.testing.assert_array_equal(np.asarray(lens)[done], np.asarray(my_len)[done])
    np.testing.assert_allclose(np.asarray(rets)[done], np.asarray(my_ret)[done], rtol=1e-5, atol=1e-3)
    assert np.asarray(lens)[done].max() == 60
