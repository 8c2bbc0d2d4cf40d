"""The ``discrete`` joint action (``[actions] space = "discrete"``): its
decoding against a hand computation and NumPy's unravel_index, a step equal
to the per-joint step of the decoded action, the size limit, the trainers'
refusal, gymnax's wrappers and the Gymnasium env on it; and
``EnvParams.replace``."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dmarl_jax
from dmarl_jax import config as C
from dmarl_jax.core import spaces
from dmarl_jax.core.env import EnvSpec
from dmarl_jax.interop.make import config_of


def _discrete(name="paper_planar", **over):
    return dmarl_jax.make(name, actions={"space": "discrete"}, **over)


def test_decode_puts_joint_0_on_the_least_significant_digit():
    # A = 5, J = 3: 79 = 4 + 0 * 5 + 3 * 25.
    np.testing.assert_array_equal(np.asarray(spaces.decode_joint_action(79, 5, 3)), [4, 0, 3])
    np.testing.assert_array_equal(np.asarray(spaces.decode_joint_action(7, 5, 3)), [2, 1, 0])
    np.testing.assert_array_equal(np.asarray(spaces.decode_joint_action(124, 5, 3)), [4, 4, 4])
    # Every index of A = 3, J = 4 against Fortran-order unravel_index (first axis fastest).
    index = np.arange(3**4)
    decoded = np.asarray(spaces.decode_joint_action(index, 3, 4))
    np.testing.assert_array_equal(decoded, np.stack(np.unravel_index(index, (3,) * 4, order="F"), axis=-1))
    np.testing.assert_array_equal(np.asarray(spaces.encode_joint_action(decoded, 3)), index)


def test_a_discrete_step_is_the_step_of_its_decoded_joint_actions():
    env, p = _discrete(observation={"kind": "continuous"})
    per_joint, _ = dmarl_jax.make("paper_planar", observation={"kind": "continuous"})
    space = env.action_space(p)
    A, J = len(C.load("paper_planar")["actions"]["increments"]), 3
    assert space.n == A**J == env.num_actions and space.shape == ()
    assert bool(space.contains(A**J - 1)) and not bool(space.contains(A**J))
    _, state = env.reset(jax.random.key(0), p)
    index = jnp.asarray([79, 0, A**J - 1], jnp.int32)
    joints = jnp.asarray([[4, 0, 3], [0, 0, 0], [A - 1] * J], jnp.int32)
    keys = jax.random.split(jax.random.key(1), 3)
    batched = lambda e: jax.jit(jax.vmap(e.step, in_axes=(0, None, 0, None)))
    got, want = batched(env)(keys, state, index, p), batched(per_joint)(keys, state, joints, p)
    jax.tree.map(np.testing.assert_array_equal, got, want)
    step = np.asarray(got[1].q[0]) - np.asarray(state.q)
    np.testing.assert_allclose(step, np.asarray(p.increments)[[4, 0, 3]] * np.asarray(p.step_size), atol=1e-6)


def test_a_joint_action_space_above_2_to_the_20_is_refused_naming_the_key_the_size_and_the_limit():
    eleven = [float(x) for x in range(-5, 6)]  # 11**6 = 1,771,561 on the PUMA 560's six joints
    with pytest.raises(C.ConfigError, match=r"actions\.space 'discrete' enumerates 11\*\*6 = 1,771,561 .*1,048,576"):
        config_of("puma560", actions={"space": "discrete", "increments": eleven})
    config_of("puma560", actions={"space": "discrete", "increments": eleven[:10]})  # 10**6 fits
    with pytest.raises(ValueError, match=r"EnvSpec\.action_space 'discrete' enumerates 11\*\*6"):
        EnvSpec(n_joints=6, n_actions=11, action_space="discrete")
    with pytest.raises(C.ConfigError, match="actions.space"):
        config_of("paper_planar", actions={"space": "joint"})


def test_the_tabular_trainer_and_the_ppo_baseline_refuse_a_discrete_joint_action():
    with pytest.raises(C.ConfigError, match="actions.space is 'discrete'; the tabular learners need 'multidiscrete'"):
        C.train_spec(config_of("paper_planar", actions={"space": "discrete"}))
    from dmarl_jax.baselines import ppo

    env, p = _discrete(observation={"kind": "continuous"})
    with pytest.raises(ValueError, match="actions.space must be 'multidiscrete'"):
        ppo.make_train(env, p, ppo.PPOConfig())


def test_gymnax_wrappers_take_the_discrete_joint_action():
    gymnasium = pytest.importorskip("gymnasium")
    from gymnax.environments import spaces as gx_spaces
    from gymnax.wrappers.gym import GymnaxToGymWrapper, GymnaxToVectorGymWrapper
    from gymnax.wrappers.purerl import StickyActionWrapper

    env, p = _discrete(env={"max_steps": 3})
    assert isinstance(env.action_space(p), gx_spaces.Discrete)
    gym_env = GymnaxToGymWrapper(env, p, seed=0)
    assert isinstance(gym_env.action_space, gymnasium.spaces.Discrete) and gym_env.action_space.n == 125
    gym_env.reset(seed=0)
    obs, *_ = gym_env.step(7)
    assert np.asarray(obs).shape == (3,)
    vec = GymnaxToVectorGymWrapper(env, num_envs=4, params=p, seed=0)
    assert vec.single_action_space.n == 125 and vec.action_space.shape == (4,)
    vec.reset(seed=0)
    obs, reward, *_ = vec.step(jnp.asarray([0, 7, 79, 124]))
    assert np.asarray(obs).shape == (4, 3) and np.asarray(reward).shape == (4,)
    sticky = StickyActionWrapper(env, sticky_action_prob=1.0)
    _, st = sticky.reset(jax.random.key(0), p)
    q0 = np.asarray(st.env_state.q)
    _, st, *_ = sticky.step(jax.random.key(1), st, 124, p)  # sticks to the reset's action 0: [0, 0, 0]
    assert int(st.last_action) == 0
    np.testing.assert_allclose(
        np.asarray(st.env_state.q) - q0, np.asarray(p.increments)[[0, 0, 0]] * np.asarray(p.step_size), atol=1e-6
    )


def test_the_gymnasium_envs_have_a_discrete_action_space():
    gymnasium = pytest.importorskip("gymnasium")
    from dmarl_jax.interop.gymnasium_env import ReachGymEnv, ReachVectorEnv

    env = ReachGymEnv("paper_planar", actions={"space": "discrete"})
    assert isinstance(env.action_space, gymnasium.spaces.Discrete) and env.action_space.n == 125
    env.reset(seed=0)
    q0 = np.asarray(env.state.q)
    env.step(np.int64(79))
    p = env.env_params
    want = np.asarray(p.increments)[[4, 0, 3]] * np.asarray(p.step_size)
    np.testing.assert_allclose(np.asarray(env.state.q) - q0, want, atol=1e-6)
    with pytest.raises(ValueError, match="actions"):
        env.step(125)
    vec = ReachVectorEnv("paper_planar", num_envs=3, actions={"space": "discrete"})
    assert vec.single_action_space.n == 125 and vec.action_space.shape == (3,)
    vec.reset(seed=0)
    obs, reward, *_ = vec.step(vec.action_space.sample())
    assert obs.shape == (3, 3) and reward.shape == (3,)


def test_env_params_replace_returns_new_params():
    _, p = dmarl_jax.make("paper_planar")
    q = p.replace(tolerance=jnp.float32(0.25), step_size=p.step_size * 2)
    assert type(q) is type(p) and float(q.tolerance) == 0.25 and float(p.tolerance) == 1.0
    np.testing.assert_array_equal(np.asarray(q.step_size), 2 * np.asarray(p.step_size))
    assert q.robot is p.robot
    with pytest.raises(ValueError, match="tolerans"):
        p.replace(tolerans=1.0)
