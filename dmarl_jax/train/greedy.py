"""Greedy rollouts of trained tables: the learned controller.

Once trained, "such a model can be used for real time control of the
robot" (paper, Sec. 4.3): every table is read at its own state, the
architecture's selection with epsilon = 0 picks the greedy action (ties to
the first action, or at random), the env steps, and nothing learns. One
episode is a ``lax.while_loop`` that stops at the goal or the step limit;
:func:`rollouts` vmaps it over goals (each from a given pose) or scans it
through them (each from where the last one ended), optionally over a
leading axis of tables.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from dmarl_jax.core.env import EnvParams, EnvState, ReachEnv
from dmarl_jax.core.kinematics import joint_trig
from dmarl_jax.train.spec import TrainSpec


class Reach(NamedTuple):
    """The outcome of one reaching attempt (leading axes when batched).

    steps: int32 steps taken; success: goal reached within the step limit;
    final_distance: distance to the goal at the end; q_final: [J] final
    pose; path: [max_steps + 1, J] joint path, NaN after the end (empty
    unless recorded). jax arrays as :func:`rollouts` returns them, numpy
    arrays as :mod:`dmarl_jax.engine.controller` does.
    """

    steps: jax.Array | np.ndarray
    success: jax.Array | np.ndarray
    final_distance: jax.Array | np.ndarray
    q_final: jax.Array | np.ndarray
    path: jax.Array | np.ndarray


def reach_bytes(spec: TrainSpec, record: bool = False) -> int:
    """Bytes of one goal's :class:`Reach` as :func:`make_reach` returns it:
    steps (int32), success (bool), final_distance (float32), q_final [J]
    (float32) and, when recorded, path [max_steps + 1, J] (float32)."""
    J, L = spec.env.n_joints, spec.env.max_steps
    return 4 + 1 + 4 + 4 * J + (4 * (L + 1) * J if record else 0)


def greedy_actions(spec: TrainSpec, q_tables, obs, words, tie_break: str = "first"):
    """[J] per-joint increments of the greedy policy at the env's per-joint
    observation ``obs`` [J], for tables [N, S, A] of ``spec.architecture``
    (``words`` [select_words] feed a random tie-break)."""
    arch = spec.architecture
    states = arch.states(obs, spec.env)
    rows = q_tables[jnp.arange(q_tables.shape[0]), states]
    act = arch.select(rows, jnp.float32(0.0), words, spec.env, tie_break)
    return arch.env_actions(act, spec.env)


def make_reach(spec: TrainSpec, tie_break: str = "first", record: bool = False):
    """Returns ``reach(q_tables, params, goal [G], q0 [J], key) -> Reach``
    (G = ``spec.env.goal_size``):
    one greedy episode from pose q0 (``key`` feeds a random tie-break)."""
    env = ReachEnv(spec.env)
    J, L, W = spec.env.n_joints, spec.env.max_steps, spec.select_words

    def reach(q_tables, params: EnvParams, goal, q0, key) -> Reach:
        tables = env.trig_tables(params) if env.rotated else None
        state = EnvState(
            q=q0, goal=goal, t=jnp.zeros((), jnp.int32), trig=None if tables is None else joint_trig(params.robot, q0)
        )
        ev = env.evaluate(state, params)
        path = jnp.full((L + 1 if record else 0, J), jnp.nan, jnp.float32)
        if record:
            path = path.at[0].set(q0)

        def cond(c):
            st, _, _, done, _ = c
            return ~done & (st.t < L)

        def body(c):
            st, obs, _, _, path = c
            words = jax.random.bits(jax.random.fold_in(key, st.t), (W,), jnp.uint32)
            act = greedy_actions(spec, q_tables, obs, words, tie_break)
            obs, st, _, reached, info = env.step_env(None, st, act, params, tables)
            if record:
                path = path.at[st.t].set(st.q)
            return st, obs, info["distance"], reached, path

        # A goal already reached at the start needs no step: the reward
        # kind's success rule (the authors' kind: also the elbow >= 0; a pose
        # goal: within both tolerances), as the env's.
        done = ev.terminated
        st, _, dist, success, path = jax.lax.while_loop(cond, body, (state, ev.obs, ev.distance, done, path))
        return Reach(steps=st.t, success=success, final_distance=dist, q_final=st.q, path=path)

    return reach


def sample_goals(spec: TrainSpec, params: EnvParams, key, n: int) -> jnp.ndarray:
    """[n, G] goals from the task's own goal distribution (G =
    ``spec.env.goal_size``)."""
    u = jax.random.uniform(key, (n, spec.env.n_goal_uniforms), jnp.float32)
    return jax.vmap(ReachEnv(spec.env).sample_goal, in_axes=(0, None))(u, params)


_JITTED: dict = {}


def rollouts(
    spec: TrainSpec, tie_break: str = "first", record: bool = False, chained: bool = False, over_tables: bool = False
):
    """The jitted ``fn(q_tables, params, goals [G, goal_size], q0, keys [G]) -> Reach``.

    ``chained=False``: every goal independently from its own start pose
    (q0 [G, J]), vmapped; ``chained=True``: one goal after another, each from
    where the last ended (q0 [J]), as a ``lax.scan``. ``over_tables``: a
    leading axis of tables [R, N, S, A] (vmapped), giving Reach [R, G].
    Cached, one per signature.
    """
    cache_key = (spec, tie_break, record, chained, over_tables)
    if cache_key not in _JITTED:
        reach = make_reach(spec, tie_break, record)
        if not chained:
            fn = jax.vmap(reach, in_axes=(None, None, 0, 0, 0))
        else:

            def fn(q_tables, params, goals, q0, keys):
                def one(q, xs):
                    goal, key = xs
                    out = reach(q_tables, params, goal, q, key)
                    return out.q_final, out

                return jax.lax.scan(one, q0, (goals, keys))[1]

        if over_tables:
            fn = jax.vmap(fn, in_axes=(0, None, None, None, None))
        _JITTED[cache_key] = jax.jit(fn)
    return _JITTED[cache_key]
