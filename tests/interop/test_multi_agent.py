"""The joints as agents in JaxMARL's protocol: the same roll as ReachEnv's
bit for bit (same keys and actions, through resets, in every start mode and
kinematics), the spaces, the per-agent action shapes and the refused ones,
the continuous observation against ReachEnv's and NumPy, the world state,
JaxMARL's own LogWrapper under vmap and jit, and an IPPO-style loop."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dmarl_jax
from dmarl_jax.interop.multi_agent import N_SHARED, MultiAgentReachEnv

STEPS = 300
#: Seconds of compiles, or jaxmarl's import.
SLOW = pytest.mark.slow


def _planar(**over):
    """paper_planar with episodes that end within the roll, by reaching (goals
    near the home pose, a wide tolerance) and by the step limit."""
    near = {"max_steps": 25, "tolerance": 3.0, "goal_r_low": 19.0, "goal_phi_low": -0.4, "goal_phi_high": 0.4}
    return dmarl_jax.make_multi_agent("paper_planar", env={**near, **over.pop("env", {})}, **over)


def _roll(ma: MultiAgentReachEnv, key, shape=()):
    """STEPS steps of the multi-agent env and of its ReachEnv from the same
    keys and actions: (multi-agent outputs stacked per agent, ReachEnv's)."""
    env, params, J = ma.env, ma.params, ma.num_agents
    k0, kroll = jax.random.split(key)
    keys = jax.random.split(kroll, STEPS)
    acts = jax.random.randint(jax.random.fold_in(key, 1), (STEPS, J), 0, env.spec.n_actions)

    def multi(_):
        obs, st = ma.reset(k0)

        def one(st, x):
            k, a = x
            obs, st, r, d, info = ma.step(k, st, {ag: a[i].reshape(shape) for i, ag in enumerate(ma.agents)})
            stacked = jnp.stack([obs[ag] for ag in ma.agents])
            rew = jnp.stack([r[ag] for ag in ma.agents])
            done = jnp.stack([d[ag] for ag in ma.agents] + [d["__all__"]])
            return st, (stacked, rew, done, info["terminated"], info["truncated"], st.q)

        return obs, jax.lax.scan(one, st, (keys, acts))[1]

    def single(_):
        obs, st = env.reset(k0, params)

        def one(st, x):
            k, a = x
            obs, st, r, term, trunc, _ = env.step(k, st, a, params)
            return st, (obs, r, term, trunc, st.q)

        return obs, jax.lax.scan(one, st, (keys, acts))[1]

    return jax.jit(multi)(0), jax.jit(single)(0)


@pytest.mark.parametrize(
    "over",
    [
        pytest.param({}, id="home"),
        pytest.param({"observation": {"kind": "continuous"}}, id="continuous"),
        pytest.param({"env": {"start": "continue", "kinematics": "rotated"}}, id="continue-rotated", marks=SLOW),
        pytest.param({"observation": {"joint_bins": 6}}, id="bins", marks=SLOW),
    ],
)
def test_the_roll_is_reach_envs_bit_for_bit(over):
    ma = _planar(**over)
    J = ma.num_agents
    (obs0, (obs, rew, done, term, trunc, q)), (obs0_s, (obs_s, rew_s, term_s, trunc_s, q_s)) = _roll(
        ma, jax.random.key(3)
    )
    # Resets after both ends (from wherever an episode ended, continue mode's goals are rarely reached).
    assert int(trunc_s.sum()) > 0 and (int(term_s.sum()) > 0 or ma.env.spec.start == "continue")
    if ma.continuous:
        own = np.asarray(obs)[:, :, :2].reshape(STEPS, 2 * J)
        shared = np.asarray(obs)[:, :, 2 : 2 + N_SHARED]
        np.testing.assert_array_equal(np.concatenate([own, shared[:, 0]], axis=1), np.asarray(obs_s))
        np.testing.assert_array_equal(shared, np.repeat(np.asarray(obs_s)[:, None, 2 * J :], J, axis=1))
    else:
        np.testing.assert_array_equal(np.asarray(obs)[..., 0], np.asarray(obs_s))
        np.testing.assert_array_equal(np.stack([obs0[a][0] for a in ma.agents]), np.asarray(obs0_s))
    np.testing.assert_array_equal(np.asarray(rew), np.repeat(np.asarray(rew_s, np.float32)[:, None], J, axis=1))
    ended = np.asarray(term_s | trunc_s)
    np.testing.assert_array_equal(np.asarray(done), np.repeat(ended[:, None], J + 1, axis=1))
    np.testing.assert_array_equal(np.asarray(term)[:, 0], np.asarray(term_s))
    np.testing.assert_array_equal(np.asarray(trunc)[:, 0], np.asarray(trunc_s))
    assert not np.any(np.asarray(term) & np.asarray(trunc))
    np.testing.assert_array_equal(np.asarray(q), np.asarray(q_s))


def test_actions_of_shape_one_and_scalar_give_the_same_step():
    ma = _planar()
    _, st = ma.reset(jax.random.key(5))
    a = [3, 0, 4]
    scalar = ma.step(jax.random.key(6), st, {ag: jnp.int32(a[i]) for i, ag in enumerate(ma.agents)})
    one = ma.step(jax.random.key(6), st, {ag: jnp.asarray([a[i]], jnp.int32) for i, ag in enumerate(ma.agents)})
    single = jax.jit(ma.env.step)(jax.random.key(6), st, jnp.asarray(a, jnp.int32), ma.params)
    for x, y in zip(jax.tree.leaves(scalar), jax.tree.leaves(one)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    np.testing.assert_array_equal(np.asarray(scalar[1].q), np.asarray(single[1].q))
    assert not np.array_equal(np.asarray(scalar[1].q), np.asarray(st.q))


def test_wrong_actions_are_refused_naming_the_expected_shape():
    ma = _planar()
    _, st = ma.reset(jax.random.key(0))
    good = {a: jnp.int32(0) for a in ma.agents}
    with pytest.raises(ValueError, match=r"actions\['joint_1'\] must be an integer array of shape \(\) or \(1,\)"):
        ma.step(jax.random.key(1), st, {**good, "joint_1": jnp.zeros((2,), jnp.int32)})
    with pytest.raises(ValueError, match=r"shape \(\) or \(1,\), got float32"):
        ma.step(jax.random.key(1), st, {**good, "joint_0": jnp.float32(1.0)})
    with pytest.raises(ValueError, match=r"missing \['joint_2'\], unknown \[\]"):
        ma.step(jax.random.key(1), st, {a: good[a] for a in ma.agents[:2]})
    with pytest.raises(ValueError, match=r"unknown \['agent_0'\]"):
        ma.step(jax.random.key(1), st, {**good, "agent_0": jnp.int32(0)})
    # The vmapped (1,) of JaxMARL's IPPO is one action per env, not a wrong shape.
    sts = jax.vmap(ma.reset)(jax.random.split(jax.random.key(0), 4))[1]
    acts = {a: jnp.zeros((4, 1), jnp.int32) for a in ma.agents}
    _, _, r, _, _ = jax.vmap(ma.step)(jax.random.split(jax.random.key(1), 4), sts, acts)
    assert r["joint_0"].shape == (4,)


@pytest.mark.parametrize("name", ["paper_scara", "puma560_pose"])
def test_agents_and_spaces(name):
    ma = dmarl_jax.make_multi_agent(name)
    env = ma.env
    J, A = env.spec.n_joints, env.spec.n_actions
    assert ma.agents == [f"joint_{i}" for i in range(J)] and ma.num_agents == J
    assert set(ma.observation_spaces) == set(ma.action_spaces) == set(ma.agents)
    obs, st = ma.reset(jax.random.key(0))
    for a in ma.agents:
        sp = ma.action_space(a)
        assert sp is ma.action_spaces[a] and sp.n == A and sp.shape == ()
        assert bool(sp.contains(sp.sample(jax.random.key(1)))) and not bool(sp.contains(jnp.int32(A)))
        osp = ma.observation_space(a)
        assert osp.shape == (1,) and obs[a].shape == (1,) and obs[a].dtype == jnp.int32
        assert bool(osp.contains(obs[a])) and int(osp.high) == env.spec.n_states - 1
    assert ma.name == name and ma.max_steps == env.spec.max_steps
    assert ma.world_state(st).shape == (ma.world_state_size,) and ma.world_state(st).dtype == jnp.float32
    with pytest.raises(KeyError, match="joint_0 .. joint_"):
        ma.observation_space("agent_0")
    avail = ma.get_avail_actions(st)
    assert all(avail[a].shape == (A,) and bool(avail[a].all()) for a in ma.agents)


def test_continuous_observation_is_own_joint_shared_features_and_one_hot_id():
    ma = dmarl_jax.make_multi_agent("puma560", observation={"kind": "continuous"})
    env, p, J = ma.env, ma.params, ma.num_agents
    _, st = ma.reset(jax.random.key(2))
    st = st._replace(q=jnp.asarray([0.3, -0.2, 0.5, 1.0, -1.5, 2.0], jnp.float32))
    obs, flat = ma.get_obs(st), np.asarray(env.get_obs(st, p))
    q = np.asarray(st.q)
    for i, a in enumerate(ma.agents):
        o = np.asarray(obs[a])
        assert o.shape == (2 + 9 + J,) == ma.observation_space(a).shape and o.dtype == np.float32
        np.testing.assert_allclose(o[:2], [np.cos(q[i]), np.sin(q[i])], atol=1e-6)
        np.testing.assert_array_equal(o[2:11], flat[2 * J :])
        np.testing.assert_array_equal(o[11:], np.eye(J)[i])
        assert bool(ma.observation_space(a).contains(o))
    # The world state is the single-agent continuous observation whatever the agents see.
    tab = dmarl_jax.make_multi_agent("puma560")
    np.testing.assert_array_equal(np.asarray(tab.world_state(st)), flat)
    np.testing.assert_array_equal(np.asarray(ma.world_state(st)), flat)
    assert tab.world_state_size == ma.world_state_size == 2 * J + 9


def test_the_pose_world_state_and_views_are_reach_envs_continuous_pose_observation():
    ma = dmarl_jax.make_multi_agent("puma560_pose", observation={"kind": "continuous"})
    flat_env, p = dmarl_jax.make("puma560_pose", observation={"kind": "continuous"})
    obs, st = ma.reset(jax.random.key(4))
    J = ma.num_agents
    w = np.asarray(ma.world_state(st))
    assert w.shape == (2 * J + 15,) == (ma.world_state_size,)
    np.testing.assert_allclose(w, np.asarray(flat_env.get_obs(st, p)), atol=1e-6)  # jitted against eager
    for i, a in enumerate(ma.agents):  # its joint's two, the 15 shared (position and orientation), its id
        want = np.concatenate([w[2 * i : 2 * i + 2], w[2 * J :], np.eye(J)[i]])
        np.testing.assert_allclose(np.asarray(obs[a]), want, atol=1e-6)
        assert ma.observation_space(a).shape == (2 + 15 + J,) and ma.observation_space(a).contains(obs[a])


def test_reset_state_replaces_the_drawn_reset():
    ma = _planar()
    _, st = ma.reset(jax.random.key(0))
    _, other = ma.reset(jax.random.key(9))
    st = st._replace(t=jnp.int32(24))  # the next step hits the limit
    acts = {a: jnp.int32(2) for a in ma.agents}
    obs, new, _, d, _ = ma.step(jax.random.key(1), st, acts, reset_state=other)
    assert bool(d["__all__"])
    np.testing.assert_array_equal(np.asarray(new.goal), np.asarray(other.goal))
    np.testing.assert_array_equal(np.asarray(obs["joint_0"]), np.asarray(ma.get_obs(other)["joint_0"]))


@SLOW  # jaxmarl's import (all of its environments) takes seconds
def test_jaxmarls_log_wrapper_under_vmap_and_jit_counts_the_episodes():
    pytest.importorskip("jaxmarl")
    from jaxmarl.wrappers.baselines import LogWrapper

    ma = _planar()
    env = LogWrapper(ma)
    B, T = 8, 60
    obs, st = jax.vmap(env.reset)(jax.random.split(jax.random.key(0), B))

    @jax.jit
    def roll(st, key):
        def one(st, k):
            ka, ks = jax.random.split(k)
            a = jax.random.randint(ka, (ma.num_agents, B), 0, ma.env.spec.n_actions)
            acts = {ag: a[i] for i, ag in enumerate(ma.agents)}
            _, st, r, d, info = jax.vmap(env.step)(jax.random.split(ks, B), st, acts)
            return st, (r["joint_0"], d["__all__"], info)

        return jax.lax.scan(one, st, jax.random.split(key, T))

    _, (r, d, info) = roll(st, jax.random.key(1))
    r, d = np.asarray(r), np.asarray(d)
    assert info["returned_episode"].shape == (T, B, ma.num_agents) and info["terminated"].shape == (T, B, ma.num_agents)
    # LogWrapper's returned returns are the sums of the shared reward over each episode, counted here.
    ret, lengths = np.zeros(B), np.zeros(B)
    for t in range(T):
        ret, lengths = ret + r[t], lengths + 1
        for b in np.flatnonzero(d[t]):
            np.testing.assert_allclose(np.asarray(info["returned_episode_returns"])[t, b], ret[b], rtol=1e-5)
            assert np.all(np.asarray(info["returned_episode_lengths"])[t, b] == lengths[b])
            ret[b], lengths[b] = 0.0, 0.0
    assert d.sum() >= B  # every env finished an episode


@SLOW
def test_an_ippo_style_loop_trains_a_shared_policy():
    """JaxMARL's IPPO layout: envs vmapped under LogWrapper, the agents'
    observations batched into one actor batch, actions of shape (1,) per
    env, a shared linear softmax policy improved by a policy gradient."""
    pytest.importorskip("jaxmarl")
    from jaxmarl.wrappers.baselines import LogWrapper

    ma = _planar(observation={"kind": "continuous"})
    env = LogWrapper(ma)
    B, T, UPDATES, J = 16, 32, 4, ma.num_agents
    D, A = ma.observation_space("joint_0").shape[0], ma.action_space("joint_0").n
    batchify = lambda x: jnp.stack([x[a] for a in ma.agents]).reshape(J * B, -1)
    unbatchify = lambda x: {a: x.reshape(J, B, -1)[i] for i, a in enumerate(ma.agents)}

    def rollout(w, st, obs, key):
        def one(carry, k):
            st, obs = carry
            ka, ks = jax.random.split(k)
            x = batchify(obs)
            a = jax.random.categorical(ka, x @ w)
            obs, st, r, d, info = jax.vmap(env.step)(jax.random.split(ks, B), st, unbatchify(a))
            return (st, obs), (x, a, batchify(r)[:, 0], info["returned_episode_returns"])

        return jax.lax.scan(one, (st, obs), jax.random.split(key, T))

    def loss(w, x, a, adv):
        logp = jax.nn.log_softmax(x @ w)
        return -jnp.mean(jnp.take_along_axis(logp, a[..., None], -1)[..., 0] * adv)

    @jax.jit
    def update(w, st, obs, key):
        (st, obs), (x, a, r, rets) = rollout(w, st, obs, key)
        togo = jnp.cumsum(r[::-1], axis=0)[::-1]
        adv = (togo - togo.mean()) / (togo.std() + 1e-8)
        w = w - 0.1 * jax.grad(loss)(w, x, a, adv)
        return w, st, obs, rets

    obs, st = jax.vmap(env.reset)(jax.random.split(jax.random.key(0), B))
    w0 = w = jnp.zeros((D, A), jnp.float32)
    for u in range(UPDATES):
        w, st, obs, rets = update(w, st, obs, jax.random.key(10 + u))
        assert rets.shape == (T, B, J) and bool(jnp.all(jnp.isfinite(rets)))
    assert bool(jnp.all(jnp.isfinite(w))) and float(jnp.abs(w - w0).max()) > 0
