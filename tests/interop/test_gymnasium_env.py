"""The Gymnasium env and vector env: registration, Gymnasium's env checker,
seeding, the single env's steps against ReachEnv.step_env, the vector env's
lanes against Gymnasium's own SyncVectorEnv over single envs in SameStep mode
and against ReachEnv.step_env vmapped, and the automatic reset with its final
observation."""

import math
import os
import subprocess
import sys

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnasium.utils import seeding
from gymnasium.utils.env_checker import check_env, data_equivalence
from gymnasium.utils.env_match import check_environments_match
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import dmarl_jax
from dmarl_jax import config as C
from dmarl_jax.core.kinematics import position_single
from dmarl_jax.interop import gymnasium_env as ge
from dmarl_jax.interop.gymnasium_env import ReachGymEnv, ReachVectorEnv

#: A short step limit (a different EnvSpec, compiled once for the module)
#: so that episodes truncate within a few steps; the large tolerance makes
#: some of them end at the goal.
SHORT = {"env": {"max_steps": 6}}
WIDE = {"env": {"max_steps": 6, "tolerance": 9.0}}


def test_every_shipped_config_is_registered_without_a_time_limit():
    for name in C.shipped():
        spec = gymnasium.spec(f"dmarl_jax/{name}-v0")
        assert spec.entry_point == "dmarl_jax.interop.gymnasium_env:ReachGymEnv"
        assert spec.vector_entry_point == "dmarl_jax.interop.gymnasium_env:ReachVectorEnv"
        assert spec.kwargs == {"name_or_path": name} and spec.max_episode_steps is None
    assert ge.register_envs() == []  # already there: nothing re-registered, no override warning
    env = gymnasium.make("dmarl_jax/paper_planar-v0")
    assert not any(isinstance(w, gymnasium.wrappers.TimeLimit) for w in _wrappers(env))
    assert env.unwrapped.max_steps == C.load("paper_planar")["env"]["max_steps"]


def _wrappers(env):
    while isinstance(env, gymnasium.Wrapper):
        yield env
        env = env.env


@pytest.mark.slow
def test_import_dmarl_jax_registers_the_ids_once_gymnasium_is_imported_and_never_imports_it():
    after = (
        "import sys, dmarl_jax\n"
        "assert 'gymnasium' not in sys.modules and 'jax' not in sys.modules\n"
        "import gymnasium\n"
        "assert set(gymnasium.registry) >= {'dmarl_jax/paper_planar-v0', 'dmarl_jax/puma560-v0'}\n"
        "assert 'dmarl_jax.interop.gymnasium_env' not in sys.modules\n"
        "env = gymnasium.make('dmarl_jax/paper_planar-v0')\n"
        "assert type(env.unwrapped).__name__ == 'ReachGymEnv' and env.unwrapped.gymnax_env.name == 'paper_planar'\n"
        "venv = gymnasium.make_vec('dmarl_jax/paper_scara-v0', 2, vectorization_mode='vector_entry_point')\n"
        "assert type(venv).__name__ == 'ReachVectorEnv'\n"
    )
    before = (
        "import gymnasium, dmarl_jax\n"
        "assert 'dmarl_jax/puma560-v0' in gymnasium.registry\n"
        "env = gymnasium.make('dmarl_jax.interop.gymnasium_env:dmarl_jax/paper_scara-v0')\n"
        "assert env.unwrapped.gymnax_env.name == 'paper_scara'\n"
    )
    for code in (after, before, "import dmarl_jax, gymnasium; gymnasium.make('dmarl_jax/paper_planar-v0')"):
        done = subprocess.run(
            [sys.executable, "-W", "error", "-c", code],
            capture_output=True,
            text=True,
            env={**os.environ, "JAX_PLATFORMS": "cpu"},
            timeout=120,
            check=False,
        )
        assert done.returncode == 0, done.stderr


def test_the_ids_registered_without_the_config_layer_are_the_shipped_configs():
    from dmarl_jax.interop import registration

    assert registration.shipped_names() == C.shipped()


