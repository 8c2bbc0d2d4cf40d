"""Training: one MA-SARSA restart for K episodes as a pure function, and a
batch of restarts and settings advancing in lockstep as one program."""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

from dmarl_jax import agents, centralized, random, rewards, schedules
from dmarl_jax.env import EnvParams, EnvSpec, EnvState, ReachEnv, distance, uniforms_from_bits


@dataclasses.dataclass(frozen=True)
class TrainSpec:
    """Static structure of a run (closes over the compiled program).

    Attributes:
      env: the task's static structure.
      episodes: K, episodes per run.
      learner: one of :data:`dmarl_jax.agents.LEARNERS`.
      trace_episodes: episodes whose joint trajectory is recorded.
      return_q: also return the final Q tables.
      architecture: ``per_joint`` (one agent per joint, the paper) or
        ``centralized`` (one agent over the product state and the joint
        action, :mod:`dmarl_jax.centralized`).
      shaping: add the potential-based progress term
        :func:`dmarl_jax.rewards.shaping` to every step's reward.
    """

    env: EnvSpec
    episodes: int = 100
    learner: str = "sarsa"
    trace_episodes: tuple = ()
    return_q: bool = False
    architecture: str = "per_joint"
    shaping: bool = False

    def __post_init__(self):
        if self.architecture not in centralized.ARCHITECTURES:
            raise ValueError(f"TrainSpec.architecture must be one of {centralized.ARCHITECTURES}, "
                             f"got {self.architecture!r}")
        if self.learner not in agents.LEARNERS:
            raise ValueError(f"TrainSpec.learner must be one of {agents.LEARNERS}, got {self.learner!r}")
        if int(self.episodes) < 1:
            raise ValueError(f"TrainSpec.episodes must be >= 1, got {self.episodes!r}")
        bad = [e for e in self.trace_episodes if not 0 <= e < self.episodes]
        if bad:
            raise ValueError(f"TrainSpec.trace_episodes must lie in [0, {self.episodes}), got {bad}")
        if len(set(self.trace_episodes)) != len(self.trace_episodes):
            raise ValueError(f"TrainSpec.trace_episodes must not repeat, got {self.trace_episodes}")

    @property
    def table_shape(self) -> tuple:
        """(agents, states per agent, actions per agent) of the Q tables."""
        return centralized.table_shape(self.architecture, self.env.n_joints, self.env.n_bins,
                                       self.env.n_actions)

    @property
    def n_agents(self) -> int:
        return self.table_shape[0]

    @property
    def select_words(self) -> int:
        """Words of an iteration that choose the actions: one per per-joint
        agent; J + 1 for the centralized agent
        (:func:`dmarl_jax.centralized.epsilon_greedy`)."""
        J = self.env.n_joints
        return J if self.architecture == "per_joint" else J + 1

    @property
    def words_per_step(self) -> int:
        """uint32 random words one loop iteration draws: the action words
        first, then (``lenient`` only) one per agent for its leniency draw,
        so the other learners' draws are unchanged."""
        extra = self.n_agents if self.learner == "lenient" else 0
        return self.select_words + extra


class Params(NamedTuple):
    """Everything a sweep may vary: a pytree of traced arrays."""

    env: EnvParams
    agent: agents.AgentParams


