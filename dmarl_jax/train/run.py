"""One MA-SARSA restart as pure functions: its random draws, its per-episode
tables, its initial state, and one iteration of its loop.

An iteration is one :meth:`dmarl_jax.core.env.ReachEnv.autostep` (a step,
or the reset of the next episode right after one ended), the selection of
every agent's next action from the rows gathered at its new state, and the
TD update of the previous state-action of every agent with the shared
reward, through the run's learner and architecture values.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from dmarl_jax.agents import schedules
from dmarl_jax.agents.td import td_error
from dmarl_jax.core import random, rewards
from dmarl_jax.core.env import EnvState, ReachEnv, uniforms_from_bits
from dmarl_jax.core.goals import goal_position
from dmarl_jax.train.spec import Params, RunState, TrainResult, TrainSpec

# Draw indices at and above this one are the episodes' goals (index
# GOAL_DRAW + e); the loop's iterations use 0, 1, 2, ...
GOAL_DRAW = 1 << 31


def draw_words(key, index, n_words: int) -> jnp.ndarray:
    """The uint32 words of draw ``index`` of a run: iteration n of the loop
    uses draw n (its first words choose the actions); the goal of episode e
    uses draw GOAL_DRAW + e. One unrolled Threefry evaluation
    (:mod:`dmarl_jax.core.random`)."""
    return random.draw_words(key, index, n_words)


def episode_goals(spec: TrainSpec, key, params: Params) -> jnp.ndarray:
    """[K, G] the goals of a run's K episodes (G = ``spec.env.goal_size``),
    each from its own draw."""
    env = ReachEnv(spec.env)
    G = spec.env.n_goal_uniforms
    idx = jnp.uint32(GOAL_DRAW) + jnp.arange(spec.episodes, dtype=jnp.uint32)
    words = jax.vmap(lambda i: draw_words(key, i, G))(idx)
    return jax.vmap(lambda w: env.sample_goal(uniforms_from_bits(w), params.env))(words)


def _schedule(fixed, traced, K):
    """[K] float32 values of episodes 0..K-1: the fixed schedule if given,
    else the traced exponential one."""
    ep = jnp.arange(K)
    if fixed is None:
        return traced(ep)
    return jnp.broadcast_to(jnp.asarray(fixed(ep), jnp.float32), (K,))


def episode_tables(spec: TrainSpec, key, params: Params):
    """(goals [K, G], epsilon [K], alpha [K], the ``rotated`` kinematics'
    JointTrigTables or None) of a run's K episodes: what a run computes
    before its loop."""
    ap, K = params.agent, spec.episodes
    env = ReachEnv(spec.env)
    return (
        episode_goals(spec, key, params),
        _schedule(spec.epsilon_schedule, schedules.exponential(ap.epsilon, ap.epsilon_decay, ap.epsilon_min), K),
        _schedule(spec.alpha_schedule, schedules.exponential(ap.alpha, ap.alpha_decay, ap.alpha_min), K),
        env.trig_tables(params.env) if env.rotated else None,
    )


def initial_state(spec: TrainSpec, key, params: Params, tables) -> RunState:
    """A run before its first iteration (which resets for episode 0)."""
    J, K = spec.env.n_joints, spec.episodes
    N, S, A = spec.table_shape
    n_trace = len(spec.trace_episodes)
    goals, epsilon, alpha, trig = tables
    episodes = jnp.concatenate([goals, epsilon[:, None], alpha[:, None]], axis=-1)
    init_extra = spec.learner.init_extra
    return RunState(
        key=key,
        n=jnp.zeros((), jnp.int32),
        fresh=jnp.ones((), bool),
        env=EnvState(
            q=params.env.robot.home, goal=goals[0], t=jnp.zeros((), jnp.int32), trig=None if trig is None else trig.home
        ),
        trig=trig,
        obs=jnp.zeros((N,), jnp.int32),
        act=jnp.zeros((N,), jnp.int32),
        ep=jnp.zeros((), jnp.int32),
        ret=jnp.zeros((), jnp.float32),
        q=jnp.full((N, S, A), params.agent.q_init, jnp.float32),
        # Only the learners and options that use them carry these.
        extra=(init_extra((N, S, A), params.agent) if init_extra is not None else jnp.zeros((0,), jnp.float32)),
        d_prev=jnp.zeros((1 if spec.shaping else 0,), jnp.float32),
        episodes=episodes,
        logs=jnp.zeros((K, 4), jnp.float32),
        start_distance=jnp.zeros((K,), jnp.float32),
        trace_q=jnp.full((n_trace, spec.env.max_steps + 1, J), jnp.nan, jnp.float32),
        trace_goal=jnp.full((n_trace, 3), jnp.nan, jnp.float32),
    )


def make_init(spec: TrainSpec):
    """Returns ``init(key, params) -> RunState`` for one run: its first
    iteration is the reset of episode 0."""

    def init(key, params: Params) -> RunState:
        return initial_state(spec, key, params, episode_tables(spec, key, params))

    return init


def make_step(spec: TrainSpec):
    """Returns ``step(state, params) -> state``: one loop iteration of one
    run (vmappable)."""
    env = ReachEnv(spec.env)
    K, G = spec.episodes, spec.env.goal_size
    n_agents, S, _ = spec.table_shape
    arch, learner, tie_break = spec.architecture, spec.learner, spec.tie_break
    W = spec.select_words
    trace_eps = jnp.asarray(spec.trace_episodes, jnp.int32).reshape(-1)
    n_trace = len(spec.trace_episodes)
    agent_ids = jnp.arange(n_agents)

    def trace_slot(ep):
        hit = trace_eps == ep
        return jnp.where(jnp.any(hit), jnp.argmax(hit), n_trace)  # n_trace: dropped

    def step(st: RunState, params: Params) -> RunState:
        active = st.ep < K
        fresh = st.fresh
        words = draw_words(st.key, st.n, spec.words_per_step)
        ep_c = jnp.minimum(st.ep, K - 1)
        episode = st.episodes[ep_c]
        eps, alpha = episode[G], episode[G + 1]

        # The env's step, or (fresh) the start of episode ep towards its goal.
        obs_env, env_new, r, reached, truncated, info = env.autostep(
            st.env, arch.env_actions(st.act, spec.env), params.env, fresh, episode[:G], st.trig
        )
        dist = info["distance"]
        term = reached & active
        trunc = truncated & active
        is_step = active & ~fresh
        if spec.shaping:
            # A reset iteration's reward is never used, so it needs no mask.
            r = r + rewards.shaping(st.d_prev[0], dist, reached, params.env.reward)
        obs_new = arch.states(obs_env, spec.env)
        # Each agent's row at its new state, gathered once: the selection and
        # the TD target both read it.
        rows = st.q[agent_ids, obs_new]  # [N, A]
        act_new = arch.select(rows, eps, words[:W], spec.env, tie_break)

        # TD update of every agent with the shared reward; no bootstrap at
        # termination (unless bootstrap_terminal), bootstrap at truncation;
        # none in a reset iteration.
        q_sa = st.q[agent_ids, st.obs, st.act]
        gamma = params.agent.gamma
        discount = gamma if spec.bootstrap_terminal else jnp.where(term, 0.0, gamma)
        delta = jax.vmap(lambda q_a, row, a: td_error(learner, q_a, r, discount, row, a, eps, tie_break))(
            q_sa, rows, act_new
        )
        s_idx = jnp.where(is_step, st.obs, S)  # out of bounds: dropped
        u = uniforms_from_bits(words[W:]) if learner.uniforms else None
        extra_sa = st.extra[agent_ids, st.obs, st.act] if learner.init_extra is not None else None
        inc, extra_new = jax.vmap(lambda d, e, x: learner.update(d, alpha, e, x, params.agent))(delta, extra_sa, u)
        q = st.q.at[agent_ids, s_idx, st.act].add(inc, mode="drop")
        extra = st.extra
        if extra_sa is not None:
            # Written where Q is written (dropped otherwise).
            extra = st.extra.at[agent_ids, s_idx, st.act].set(extra_new, mode="drop")

        ended = term | trunc
        ret = st.ret + jnp.where(is_step, r, 0.0)
        log_idx = jnp.where(ended, st.ep, K)
        logs = st.logs.at[log_idx].set(
            jnp.stack([env_new.t.astype(jnp.float32), term.astype(jnp.float32), ret, dist]), mode="drop"
        )
        start_distance = st.start_distance.at[jnp.where(active & fresh, st.ep, K)].set(dist, mode="drop")

        trace_q, trace_goal = st.trace_q, st.trace_goal
        if n_trace:
            slot = jnp.where(active, trace_slot(st.ep), n_trace)
            trace_q = trace_q.at[slot, env_new.t].set(env_new.q, mode="drop")
            trace_goal = trace_goal.at[jnp.where(fresh, slot, n_trace)].set(goal_position(env_new.goal), mode="drop")

        keep = lambda new, old: jnp.where(active, new, old)
        return st._replace(
            n=st.n + active.astype(jnp.int32),
            fresh=keep(ended, fresh),
            env=jax.tree.map(keep, env_new, st.env),
            obs=keep(obs_new, st.obs),
            act=keep(act_new, st.act),
            ep=st.ep + ended.astype(jnp.int32),
            ret=keep(jnp.where(ended, 0.0, ret), st.ret),
            q=q,
            extra=extra,
            d_prev=keep(jnp.reshape(dist, (1,)), st.d_prev) if spec.shaping else st.d_prev,
            logs=logs,
            start_distance=start_distance,
            trace_q=trace_q,
            trace_goal=trace_goal,
        )

    return step


def result(spec: TrainSpec, st: RunState) -> TrainResult:
    """The outputs of a finished run's state."""
    q = st.q if spec.return_q else jnp.zeros(st.q.shape[:-3] + (0,), jnp.float32)
    steps = st.logs[..., 0].astype(jnp.int32)
    return TrainResult(
        steps=steps,
        success=st.logs[..., 1] > 0,
        returns=st.logs[..., 2],
        final_distance=st.logs[..., 3],
        start_distance=st.start_distance,
        total_steps=jnp.sum(steps, axis=-1),
        q_tables=q,
        trace_q=st.trace_q,
        trace_goal=st.trace_goal,
    )