@pytest.mark.parametrize(
    "name, overrides",
    [
        ("paper_planar", {}),
        ("paper_scara", {}),
        ("puma560", {}),
        ("puma560", {"observation": {"kind": "continuous"}}),
    ],
)
def test_gymnasium_make_passes_the_env_checker(name, overrides):
    env = gymnasium.make(f"dmarl_jax/{name}-v0", **overrides)
    inner = env.unwrapped
    assert isinstance(inner, ReachGymEnv)
    gx, p = dmarl_jax.make(name, **overrides)
    J, A = gx.spec.n_joints, gx.spec.n_actions
    assert inner.action_space == gymnasium.spaces.MultiDiscrete([A] * J, dtype=np.int32)
    if overrides:
        low, high = (np.asarray(b) for b in (gx.observation_space(p).low, gx.observation_space(p).high))
        assert inner.observation_space == gymnasium.spaces.Box(low, high, (2 * J + 9,), np.float32)
    else:
        assert inner.observation_space == gymnasium.spaces.MultiDiscrete([gx.spec.n_states] * J, dtype=np.int32)
    check_env(inner)  # with pytest's filterwarnings = error, any checker warning fails here
    obs, info = env.reset(seed=5)
    assert obs in env.observation_space and obs.dtype == env.observation_space.dtype
    obs, r, term, trunc, info = env.step(env.action_space.sample())
    assert type(r) is float and type(term) is bool and type(trunc) is bool
    assert set(info) == {"distance", "pos", "is_success"} and info["pos"].shape == (3,)
    np.testing.assert_allclose(
        info["distance"], np.linalg.norm(info["pos"] - np.asarray(inner.state.goal)), rtol=1e-5, atol=1e-5
    )


def test_the_same_seed_gives_the_same_episode_and_the_documented_goal():
    a, b = gymnasium.make("dmarl_jax/paper_planar-v0"), gymnasium.make("dmarl_jax/paper_planar-v0")
    check_environments_match(a, b, num_steps=30, seed=11)
    goals = []
    for seed in (3, 3, 4):
        a.reset(seed=seed)
        goals.append(np.asarray(a.unwrapped.state.goal))
        a.reset()
        goals.append(np.asarray(a.unwrapped.state.goal))
    np.testing.assert_array_equal(goals[0], goals[2])
    np.testing.assert_array_equal(goals[1], goals[3])
    assert not np.array_equal(goals[0], goals[1]) and not np.array_equal(goals[0], goals[4])
    # The key chain of the module's docstring, from Gymnasium's seeding and ReachEnv.reset_env.
    gx, p = dmarl_jax.make("paper_planar")
    w = seeding.np_random(4)[0].integers(0, 2**32, size=2, dtype=np.uint32)
    base = jax.random.fold_in(jax.random.key(w[0]), w[1])
    for k in (0, 1):
        _, st = gx.reset_env(jax.random.split(jax.random.fold_in(base, k))[1], p)
        np.testing.assert_allclose(np.asarray(st.goal), goals[4 + k], rtol=1e-6, atol=1e-6)  # eager vs compiled
    # Replaying a seed and the same actions replays the episode.
    rng = np.random.default_rng(0)
    actions = rng.integers(0, gx.spec.n_actions, (12, gx.spec.n_joints))
    runs = []
    for _ in range(2):
        a.reset(seed=9)
        runs.append([a.step(act)[:2] for act in actions])
    assert data_equivalence(runs[0], runs[1], exact=True)


