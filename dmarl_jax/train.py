"""Training: one MA-SARSA restart for K episodes as a pure function, and a
batch of restarts and settings advancing in lockstep as one program."""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

from dmarl_jax import agents, schedules
from dmarl_jax.env import EnvParams, EnvSpec, EnvState, ReachEnv, uniforms_from_bits


@dataclasses.dataclass(frozen=True)
class TrainSpec:
    """Static structure of a run (closes over the compiled program).

    Attributes:
      env: the task's static structure.
      episodes: K, episodes per run.
      learner: one of :data:`dmarl_jax.agents.LEARNERS`.
      trace_episodes: episodes whose joint trajectory is recorded.
      return_q: also return the final Q tables.
    """

    env: EnvSpec
    episodes: int = 100
    learner: str = "sarsa"
    trace_episodes: tuple = ()
    return_q: bool = False

    def __post_init__(self):
        if self.learner not in agents.LEARNERS:
            raise ValueError(f"TrainSpec.learner must be one of {agents.LEARNERS}, got {self.learner!r}")
        if int(self.episodes) < 1:
            raise ValueError(f"TrainSpec.episodes must be >= 1, got {self.episodes!r}")
        bad = [e for e in self.trace_episodes if not 0 <= e < self.episodes]
        if bad:
            raise ValueError(f"TrainSpec.trace_episodes must lie in [0, {self.episodes}), got {bad}")

    @property
    def words_per_step(self) -> int:
        """uint32 random words one step draws: J for the next actions, J for
        the first actions of a new episode, and the goal's uniforms."""
        return 2 * self.env.n_joints + self.env.n_goal_uniforms


class Params(NamedTuple):
    """Everything a sweep may vary: a pytree of traced arrays."""

    env: EnvParams
    agent: agents.AgentParams


class RunState(NamedTuple):
    """Carry of one run. Shapes: J joints, S states, A actions, K episodes."""

    key: jax.Array
    n: jnp.ndarray  # int32, steps taken so far (indexes the random draws)
    env: EnvState
    obs: jnp.ndarray  # [J] int32
    act: jnp.ndarray  # [J] int32 action to take next
    ep: jnp.ndarray  # int32 current episode
    ret: jnp.ndarray  # float32 return of the current episode so far
    q: jnp.ndarray  # [J, S, A] float32
    steps: jnp.ndarray  # [K] int32
    success: jnp.ndarray  # [K] bool
    returns: jnp.ndarray  # [K] float32
    final_distance: jnp.ndarray  # [K] float32
    start_distance: jnp.ndarray  # [K] float32
    trace_q: jnp.ndarray  # [T, max_steps + 1, J] float32
    trace_goal: jnp.ndarray  # [T, 3] float32


class TrainResult(NamedTuple):
    """Per-run outputs (a leading batch axis when batched).

    steps: [K] steps of each episode; success: [K] goal reached;
    returns: [K] sum of rewards; final_distance, start_distance: [K] distance
    to the goal at the end and at the start of each episode; total_steps:
    steps over all episodes; q_tables: [J, S, A] final tables (empty unless
    ``return_q``); trace_q: [T, max_steps + 1, J] joint path of each traced
    episode (NaN after its end); trace_goal: [T, 3].
    """

    steps: jnp.ndarray
    success: jnp.ndarray
    returns: jnp.ndarray
    final_distance: jnp.ndarray
    start_distance: jnp.ndarray
    total_steps: jnp.ndarray
    q_tables: jnp.ndarray
    trace_q: jnp.ndarray
    trace_goal: jnp.ndarray


def draw_words(key, index, n_words: int) -> jnp.ndarray:
    """The uint32 words of draw ``index`` of a run: index 0 is the initial
    reset, index n + 1 is step n. A NumPy reference replays these."""
    return jax.random.bits(jax.random.fold_in(key, index), (n_words,), jnp.uint32)


def _select(q, obs, epsilon, words):
    """[J] epsilon-greedy actions, one agent per row of q [J, S, A]."""
    rows = q[jnp.arange(q.shape[0]), obs]  # [J, A]
    return jax.vmap(agents.epsilon_greedy, in_axes=(0, None, 0))(rows, epsilon, words)