class RunState(NamedTuple):
    """Carry of one run. Shapes: N agents (J per-joint, or 1 centralized),
    S states and A actions per agent, J joints, K episodes.

    An iteration of the loop is either a *step* (apply the actions, reward,
    TD update) or, right after an episode ended (``fresh``), the *reset* of
    the next episode (new goal, start pose, first actions). Both share one
    forward-kinematics, observation and action-selection pass.
    """

    key: jax.Array
    n: jnp.ndarray  # int32 iterations so far (indexes the random draws)
    fresh: jnp.ndarray  # bool: this iteration resets for episode ``ep``
    env: EnvState
    obs: jnp.ndarray  # [N] int32
    act: jnp.ndarray  # [N] int32 action to take next
    ep: jnp.ndarray  # int32 current episode
    ret: jnp.ndarray  # float32 return of the current episode so far
    q: jnp.ndarray  # [N, S, A] float32
    temp: jnp.ndarray  # lenient: [N, S, A] float32 temperatures; others [0]
    d_prev: jnp.ndarray  # shaping: [1] float32 distance before the step; otherwise [0]
    goals: jnp.ndarray  # [K, 3] float32 goal of every episode
    epsilon: jnp.ndarray  # [K] float32 epsilon of every episode
    alpha: jnp.ndarray  # [K] float32 learning rate of every episode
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
    steps over all episodes; q_tables: [N, S, A] final tables (empty unless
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


# Draw indices at and above this one are the episodes' goals (index
# GOAL_DRAW + e); the loop's iterations use 0, 1, 2, ...
GOAL_DRAW = 1 << 31


def draw_words(key, index, n_words: int) -> jnp.ndarray:
    """The uint32 words of draw ``index`` of a run: iteration n of the loop
    uses draw n (its J words choose the J actions); the goal of episode e
    uses draw GOAL_DRAW + e. One unrolled Threefry evaluation
    (:mod:`dmarl_jax.random`); a NumPy reference replays these."""
    return random.draw_words(key, index, n_words)


def episode_goals(spec: TrainSpec, key, params: Params) -> jnp.ndarray:
    """[K, 3] the goals of a run's K episodes, each from its own draw."""
    env = ReachEnv(spec.env)
    G = spec.env.n_goal_uniforms
    idx = jnp.uint32(GOAL_DRAW) + jnp.arange(spec.episodes, dtype=jnp.uint32)
    words = jax.vmap(lambda i: draw_words(key, i, G))(idx)
    return jax.vmap(lambda w: env.sample_goal(uniforms_from_bits(w), params.env))(words)


def make_step(spec: TrainSpec):
    """Returns ``step(state, params) -> state``: one loop iteration of one
    run (vmappable)."""
    env = ReachEnv(spec.env)
    J, K = spec.env.n_joints, spec.episodes
    n_agents, S, _ = spec.table_shape
    A_joint = spec.env.n_actions
    central = spec.architecture == "centralized"
    W = spec.select_words
    trace_eps = jnp.asarray(spec.trace_episodes, jnp.int32).reshape(-1)
    n_trace = len(spec.trace_episodes)
    agent_ids = jnp.arange(n_agents)

    def trace_slot(ep):
        hit = trace_eps == ep
        return jnp.where(jnp.any(hit), jnp.argmax(hit), n_trace)  # n_trace: dropped

    def step(st: RunState, params: Params) -> RunState:
        ep_p = params.env
        active = st.ep < K
        fresh = st.fresh
        words = draw_words(st.key, st.n, spec.words_per_step)
        ep_c = jnp.minimum(st.ep, K - 1)
        eps, alpha, goal_new = st.epsilon[ep_c], st.alpha[ep_c], st.goals[ep_c]

        # A step moves the joints; a reset puts them at the start pose.
        q_start = ep_p.robot.home if spec.env.start == "home" else st.env.q
        joint_act = centralized.decode_action(st.act, J, A_joint) if central else st.act
        q_new = jnp.where(fresh, q_start, env.move(st.env.q, joint_act, ep_p))
        goal = jnp.where(fresh, goal_new, st.env.goal)
        t = jnp.where(fresh, 0, st.env.t + 1)
        pos = env.position(EnvState(q_new, goal, t), ep_p)
        dist = distance(goal, pos)
        reached, truncated, r = env.outcome(q_new, t, dist, ep_p)
        is_step = active & ~fresh
        term = reached & is_step
        trunc = truncated & is_step
        if spec.shaping:
            # A reset iteration's reward is never used, so it needs no mask.
            r = r + rewards.shaping(st.d_prev[0], dist, reached, ep_p.reward)
        env_new = EnvState(q=q_new, goal=goal, t=t)
        obs_new = env.observe(env_new, ep_p, pos)
        if central:
            obs_new = centralized.encode_state(obs_new, spec.env.n_bins)
        # Each agent's row at its new state, gathered once: the selection and
        # the TD target both read it.
        rows = st.q[agent_ids, obs_new]  # [N, A]
        if central:
            act_new = centralized.epsilon_greedy(rows[0], eps, words[:W], J, A_joint)[None]
        else:
            act_new = jax.vmap(agents.epsilon_greedy, in_axes=(0, None, 0))(rows, eps, words[:W])

        # TD update of every agent with the shared reward; no bootstrap at
        # termination, bootstrap at truncation; none in a reset iteration.
        q_sa = st.q[agent_ids, st.obs, st.act]
        discount = jnp.where(term, 0.0, params.agent.gamma)
        if spec.learner in agents.MAX_TARGET_LEARNERS:
            boot = agents.row_max(rows)
        else:
            boot = agents.action_value(rows, act_new)
        delta = r + discount * boot - q_sa
        s_idx = jnp.where(is_step, st.obs, S)  # out of bounds: dropped
        temp = st.temp
        if spec.learner == "lenient":
            u = uniforms_from_bits(words[W:])
            inc = agents.lenient_step(delta, alpha, st.temp[agent_ids, st.obs, st.act],
                                      params.agent.lenient_k, u)
            # Every update of (s, a) cools it, forgiven or not.
            temp = st.temp.at[agent_ids, s_idx, st.act].multiply(params.agent.lenient_decay, mode="drop")
        else:
            inc = agents.learning_step(spec.learner, delta, alpha, params.agent.alpha_neg)
        q = st.q.at[agent_ids, s_idx, st.act].add(inc, mode="drop")

        ended = term | trunc
        ret = st.ret + jnp.where(is_step, r, 0.0)
        log_idx = jnp.where(ended, st.ep, K)
        steps = st.steps.at[log_idx].set(t, mode="drop")
        success = st.success.at[log_idx].set(term, mode="drop")
        returns = st.returns.at[log_idx].set(ret, mode="drop")
        final_distance = st.final_distance.at[log_idx].set(dist, mode="drop")
        start_distance = st.start_distance.at[jnp.where(active & fresh, st.ep, K)].set(
            dist, mode="drop")

        trace_q, trace_goal = st.trace_q, st.trace_goal
        if n_trace:
            slot = jnp.where(active, trace_slot(st.ep), n_trace)
            trace_q = trace_q.at[slot, t].set(q_new, mode="drop")
            trace_goal = trace_goal.at[jnp.where(fresh, slot, n_trace)].set(goal, mode="drop")

        keep = lambda new, old: jnp.where(active, new, old)
        return st._replace(
            n=st.n + active.astype(jnp.int32),
            fresh=keep(ended, fresh),
            env=jax.tree.map(keep, env_new, st.env),
            obs=keep(obs_new, st.obs),
            act=keep(act_new, st.act),
            ep=st.ep + ended.astype(jnp.int32),
            ret=keep(jnp.where(ended, 0.0, ret), st.ret),
            # temp, like q, is only written where is_step (dropped otherwise).
            q=q, temp=temp,
            d_prev=keep(jnp.reshape(dist, (1,)), st.d_prev) if spec.shaping else st.d_prev,
            steps=steps, success=success, returns=returns,
            final_distance=final_distance, start_distance=start_distance,
            trace_q=trace_q, trace_goal=trace_goal,
        )

    return step


def episode_tables(spec: TrainSpec, key, params: Params):
    """(goals [K, 3], epsilon [K], alpha [K]) of a run's K episodes."""
    ap = params.agent
    ep = jnp.arange(spec.episodes)
    return (episode_goals(spec, key, params),
            schedules.exponential(ap.epsilon, ap.epsilon_decay, ap.epsilon_min)(ep),
            schedules.exponential(ap.alpha, ap.alpha_decay, ap.alpha_min)(ep))


def initial_state(spec: TrainSpec, key, params: Params, tables) -> RunState:
    """A run before its first iteration (which resets for episode 0)."""
    J, K = spec.env.n_joints, spec.episodes
    N, S, A = spec.table_shape
    n_trace = len(spec.trace_episodes)
    goals, epsilon, alpha = tables
    return RunState(
        key=key, n=jnp.zeros((), jnp.int32), fresh=jnp.ones((), bool),
        env=EnvState(q=params.env.robot.home, goal=goals[0], t=jnp.zeros((), jnp.int32)),
        obs=jnp.zeros((N,), jnp.int32), act=jnp.zeros((N,), jnp.int32),
        ep=jnp.zeros((), jnp.int32), ret=jnp.zeros((), jnp.float32),
        q=jnp.full((N, S, A), params.agent.q_init, jnp.float32),
        # Only the learners that use them carry these (the default carry
        # stays as small as before).
        temp=(jnp.full((N, S, A), params.agent.lenient_t0, jnp.float32) if spec.learner == "lenient"
              else jnp.zeros((0,), jnp.float32)),
        d_prev=jnp.zeros((1 if spec.shaping else 0,), jnp.float32),
        goals=goals, epsilon=epsilon, alpha=alpha,
        steps=jnp.zeros((K,), jnp.int32), success=jnp.zeros((K,), bool),
        returns=jnp.zeros((K,), jnp.float32),
        final_distance=jnp.zeros((K,), jnp.float32), start_distance=jnp.zeros((K,), jnp.float32),
        trace_q=jnp.full((n_trace, spec.env.max_steps + 1, J), jnp.nan, jnp.float32),
        trace_goal=jnp.full((n_trace, 3), jnp.nan, jnp.float32),
    )


def make_init(spec: TrainSpec):
    """Returns ``init(key, params) -> RunState`` for one run: its first
    iteration is the reset of episode 0."""

    def init(key, params: Params) -> RunState:
        return initial_state(spec, key, params, episode_tables(spec, key, params))

    return init


def _result(spec: TrainSpec, st: RunState) -> TrainResult:
    q = st.q if spec.return_q else jnp.zeros(st.q.shape[:-3] + (0,), jnp.float32)
    return TrainResult(
        steps=st.steps, success=st.success, returns=st.returns,
        final_distance=st.final_distance, start_distance=st.start_distance,
        total_steps=jnp.sum(st.steps, axis=-1), q_tables=q, trace_q=st.trace_q,
        trace_goal=st.trace_goal,
    )


# RunState fields whose batch axis is last in the batched loop (see
# make_train_batch); all others have it first.
_LANES_LAST = ("env", "obs", "act")


def _get_lane(st: RunState, lane) -> RunState:
    """One run's state out of the batched loop's layout."""
    return RunState(**{f: jax.tree.map((lambda x: x[..., lane]) if f in _LANES_LAST else (lambda x: x[lane]),
                                       getattr(st, f)) for f in RunState._fields})


def make_lane_step(spec: TrainSpec):
    """Returns ``step(state, params) -> state``: one iteration of every lane
    of the batched loop (:func:`make_step` vmapped over the lanes).

    Layout: the :data:`_LANES_LAST` fields of ``state`` and every field of
    ``params`` have the lane axis last (:func:`lanes_layout` and
    :func:`params_layout` convert from the batch-first layout of
    ``jax.vmap(make_init(spec))``); the other fields have it first.
    """
    state_axes = RunState(**{f: -1 for f in _LANES_LAST}, **{
        f: 0 for f in RunState._fields if f not in _LANES_LAST})
    return jax.vmap(make_step(spec), in_axes=(state_axes, -1), out_axes=state_axes)


def _to_last(x):
    return jnp.moveaxis(x, 0, -1)


def lanes_layout(st: RunState) -> RunState:
    """A batch-first RunState in the layout of :func:`make_lane_step`."""
    return st._replace(**{f: jax.tree.map(_to_last, getattr(st, f)) for f in _LANES_LAST})


def params_layout(params: Params) -> Params:
    """Batch-first params in the layout of :func:`make_lane_step` (lanes last)."""
    return jax.tree.map(_to_last, params)


def make_train_batch(spec: TrainSpec, lanes: int | None = None):
    """Returns ``train_batch(keys [N], params [N, ...]) -> TrainResult [N]``.

    Runs advance one step per iteration of a single ``while_loop``, on
    ``lanes`` vector lanes (default: one lane per run). A run that ends an
    episode starts its next one at its next iteration; a run that has its K
    episodes is frozen (its updates are dropped, never written as a masked
    copy of its tables). With one lane per run the loop stops when every run
    is done, so its length is the longest run's step count, not
    K x max_steps. With fewer lanes than runs, a lane whose run is done
    hands its results over and starts the next waiting run, so lanes stay
    busy while slow runs finish (lockstep otherwise idles the lanes of the
    fast runs). Either way each run's numbers depend only on its own key and
    params: never on the batch, the lane it ran on, or the lane count.
    """
    init = jax.vmap(make_init(spec))
    K = spec.episodes
    # Layout: per-joint state and params keep the batch axis last, so that a
    # joint's values over all runs are one contiguous vector (the per-run
    # code slices joints); tables and logs keep it first, so that one run's
    # row of actions is contiguous for its gathers and scatters.
    step = make_lane_step(spec)

    def run_all(keys, params):
        st = lanes_layout(init(keys, params))
        params_t = params_layout(params)
        st = jax.lax.while_loop(lambda s: jnp.any(s.ep < K), lambda s: step(s, params_t), st)
        return _result(spec, st)

    def run_lanes(keys, params, L):
        N = keys.shape[0]
        # Per-episode tables of every run, computed up front as one batch
        # (not lane by lane: a batch of one would round its sin/cos
        # differently, see train_batch).
        tables = jax.vmap(lambda k, p: episode_tables(spec, k, p))(keys, params)
        first = lambda tree, i: jax.tree.map(lambda x: x[i], tree)
        st = lanes_layout(jax.vmap(lambda k, p, t: initial_state(spec, k, p, t))(
            keys[:L], first(params, slice(0, L)), first(tables, slice(0, L))))
        params_t = params_layout(first(params, slice(0, L)))
        template = _result(spec, _get_lane(st, 0))
        out = jax.tree.map(lambda x: jnp.zeros((N,) + x.shape, x.dtype), template)

        def run_until_a_run_finishes(st, params_t, lane_run):
            def busy(s):
                return ~jnp.any((s.ep >= K) & (lane_run >= 0)) & jnp.any(s.ep < K)
            return jax.lax.while_loop(busy, lambda s: step(s, params_t), st)

        def body(c):
            st, params_t, lane_run, next_run, done, out = c
            st = run_until_a_run_finishes(st, params_t, lane_run)
            # Hand over one finished run; every write below touches one lane,
            # in place (no branch, no buffer copy). The steps in between run
            # in the inner loop above, free of this bookkeeping.
            finished = (st.ep >= K) & (lane_run >= 0)
            any_finished = jnp.any(finished)
            lane = jnp.argmax(finished)
            here = _get_lane(st, lane)
            dest = jnp.where(any_finished, lane_run[lane], N)
            out = jax.tree.map(lambda o, v: o.at[dest].set(v, mode="drop"), out, _result(spec, here))
            refill = any_finished & (next_run < N)
            nr = jnp.minimum(next_run, N - 1)
            p_new = first(params, nr)
            new = initial_state(spec, keys[nr], p_new, first(tables, nr))
            pick = lambda a, b: jnp.where(refill, a, b)
            new = jax.tree.map(pick, new, here)
            st = RunState(**{
                f: (jax.tree.map(lambda x, v: x.at[..., lane].set(v), getattr(st, f), getattr(new, f))
                    if f in _LANES_LAST else getattr(st, f).at[lane].set(getattr(new, f)))
                for f in RunState._fields})
            params_t = jax.tree.map(lambda x, v: x.at[..., lane].set(pick(v, x[..., lane])),
                                    params_t, p_new)
            lane_run = lane_run.at[lane].set(
                jnp.where(any_finished, jnp.where(refill, nr, -1), lane_run[lane]))
            return (st, params_t, lane_run, next_run + refill.astype(jnp.int32),
                    done + any_finished.astype(jnp.int32), out)

        carry = (st, params_t, jnp.arange(L, dtype=jnp.int32), jnp.int32(L), jnp.int32(0), out)
        return jax.lax.while_loop(lambda c: c[4] < N, body, carry)[5]

    def train_batch(keys, params: Params) -> TrainResult:
        N = keys.shape[0]
        if N == 1:
            # XLA compiles a batch of one as scalar code whose sin/cos round
            # differently from the vectorised code of larger batches; running
            # the run twice keeps its numbers bit-identical to any batch.
            pair = jax.tree.map(lambda x: jnp.concatenate([x, x]), (keys, params))
            return jax.tree.map(lambda x: x[:1], run_all(*pair))
        if lanes is None or lanes >= N:
            return run_all(keys, params)
        return run_lanes(keys, params, max(int(lanes), 2))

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
