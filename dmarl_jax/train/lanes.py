"""A batch of runs advancing in lockstep as one program: the vector lanes of
one ``while_loop``, each lane a run, a lane whose run is done starting the
next waiting run.

``make_train_batch(spec)`` is the library's batched training program (the
sweep engine compiles it per static group); ``make_train(spec)`` is one run.
"""

from __future__ import annotations

from typing import Literal

import jax
import jax.numpy as jnp

from dmarl_jax.train.run import episode_tables, initial_state, make_init, make_step, result
from dmarl_jax.train.spec import Params, RunState, TrainResult, TrainSpec, check_params, key_batch

# RunState fields whose batch axis is last in the batched loop (see
# make_train_batch); all others have it first.
_LANES_LAST = ("env", "obs", "act")


def _get_lane(st: RunState, lane) -> RunState:
    """One run's state out of the batched loop's layout."""
    return RunState(
        **{
            f: jax.tree.map((lambda x: x[..., lane]) if f in _LANES_LAST else (lambda x: x[lane]), getattr(st, f))
            for f in RunState._fields
        }
    )


def make_lane_step(spec: TrainSpec):
    """Returns ``step(state, params) -> state``: one iteration of every lane
    of the batched loop (:func:`make_step` vmapped over the lanes).

    Layout: the :data:`_LANES_LAST` fields of ``state`` and every field of
    ``params`` have the lane axis last (:func:`lanes_layout` and
    :func:`params_layout` convert from the batch-first layout of
    ``jax.vmap(make_init(spec))``); the other fields have it first.
    """
    state_axes = RunState._make(-1 if f in _LANES_LAST else 0 for f in RunState._fields)
    return jax.vmap(make_step(spec), in_axes=(state_axes, -1), out_axes=state_axes)


def _to_last(x):
    return jnp.moveaxis(x, 0, -1)


def lanes_layout(st: RunState) -> RunState:
    """A batch-first RunState in the layout of :func:`make_lane_step`."""
    return st._replace(**{f: jax.tree.map(_to_last, getattr(st, f)) for f in _LANES_LAST})


def params_layout(params: Params) -> Params:
    """Batch-first params in the layout of :func:`make_lane_step` (lanes last)."""
    return jax.tree.map(_to_last, params)


#: Lanes of a CPU device's loop (:func:`auto_lanes`): with fewer lanes than
#: runs a lane that finishes starts the next run, and the loop's fixed cost
#: per iteration is shared by more lanes the wider it is; but the wider it
#: is, the more lanes idle while the batch's last runs finish.
CPU_LANES = 64
#: On a device that is the process's only one, from this many runs on, the
#: wider loop (planar protocol, 2-core CPU, programs alternated in one
#: process: at B = 10,000, 128 lanes ran 4.7-5.1e6 run-steps/s, 64 lanes
#: 4.4-4.8e6 and 256 lanes 3.1-3.5e6; at B = 1,000, 64 lanes were the
#: fastest).
CPU_WIDE_LANES, CPU_WIDE_MIN_RUNS = 128, 4096


def auto_lanes(n_runs: int, platform: str, n_devices: int) -> int | None:
    """The lane count ``make_train_batch`` picks (None: one lane per run),
    from crossovers measured with bench/throughput.py on a 2-core CPU
    (docs/performance.md): accelerators run one lane per run; a CPU device
    runs :data:`CPU_LANES` lanes, or :data:`CPU_WIDE_LANES` when it is the
    only device and has at least :data:`CPU_WIDE_MIN_RUNS` runs."""
    if platform != "cpu" or n_runs <= CPU_LANES:
        return None
    if n_devices == 1 and n_runs >= CPU_WIDE_MIN_RUNS:
        return CPU_WIDE_LANES
    return CPU_LANES


def lanes_for(n_runs: int, lanes: int | Literal["auto"] | None = "auto") -> int | None:
    """The lanes :func:`make_train_batch` runs ``n_runs`` runs on in this
    process (its ``lanes`` argument resolved): None for one lane per run,
    else at least 2 and fewer than ``n_runs``."""
    L = auto_lanes(n_runs, jax.default_backend(), jax.device_count()) if lanes == "auto" else lanes
    return None if L is None or L >= n_runs else max(int(L), 2)