def test_the_single_env_steps_as_reach_env_step_env():
    """From the same goal (reset's ``goal`` option) and the same actions,
    the Gymnasium env's observations, rewards, ends and info are
    ReachEnv.step_env's, until the goal is reached."""
    gx, p = dmarl_jax.make("paper_scara")
    env = ReachGymEnv(gymnax_env=gx, env_params=p)
    assert env.gymnax_env is gx and env.env_params is p
    J = gx.spec.n_joints
    rng = np.random.default_rng(1)
    # A goal the arm reaches: the pose after a fixed run of actions that raises the elbow joint.
    up = int(np.argmax(np.asarray(p.increments)))
    actions = rng.integers(0, gx.spec.n_actions, (15, J))
    actions[:, gx.spec.elbow_joint] = up
    q = p.robot.home
    for act in actions:
        q = gx.advance(gx.start(jnp.zeros(3), p)._replace(q=q), jnp.asarray(act), p).q
    goal = np.asarray(position_single(p.robot, q))
    obs, info = env.reset(seed=0, options={"goal": goal})
    st = gx.start(jnp.asarray(goal), p)
    np.testing.assert_array_equal(obs, np.asarray(gx.get_obs(st, p)))
    np.testing.assert_array_equal(np.asarray(env.state.q), np.asarray(st.q))
    step_env = jax.jit(gx.step_env)
    ended = False
    for act in actions:
        obs, r, term, trunc, info = env.step(act)
        want_obs, st, want_r, want_term, want = step_env(None, st, jnp.asarray(act), p)
        np.testing.assert_array_equal(obs, np.asarray(want_obs))
        assert term == bool(want_term) and trunc == bool(want["truncated"]) and info["is_success"] == term
        # Two compilations of the same float32 arithmetic: equal to rounding.
        np.testing.assert_allclose(r, float(want_r), rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(info["distance"], float(want["distance"]), rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(info["pos"], np.asarray(want["pos"]), rtol=1e-6, atol=1e-5)
        if term or trunc:
            ended = term
            break
    assert ended


def test_the_env_truncates_once_at_its_own_limit_or_a_time_limit():
    env = gymnasium.make("dmarl_jax/paper_planar-v0", **SHORT)
    env.reset(seed=2)
    p = env.unwrapped.env_params
    still = np.full(env.unwrapped.gymnax_env.spec.n_joints, np.flatnonzero(np.asarray(p.increments) == 0)[0])
    ends = [env.step(still)[2:4] for _ in range(6)]
    assert ends == [(False, False)] * 5 + [(False, True)]
    limited = gymnasium.make("dmarl_jax/paper_planar-v0", max_episode_steps=3, **SHORT)
    limited.reset(seed=2)
    assert [limited.step(still)[3] for _ in range(3)] == [False, False, True]
    assert ReachGymEnv("paper_planar", max_episode_steps=6).max_steps == 6
    with pytest.raises(ValueError, match="actions must be integers"):
        env.step(np.full(env.unwrapped.gymnax_env.spec.n_joints, 5))
    with pytest.raises(ValueError, match="not both"):
        ReachGymEnv("paper_planar", gymnax_env=dmarl_jax.make("paper_planar")[0])


def _vector(num_envs=5, **over):
    venv = gymnasium.make_vec(
        "dmarl_jax/paper_planar-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", **{**WIDE, **over}
    )
    assert isinstance(venv, ReachVectorEnv) and venv.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    return venv


def test_the_vector_env_is_gymnasiums_sync_vector_env_of_single_envs_in_same_step_mode():
    """Gymnasium's SyncVectorEnv over B single envs, autoreset_mode SameStep,
    is the reference: the same seeds and actions give the same batched
    observations, rewards, ends and infos (final_obs and final_info
    included, structure and dtypes), over automatic resets, a reset without
    a seed, and a reset with a list of seeds."""
    B = 5
    venv = _vector(B)
    sync = SyncVectorEnv(
        [lambda: ReachGymEnv("paper_planar", **WIDE) for _ in range(B)], autoreset_mode=AutoresetMode.SAME_STEP
    )
    assert venv.single_action_space == sync.single_action_space and venv.action_space == sync.action_space
    assert venv.single_observation_space == sync.single_observation_space
    assert venv.observation_space == sync.observation_space
    rng = np.random.default_rng(3)
    ends = 0
    goal = {"goal": np.asarray([12.0, 6.0, 0.0], np.float32)}
    for reset in ({"seed": 7}, {}, {"seed": [1, None, 3, None, 5]}, {"options": goal}):
        got, want = venv.reset(**reset), sync.reset(**reset)
        assert data_equivalence(got[0], want[0], exact=True)
        # The floats of one batched compilation and of B single ones: equal to rounding (1e-5).
        assert data_equivalence(got[1], want[1]), (got[1], want[1])
        for _ in range(8):
            act = rng.integers(0, 5, (B, 3))
            got, want = venv.step(act), sync.step(act)
            assert data_equivalence(got[0], want[0], exact=True)
            assert data_equivalence(got[4], want[4]), (got[4], want[4])
            np.testing.assert_allclose(got[1], want[1], rtol=1e-6, atol=1e-6)
            assert got[1].dtype == np.float64
            for g, w in zip(got[2:4], want[2:4]):
                assert g.dtype == np.bool_ and np.array_equal(g, w)
            assert np.array_equal(got[4].get("_final_obs", False), want[4].get("_final_obs", False))
            ends += int(np.sum(got[2] | got[3]))
    assert ends > B


def test_the_vector_lanes_step_as_reach_env_step_env_vmapped_and_reset_in_the_same_step():
    """Each step against ReachEnv.step_env vmapped over the lanes' states:
    rewards and ends are its; a lane that goes on has its observation, a
    lane that ended has it as final_obs and is in the next episode's first
    state (t = 0, its observation, a new goal); truncation comes exactly at
    the step limit, after as many steps as the lane's episode has had."""
    B = 6
    venv = _vector(B)
    gx, p = dmarl_jax.make("paper_planar", **WIDE)
    step_env = jax.jit(jax.vmap(gx.step_env, in_axes=(None, 0, 0, None)))
    get_obs = jax.jit(jax.vmap(gx.get_obs, in_axes=(0, None)))
    obs, _ = venv.reset(seed=0)
    inner = venv.unwrapped
    np.testing.assert_array_equal(obs, np.asarray(get_obs(inner.states, p)))
    rng = np.random.default_rng(4)
    seen = {"terminated": 0, "truncated": 0}
    lengths = np.zeros(B, int)
    for _ in range(20):
        before = inner.states
        act = rng.integers(0, 5, (B, 3))
        obs, r, term, trunc, info = venv.step(act)
        w_obs, w_st, w_r, w_term, w_info = jax.device_get(step_env(None, before, jnp.asarray(act), p))
        np.testing.assert_allclose(r, w_r, rtol=1e-6, atol=1e-6)
        np.testing.assert_array_equal(term, w_term)
        np.testing.assert_array_equal(trunc, w_info["truncated"])
        assert not np.any(term & trunc)
        np.testing.assert_array_equal(trunc, ~w_term & (w_st.t == gx.spec.max_steps))
        done = term | trunc
        lengths += 1
        np.testing.assert_array_equal(w_st.t, lengths)
        lengths[done] = 0
        after = jax.device_get(inner.states)
        np.testing.assert_array_equal(obs, np.asarray(get_obs(inner.states, p)))
        np.testing.assert_array_equal(obs[~done], w_obs[~done])
        np.testing.assert_array_equal(after.t, np.where(done, 0, w_st.t))
        np.testing.assert_allclose(info["distance"], np.linalg.norm(after.goal - info["pos"], axis=-1), rtol=1e-5)
        if not done.any():
            assert "final_obs" not in info and "final_info" not in info
            continue
        np.testing.assert_array_equal(info["_final_obs"], done)
        np.testing.assert_array_equal(info["_final_info"], done)
        for i in range(B):
            if done[i]:
                np.testing.assert_array_equal(info["final_obs"][i], w_obs[i])
                np.testing.assert_allclose(info["final_info"]["distance"][i], w_info["distance"][i], rtol=1e-6)
                assert info["final_info"]["is_success"][i] == term[i]
                assert not np.array_equal(after.goal[i], before.goal[i])
            else:
                assert info["final_obs"][i] is None and info["final_info"]["distance"][i] == 0.0
                np.testing.assert_array_equal(after.goal[i], before.goal[i])
        seen["terminated"] += int(term.sum())
        seen["truncated"] += int(trunc.sum())
    assert seen["terminated"] > 0 and seen["truncated"] > 0, seen


def test_the_vector_env_takes_goals_and_checks_its_actions():
    B = 3
    venv = _vector(B)
    goals = np.asarray([[10.0, 5.0, 0.0], [0.0, 12.0, 0.0], [-3.0, 4.0, 0.0]], np.float32)
    venv.reset(seed=1, options={"goal": goals})
    np.testing.assert_array_equal(np.asarray(venv.states.goal), goals)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((B + 1, 3), np.int64))
    with pytest.raises(ValueError, match="list of 3 seeds"):
        venv.reset(seed=[1, 2])


def test_render_draws_the_arm_from_above_and_a_3d_arm_from_the_side_too():
    from dmarl_jax.interop.gymnasium_env import ReachGymEnv

    images = {}
    for name in ("paper_planar", "puma560"):
        env = ReachGymEnv(name, render_mode="rgb_array")
        with pytest.raises(RuntimeError, match="reset"):
            env.render()
        env.reset(seed=0)
        img = env.render()
        assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
        assert len(np.unique(img.reshape(-1, 3), axis=0)) >= 5  # background, axes, links, joints, goal, tool
        images[name] = img
    assert images["puma560"].shape[1] > 1.5 * images["paper_planar"].shape[1]  # two views side by side
    assert ReachGymEnv("paper_planar").render() is None


def test_reset_checks_a_goal_given_in_its_options():
    env = ReachGymEnv("paper_planar", **SHORT)
    p = env.env_params
    reach = float(np.sum(np.abs(np.asarray(p.robot.a))))  # a planar arm: the sum of its link lengths
    tol = float(p.tolerance)
    env.reset(seed=0, options={"goal": [reach + 0.5 * tol, 0.0, 0.0]})  # within the tolerance of the reach
    np.testing.assert_allclose(np.asarray(env.state.goal), [reach + 0.5 * tol, 0, 0], rtol=1e-6)
    bad = [
        ([math.nan, 0.0, 0.0], 'options["goal"] must be finite'),
        ([1.0, math.inf, 0.0], 'options["goal"] must be finite'),
        ([1.0, 2.0], 'options["goal"] has shape (2,); allowed: shape (3,) (x, y, z) of numbers'),
        (1.0, 'options["goal"] has shape (); allowed: shape (3,)'),
        ([[1.0, 2.0, 0.0]], 'options["goal"] has shape (1, 3)'),
        (["a", "b", "c"], 'options["goal"] must be numbers of shape (3,)'),
        ([0.0, 0.0, reach + 2 * tol], "beyond the arm's reach of"),
        ([-(reach + 2 * tol), 0.0, 0.0], f"allowed: a position within {reach + tol:.6g} of the base"),
    ]
    for goal, words in bad:
        with pytest.raises(ValueError) as err:
            env.reset(options={"goal": goal})
        assert words in str(err.value) and "\n" not in str(err.value), (goal, str(err.value))
    with pytest.raises(ValueError, match=r"^options must be None or a dict with the key 'goal', got \['gaol'\]$"):
        env.reset(options={"gaol": [1.0, 0.0, 0.0]})
    env.reset(options={})  # no goal given: one is drawn


def test_a_pose_goal_needs_12_numbers_whose_rotation_is_a_rotation():
    env = ReachGymEnv("puma560_pose_tuned", **SHORT)
    pose = np.asarray(env.gymnax_env.sample_goal(jnp.full(6, 0.25), env.env_params), np.float64)
    env.reset(seed=0, options={"goal": pose})
    written = pose.copy()
    written[3:] = np.round(written[3:], 4)  # a rotation written to four decimals
    env.reset(options={"goal": written})
    rot = pose[3:].reshape(3, 3)
    bad = [
        (pose[:3], 'options["goal"] has shape (3,); allowed: shape (12,) (x, y, z, then the 3 x 3 rotation'),
        (np.concatenate([pose[:3], (2 * rot).ravel()]), "its last 9 numbers are no rotation"),
        (np.concatenate([pose[:3], (-rot).ravel()]), "det R = -1"),  # a reflection
        (np.concatenate([pose[:3], np.zeros(9)]), "allowed: an orthonormal matrix with det 1"),
    ]
    for goal, words in bad:
        with pytest.raises(ValueError) as err:
            env.reset(options={"goal": goal})
        assert words in str(err.value) and "\n" not in str(err.value), str(err.value)
    venv = ReachVectorEnv("puma560_pose_tuned", num_envs=2, **SHORT)
    with pytest.raises(ValueError, match=r'options\["goal"\] \(lane 1\): its last 9 numbers are no rotation'):
        venv.reset(seed=0, options={"goal": np.stack([pose, bad[1][0]])})


def test_the_vector_env_checks_every_lanes_goal_and_the_actions():
    B = 3
    venv = ReachVectorEnv("paper_planar", num_envs=B, **SHORT)
    reach = float(np.sum(np.abs(np.asarray(venv.env_params.robot.a))))
    goals = np.asarray([[10.0, 5.0, 0.0], [reach + 10.0, 0.0, 0.0], [3.0, 4.0, 0.0]])
    with pytest.raises(ValueError, match=r'options\["goal"\] \(lane 1\) lies .* beyond the arm\'s reach'):
        venv.reset(seed=0, options={"goal": goals})
    with pytest.raises(ValueError, match=r"has shape \(4, 3\); allowed: shape \(3,\) or \(3, 3\)"):
        venv.reset(seed=0, options={"goal": np.zeros((B + 1, 3))})
    venv.reset(seed=0, options={"goal": goals[0]})
    np.testing.assert_allclose(np.asarray(venv.states.goal), np.tile(goals[0], (B, 1)))
    for actions in (np.full((B, 3), 5), np.full((B, 3), -1), np.full((B, 3), 2.0), np.full((B,), 2), [[2, 2, 2]] * B):
        if isinstance(actions, list):
            venv.step(actions)  # a nested list of integers is an array of them
            continue
        with pytest.raises(ValueError, match=r"actions must be integers in 0 \.\. 4 of shape \(3, 3\)"):
            venv.step(actions)


def test_the_single_env_refuses_actions_of_another_shape_dtype_or_range():
    env = ReachGymEnv("paper_planar", **SHORT)
    env.reset(seed=0)
    for action in ([7, -1, 2], [2, 2], 2, [2.0, 2.0, 2.0], [True, False, True], [[2, 2, 2]]):
        with pytest.raises(ValueError) as err:
            env.step(action)
        assert str(err.value).startswith("actions must be integers in 0 .. 4 of shape (3,), got ")
    assert env.state.t == 0  # nothing was stepped


def test_gymnasium_make_refuses_a_config_with_a_sweep():
    with pytest.raises(
        C.ConfigError, match=r"^smoke: the config has a \[sweep\] of 4 settings.*python -m dmarl_jax\.sweep"
    ):
        gymnasium.make("dmarl_jax/smoke-v0")
