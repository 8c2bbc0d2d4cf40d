"""Where the training loop's time goes on XLA's CPU backend, and its floor.

``python bench/xla_cpu_floor.py [--robot planar] [--lanes 8 32 64 128 256 1024]``

Two measurements, in this process, compile excluded:

1. One iteration of the batched loop (``train.lanes.make_lane_step``) on L lanes,
   every run busy (lockstep, nobody finishes): microseconds per iteration
   against L, fitted as ``fixed + L * per_lane``. ``fixed`` is paid once per
   iteration whatever the lane count (launching the loop body's kernels,
   "thunks", one after another); ``per_lane`` is the arithmetic and memory
   work of one run-step. The number of kernels in the loop body is read off
   the compiled HLO.
2. The same primitives one run-step needs, per element, in XLA and in NumPy:
   float32 sin, the gather of one agent's Q row (5 actions), the scatter-add
   of one Q entry, at the sizes of 64 and 1,024 lanes x 3 agents.

Run it pinned to one core (``taskset -c 0 python bench/xla_cpu_floor.py``)
to see one core's costs: unpinned, XLA may split a large loop kernel over
both cores of this machine.

It prints figures and asserts nothing. Run-steps per second of the whole
program are bench/throughput.py's; this explains them.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from bench.throughput import CONFIGS, batch_inputs, load  # noqa: E402
from dmarl_jax import config as C  # noqa: E402
from dmarl_jax.train import lanes, run  # noqa: E402

ITERATIONS = 2000  # per timed loop; runs of the paper configs need ~10,000 steps, so none finishes


def _loop(body, n: int):
    """jit of ``n`` iterations of ``body(carry) -> carry`` in a while_loop
    (a counter in the carry, so the trip count is not a compile-time
    constant that XLA could unroll or specialise on)."""

    def run(carry, n_iter):
        return jax.lax.while_loop(lambda c: c[0] < n_iter, lambda c: (c[0] + 1, body(c[1])), (jnp.int32(0), carry))[1]

    return jax.jit(run), jnp.int32(n)


def _time(fn, *args, repeats: int = 3) -> float:
    """Best wall seconds of ``fn(*args)`` over a few calls after a warm-up."""
    jax.block_until_ready(fn(*args))
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return best


def _body_kernels(hlo_text: str) -> int:
    """Kernels the while body launches per iteration: its instructions that
    do work (fusions, gathers, scatters, copies, ...), not tuple plumbing."""
    bodies = re.findall(r"body=%([\w.\-]+)", hlo_text)
    if not bodies:
        return -1
    name = bodies[0]
    start = hlo_text.index("\n%" + name + " ") + 1
    comp = hlo_text[start : hlo_text.index("\n}\n", start)]
    plumbing = {"parameter", "get-tuple-element", "tuple", "bitcast", "constant"}
    ops = re.findall(r"^\s*(?:ROOT )?%\S+ = \S+ ([a-z\-]+)[(.]", comp, flags=re.M)
    return sum(op not in plumbing for op in ops)


def step_cost(robot: str, lanes_list, kinematics: str = "exact") -> None:
    cfg = load(robot, kinematics)
    spec = C.train_spec(cfg)
    step = lanes.make_lane_step(spec)
    rows = []
    for L in lanes_list:
        keys, pb = batch_inputs(cfg, L)
        st = lanes.lanes_layout(jax.vmap(run.make_init(spec))(keys, pb))
        pt = lanes.params_layout(pb)
        fn, n = _loop(lambda s: step(s, pt), ITERATIONS)
        exe = fn.lower(st, n).compile()
        kernels = _body_kernels(exe.as_text())
        sec = _time(exe, st, n)
        us = sec / ITERATIONS * 1e6
        rows.append((L, us))
        print(
            f"  L = {L:>5}: {us:8.2f} us per iteration, {us * 1e3 / L:7.1f} ns per lane-step, "
            f"{kernels} kernels in the loop body"
        )
    Ls = np.array([r[0] for r in rows], float)
    us = np.array([r[1] for r in rows])
    fixed, per_lane = np.linalg.lstsq(np.stack([np.ones_like(Ls), Ls], 1), us, rcond=None)[0]
    print(
        f"  fit: {fixed:.2f} us per iteration + {per_lane * 1e3:.1f} ns per lane-step; "
        f"at 64 lanes the fixed part is {fixed / (fixed + 64 * per_lane):.0%} of an iteration"
    )
    if fixed > 0:
        print(f"  the fixed part is {fixed * 1e3 / max(kernels, 1):.0f} ns per kernel launch ({kernels} kernels)")


def primitives() -> None:
    rng = np.random.default_rng(0)
    S, A = 27, 5
    for n_rows in (64 * 3, 1024 * 3):
        table = rng.standard_normal((n_rows * S, A)).astype(np.float32)
        flat = table.reshape(-1)
        idx = (np.arange(n_rows) * S + rng.integers(0, S, n_rows)).astype(np.int32)
        x = rng.uniform(-3, 3, n_rows).astype(np.float32)
        entry = idx * A + rng.integers(0, A, n_rows).astype(np.int32)
        inc = rng.standard_normal(n_rows).astype(np.float32)

        # XLA: each op inside a loop, its result fed back so nothing is hoisted.
        def sin_body(c):
            return jnp.sin(c) + jnp.float32(0.5)

        def gather_body(c):
            t, i = c
            row = t[i]  # [n, A]
            return t, (i + (row[:, 0] > 1e9).astype(jnp.int32))

        def scatter_body(c):
            f, e = c
            return f.at[e].add(jnp.asarray(inc), unique_indices=True), e

        out = {}
        for name, body, carry in (
            ("sin", sin_body, jnp.asarray(x)),
            ("row gather", gather_body, (jnp.asarray(table), jnp.asarray(idx))),
            ("scatter-add", scatter_body, (jnp.asarray(flat), jnp.asarray(entry))),
        ):
            fn, n = _loop(body, ITERATIONS)
            out[name] = _time(fn, carry, n) / ITERATIONS / n_rows * 1e9

        def np_time(f):
            f()
            t0 = time.perf_counter()
            for _ in range(200):
                f()
            return (time.perf_counter() - t0) / 200 / n_rows * 1e9

        f2 = flat.copy()
        ref = {
            "sin": np_time(lambda: np.sin(x)),
            "row gather": np_time(lambda: table[idx]),
            "scatter-add": np_time(lambda: f2.__setitem__(entry, f2[entry] + inc)),
        }
        print(f"  {n_rows:>5} elements: " + ", ".join(f"{k} XLA {out[k]:.1f} / NumPy {ref[k]:.1f} ns" for k in out))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", choices=list(CONFIGS), default="planar")
    ap.add_argument("--lanes", type=int, nargs="+", default=[8, 32, 64, 128, 256, 1024])
    ap.add_argument("--kinematics", choices=["exact", "rotated"], default="exact")
    args = ap.parse_args(argv)
    print(f"machine: {os.cpu_count()} CPU cores; jax {jax.__version__}; one device")
    print(
        f"\n1. one loop iteration against lanes ({args.robot}, {args.kinematics} kinematics, "
        f"{ITERATIONS} iterations, all runs busy)"
    )
    step_cost(args.robot, args.lanes, args.kinematics)
    print("\n2. primitives per element (XLA in a loop / NumPy call)")
    primitives()
    return 0


if __name__ == "__main__":
    sys.exit(main())