def make_step(spec: TrainSpec):
    """Returns ``step(state, params) -> state`` for one run (vmappable)."""
    env = ReachEnv(spec.env)
    J, K = spec.env.n_joints, spec.episodes
    S = spec.env.n_states
    trace_eps = jnp.asarray(spec.trace_episodes, jnp.int32).reshape(-1)
    n_trace = len(spec.trace_episodes)
    joints = jnp.arange(J)

    def trace_slot(ep):
        hit = trace_eps == ep
        return jnp.where(jnp.any(hit), jnp.argmax(hit), n_trace)  # n_trace: dropped

    def step(st: RunState, params: Params) -> RunState:
        ap = params.agent
        active = st.ep < K
        words = draw_words(st.key, st.n + 1, spec.words_per_step)
        eps = schedules.exponential(ap.epsilon, ap.epsilon_decay, ap.epsilon_min)(st.ep)
        alpha = schedules.exponential(ap.alpha, ap.alpha_decay, ap.alpha_min)(st.ep)

        env_next, pos, r, term, trunc, dist = env.transition(st.env, st.act, params.env)
        obs_next = env.observe(env_next, params.env, pos)
        act_next = _select(st.q, obs_next, eps, words[:J])

        # TD update of every agent with the shared reward; no bootstrap at
        # termination, bootstrap at truncation.
        q_sa = st.q[joints, st.obs, st.act]
        discount = jnp.where(term, 0.0, ap.gamma)
        if spec.learner == "q_learning":
            boot = jnp.max(st.q[joints, obs_next, :], axis=-1)
        else:
            boot = st.q[joints, obs_next, act_next]
        delta = r + discount * boot - q_sa
        inc = agents.learning_step(spec.learner, delta, alpha, ap.alpha_neg)
        s_idx = jnp.where(active, st.obs, S)  # out of bounds: dropped when done
        q = st.q.at[joints, s_idx, st.act].add(inc, mode="drop")

        ended = term | trunc
        ret = st.ret + r
        log_idx = jnp.where(active & ended, st.ep, K)
        steps = st.steps.at[log_idx].set(env_next.t, mode="drop")
        success = st.success.at[log_idx].set(term, mode="drop")
        returns = st.returns.at[log_idx].set(ret, mode="drop")
        final_distance = st.final_distance.at[log_idx].set(dist, mode="drop")

        # A new episode starts with the updated tables.
        u_goal = uniforms_from_bits(words[2 * J:])
        env_reset = env.reset_from_uniforms(u_goal, params.env, env_next.q)
        pos_reset = env.position(env_reset, params.env)
        obs_reset = env.observe(env_reset, params.env, pos_reset)
        eps_reset = schedules.exponential(ap.epsilon, ap.epsilon_decay, ap.epsilon_min)(st.ep + 1)
        act_reset = _select(q, obs_reset, eps_reset, words[J:2 * J])
        start_idx = jnp.where(active & ended, st.ep + 1, K)
        start_distance = st.start_distance.at[start_idx].set(
            jnp.sqrt(jnp.sum(jnp.square(env_reset.goal - pos_reset))), mode="drop")

        trace_q, trace_goal = st.trace_q, st.trace_goal
        if n_trace:
            trace_q = trace_q.at[jnp.where(active, trace_slot(st.ep), n_trace), env_next.t].set(
                env_next.q, mode="drop")
            new_slot = jnp.where(active & ended, trace_slot(st.ep + 1), n_trace)
            trace_q = trace_q.at[new_slot, 0].set(env_reset.q, mode="drop")
            trace_goal = trace_goal.at[new_slot].set(env_reset.goal, mode="drop")

        pick = lambda a, b: jnp.where(ended, a, b)
        keep = lambda new, old: jnp.where(active, new, old)
        env_state = jax.tree.map(lambda a, b, old: keep(pick(a, b), old),
                                 env_reset, env_next, st.env)
        return RunState(
            key=st.key,
            n=st.n + active.astype(jnp.int32),
            env=env_state,
            obs=keep(pick(obs_reset, obs_next), st.obs),
            act=keep(pick(act_reset, act_next), st.act),
            ep=st.ep + (active & ended).astype(jnp.int32),
            ret=keep(jnp.where(ended, 0.0, ret), st.ret),
            q=q, steps=steps, success=success, returns=returns,
            final_distance=final_distance, start_distance=start_distance,
            trace_q=trace_q, trace_goal=trace_goal,
        )

    return step