def make_train_batch(spec: TrainSpec, lanes: int | Literal["auto"] | None = "auto"):
    """Returns ``train_batch(keys [N], params [N, ...]) -> TrainResult [N]``.

    Runs advance one step per iteration of a single ``while_loop``, on
    ``lanes`` vector lanes: ``"auto"`` (default) picks them from the batch
    size, the platform and the device count (:func:`auto_lanes`); None is
    one lane per run. A run that ends an
    episode starts its next one at its next iteration; a run that has its K
    episodes is frozen (its updates are dropped, never written as a masked
    copy of its tables). With one lane per run the loop stops when every run
    is done, so its length is the longest run's step count, not
    K x max_steps. With fewer lanes than runs, a lane whose run is done
    hands its results over and starts the next waiting run, so lanes stay
    busy while slow runs finish (lockstep otherwise idles the lanes of the
    fast runs). Either way each run's numbers depend only on its own key and
    params: never on the batch, the lane it ran on, or the lane count.

    ``train_batch`` checks its inputs (:func:`dmarl_jax.train.spec.check_params`)
    when it is traced: keys [N] and params of the spec's shapes and dtypes,
    with a leading axis of N runs; called outside a trace, the params'
    values must also be finite. It raises ValueError naming the field.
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
        return result(spec, st)

    def run_lanes(keys, params, L):
        N = keys.shape[0]
        # Per-episode tables of every run, computed up front as one batch
        # (not lane by lane: a batch of one would round its sin/cos
        # differently, see train_batch).
        tables = jax.vmap(lambda k, p: episode_tables(spec, k, p))(keys, params)
        first = lambda tree, i: jax.tree.map(lambda x: x[i], tree)
        st = lanes_layout(
            jax.vmap(lambda k, p, t: initial_state(spec, k, p, t))(
                keys[:L], first(params, slice(0, L)), first(tables, slice(0, L))
            )
        )
        params_t = params_layout(first(params, slice(0, L)))
        template = result(spec, _get_lane(st, 0))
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
            out = jax.tree.map(lambda o, v: o.at[dest].set(v, mode="drop"), out, result(spec, here))
            refill = any_finished & (next_run < N)
            nr = jnp.minimum(next_run, N - 1)
            p_new = first(params, nr)
            new = initial_state(spec, keys[nr], p_new, first(tables, nr))
            pick = lambda a, b: jnp.where(refill, a, b)
            new = jax.tree.map(pick, new, here)
            st = RunState(
                **{
                    f: (
                        jax.tree.map(lambda x, v: x.at[..., lane].set(v), getattr(st, f), getattr(new, f))
                        if f in _LANES_LAST
                        else jax.tree.map(lambda x, v: x.at[lane].set(v), getattr(st, f), getattr(new, f))
                    )
                    for f in RunState._fields
                }
            )
            params_t = jax.tree.map(lambda x, v: x.at[..., lane].set(pick(v, x[..., lane])), params_t, p_new)
            lane_run = lane_run.at[lane].set(jnp.where(any_finished, jnp.where(refill, nr, -1), lane_run[lane]))
            return (
                st,
                params_t,
                lane_run,
                next_run + refill.astype(jnp.int32),
                done + any_finished.astype(jnp.int32),
                out,
            )

        carry = (st, params_t, jnp.arange(L, dtype=jnp.int32), jnp.int32(L), jnp.int32(0), out)
        return jax.lax.while_loop(lambda c: c[4] < N, body, carry)[5]

    def train_batch(keys, params: Params) -> TrainResult:
        N = key_batch(keys, batch=True)
        check_params(spec, params, batch=N)
        if N == 1:
            # XLA compiles a batch of one as scalar code whose sin/cos round
            # differently from the vectorised code of larger batches; running
            # the run twice keeps its numbers bit-identical to any batch.
            pair = jax.tree.map(lambda x: jnp.concatenate([x, x]), (keys, params))
            return jax.tree.map(lambda x: x[:1], run_all(*pair))
        L = lanes_for(N, lanes)
        if L is None:
            return run_all(keys, params)
        return run_lanes(keys, params, L)

    return train_batch


def make_train(spec: TrainSpec):
    """Returns ``train(key, params) -> TrainResult`` for one restart.

    Pure and vmappable; ``jax.vmap(train)`` gives the same numbers as
    :func:`make_train_batch` (which is the faster way to batch: vmapping a
    ``while_loop`` selects between whole carries every iteration).

    ``train`` checks its inputs as ``make_train_batch``'s does, for one run:
    one key, and params of the spec's shapes and dtypes (at trace time),
    with finite values when called outside a trace
    (:func:`dmarl_jax.train.spec.check_params`; under ``jax.jit``, call it
    on the concrete params first to check their values too).
    """
    batch = make_train_batch(spec)

    def train(key, params: Params) -> TrainResult:
        key_batch(key, batch=False)
        check_params(spec, params)
        out = batch(key[None], jax.tree.map(lambda x: x[None], params))
        return jax.tree.map(lambda x: x[0], out)

    return train
