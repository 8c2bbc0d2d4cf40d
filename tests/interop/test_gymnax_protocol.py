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
from dmarl_jax.config import grids
from dmarl_jax.core import protocol, spaces
from dmarl_jax.core.env import EnvState
from dmarl_jax.core.kinematics import position_single
from dmarl_jax.core.robots import reach_bound
from dmarl_jax.interop.make import config_of, env_of


@pytest.mark.parametrize("name", C.shipped())
def test_make_builds_every_shipped_config(name):
    cfg = C.load(name)
    if grids.count(cfg) > 1:
        with pytest.raises(C.ConfigError) as err:
            dmarl_jax.make(name)
        assert str(err.value).startswith(f"{name}: the config has a [sweep] of {grids.count(cfg):,} settings")
        return
    env, params = dmarl_jax.make(name)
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


def test_a_config_with_a_sweep_is_refused_in_one_line_pointing_to_the_sweep_command(tmp_path):
    with pytest.raises(C.ConfigError) as err:
        dmarl_jax.make("smoke", env={"tolerance": 3.0})
    msg = str(err.value)
    assert msg == (
        "smoke: the config has a [sweep] of 4 settings, and an env takes one setting; run the sweep with "
        "python -m dmarl_jax.sweep --config smoke, or give a config without [sweep]"
    )
    # env_of refuses it too (the PPO command builds its env through it).
    with pytest.raises(C.ConfigError, match=r"^smoke: the config has a \[sweep\] of 4 settings"):
        env_of(C.load("smoke"), "smoke")
    # A sweep of one setting is that setting: its values, not the base's.
    one = tmp_path / "one.toml"
    base = C.shipped_path("smoke").read_text().split("[sweep]")[0]
    one.write_text(base + '[sweep]\ngrid = { "env.tolerance" = [3.5] }\nchunk_runs = 4\n')
    env, p = dmarl_jax.make(one)
    assert float(p.tolerance) == 3.5 and env.name == "one"
    assert "sweep" not in config_of(one) and config_of(one)["env"]["tolerance"] == 3.5


def _at_start():
    env, p = _planar()
    _, st = env.reset(jax.random.key(0))
    return env, p, st


@pytest.mark.parametrize(
    "action, words",
    [
        (jnp.asarray([2]), "action has shape (1,); allowed: shape (3,), one choice in 0 .. 4 per joint"),
        (jnp.int32(2), "action has shape (); allowed: shape (3,)"),
        (jnp.asarray([2, 2, 2, 2]), "action has shape (4,)"),
        (jnp.zeros((2, 3), jnp.int32), "action has shape (2, 3); allowed: shape (3,)"),
        (jnp.asarray([2.0, 2.0, 2.0]), "action has dtype float32; allowed: integers"),
        (np.asarray([True, False, True]), "action has dtype bool; allowed: integers"),
        (jnp.asarray([7, -1, 2]), "action [7, -1, 2] has choice 7 at joint 0; allowed: integers in 0 .. 4"),
        (np.asarray([0, 5, 0], np.int64), "has choice 5 at joint 1; allowed: integers in 0 .. 4"),
        ([0, -1, 0], "has choice -1 at joint 1"),
    ],
)
def test_step_refuses_an_action_of_another_shape_dtype_or_range(action, words):
    env, p, st = _at_start()
    for call in (lambda: env.step(jax.random.key(1), st, action, p), lambda: env.step_env(None, st, action, p)):
        with pytest.raises(ValueError) as err:
            call()
        assert words in str(err.value) and "\n" not in str(err.value)


def test_actions_are_checked_at_trace_time_and_the_compiled_step_is_unchanged(monkeypatch):
    env, p, st = _at_start()
    step = jax.jit(env.step)
    key = jax.random.key(1)
    # Shape and dtype are static: refused when traced, under jit and vmap.
    with pytest.raises(ValueError, match=r"action has shape \(1,\)"):
        step(key, st, jnp.asarray([2]), p)
    with pytest.raises(ValueError, match="action has dtype float32"):
        jax.vmap(env.step, in_axes=(0, None, 0, None))(jax.random.split(key, 2), st, jnp.full((2, 3), 2.0), p)
    # Values are not known under jit: what docs/interop.md states (clamped, negatives from the end).
    got = step(key, st, jnp.asarray([7, -1, 2]), p)[1].q
    np.testing.assert_array_equal(np.asarray(got), np.asarray(env.step(key, st, jnp.asarray([4, 4, 2]), p)[1].q))
    # A list is taken as an array.
    act = jnp.asarray([4, 0, 2])
    want = np.asarray(env.step_env(None, st, act, p)[1].q)
    np.testing.assert_array_equal(np.asarray(env.step_env(None, st, [4, 0, 2], p)[1].q), want)
    # Valid actions give the program of a step without the check, op for op.
    checked = str(jax.make_jaxpr(env.step)(key, st, act, p))
    monkeypatch.setattr(protocol, "checked_action", lambda action, shape, n_choices: action)
    assert str(jax.make_jaxpr(env.step)(key, st, act, p)) == checked