def make_init(spec: TrainSpec):
    """Returns ``init(key, params) -> RunState`` for one run."""
    env = ReachEnv(spec.env)
    J, K, S, A = spec.env.n_joints, spec.episodes, spec.env.n_states, spec.env.n_actions
    n_trace = len(spec.trace_episodes)

    def init(key, params: Params) -> RunState:
        ap = params.agent
        words = draw_words(key, 0, spec.words_per_step)
        q = jnp.full((J, S, A), ap.q_init, jnp.float32)
        env_state = env.reset_from_uniforms(uniforms_from_bits(words[2 * J:]), params.env)
        pos = env.position(env_state, params.env)
        obs = env.observe(env_state, params.env, pos)
        act = _select(q, obs, ap.epsilon, words[J:2 * J])
        trace_q = jnp.full((n_trace, spec.env.max_steps + 1, J), jnp.nan, jnp.float32)
        trace_goal = jnp.full((n_trace, 3), jnp.nan, jnp.float32)
        if n_trace and spec.trace_episodes[0] == 0:
            trace_q = trace_q.at[0, 0].set(env_state.q)
            trace_goal = trace_goal.at[0].set(env_state.goal)
        start_distance = jnp.zeros((K,), jnp.float32).at[0].set(
            jnp.sqrt(jnp.sum(jnp.square(env_state.goal - pos))))
        return RunState(
            key=key, n=jnp.zeros((), jnp.int32), env=env_state, obs=obs, act=act,
            ep=jnp.zeros((), jnp.int32), ret=jnp.zeros((), jnp.float32), q=q,
            steps=jnp.zeros((K,), jnp.int32), success=jnp.zeros((K,), bool),
            returns=jnp.zeros((K,), jnp.float32),
            final_distance=jnp.zeros((K,), jnp.float32), start_distance=start_distance,
            trace_q=trace_q, trace_goal=trace_goal,
        )

    return init


def _result(spec: TrainSpec, st: RunState) -> TrainResult:
    q = st.q if spec.return_q else jnp.zeros(st.q.shape[:-3] + (0,), jnp.float32)
    return TrainResult(
        steps=st.steps, success=st.success, returns=st.returns,
        final_distance=st.final_distance, start_distance=st.start_distance,
        total_steps=st.n, q_tables=q, trace_q=st.trace_q, trace_goal=st.trace_goal,
    )


def make_train_batch(spec: TrainSpec):
    """Returns ``train_batch(keys [B], params [B, ...]) -> TrainResult [B]``.

    All B runs advance one step per iteration of a single ``while_loop``; a
    run that ends an episode starts its next one in the same iteration, and a
    run that has finished its K episodes is frozen (its updates are dropped,
    never written as a masked copy of its tables). The loop stops as soon as
    every run has its K episodes, so its length is the longest run's total
    step count, not K x max_steps. Each run's numbers depend only on its own
    key and params, never on the batch it is in.
    """
    step = jax.vmap(make_step(spec))
    init = jax.vmap(make_init(spec))
    K = spec.episodes

    def run(keys, params):
        st = init(keys, params)
        st = jax.lax.while_loop(lambda s: jnp.any(s.ep < K), lambda s: step(s, params), st)
        return _result(spec, st)

    def train_batch(keys, params: Params) -> TrainResult:
        if keys.shape[0] == 1:
            # XLA compiles a batch of one as scalar code whose sin/cos round
            # differently from the vectorised code of larger batches; running
            # the run twice keeps its numbers bit-identical to any batch.
            pair = jax.tree.map(lambda x: jnp.concatenate([x, x]), (keys, params))
            return jax.tree.map(lambda x: x[:1], run(*pair))
        return run(keys, params)

    return train_batch


def make_train(spec: TrainSpec):
    """Returns ``train(key, params) -> TrainResult`` for one restart.

    Pure and vmappable; ``jax.vmap(train)`` gives the same numbers as
    :func:`make_train_batch` (which is the faster way to batch: vmapping a
    ``while_loop`` selects between whole carries every iteration).
    """
    batch = make_train_batch(spec)

    def train(key, params: Params) -> TrainResult:
        out = batch(key[None], jax.tree.map(lambda x: x[None], params))
        return jax.tree.map(lambda x: x[0], out)

    return train
