"""Training-loop throughput of dmarl_jax against its two plain-CPU peers.

``python bench/throughput.py [--quick] [--robots planar scara] [--batch 1 30 1000 10000]``

For each robot (the shipped paper configs) and batch size B it times, in
this process and on the same runs (same keys, same protocol, same step
count):

* dmarl_jax: ``train.make_train_batch`` jitted; compile time apart from
  run time (the run is timed after compilation, once);
* peer (a) ``bench/peers/numpy_batch.py``: NumPy vectorised across runs, a
  Python loop over steps (the strongest plain-CPU peer);
* peer (b) ``bench/peers/python_loop.py``: one run at a time in a plain
  Python loop, as the authors' MATLAB demo; timed on a few runs and
  extrapolated per run-step (its rate does not depend on B);
* peer (c) ``bench/peers/numba_loop.py``: one run at a time compiled with
  Numba's ``@njit``, on one core, and the same loop over the runs with
  ``prange`` on every core (compile excluded). Numba is a bench extra
  (``pip install -e ".[bench]"``); without it this peer is skipped.

A run-step is one environment step of one run (reset iterations are not
counted); agent-steps are run-steps x joints. Each peer gives the library's
per-episode results when fed the same random draws (tests/test_peers.py).
It also reports where the library's throughput saturates in B, the lane
count (``make_train_batch(lanes=...)``), 1 vs 2 virtual CPU devices (in
subprocesses), and peak memory. It prints figures; it asserts nothing.
The last line is machine-readable.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from dmarl_jax import config as C, train  # noqa: E402
from bench.peers import numpy_batch, python_loop  # noqa: E402

try:
    from bench.peers import numba_loop  # noqa: E402
except ImportError:  # numba is a bench extra
    numba_loop = None

CONFIGS = {"planar": "paper_planar.toml", "scara": "paper_scara.toml"}


def load(robot: str, kinematics: str = "exact") -> dict:
    """The robot's paper protocol, with the library's ``env.kinematics``
    (the peers always compute exact kinematics)."""
    return C.with_overrides(C.load(ROOT / "configs" / CONFIGS[robot]), {"env.kinematics": kinematics})


def batch_inputs(cfg, B, seed=0):
    p = C.params(cfg)
    keys = jax.random.split(jax.random.key(seed), B)
    return keys, jax.tree.map(lambda x: jnp.broadcast_to(x, (B,) + x.shape), p)


def time_library(cfg, B, lanes="auto"):
    """(compile s, run s, run-steps, result) of one jitted batch of B runs."""
    spec = C.train_spec(cfg)
    keys, pb = batch_inputs(cfg, B)
    fn = jax.jit(train.make_train_batch(spec, lanes=lanes))
    t0 = time.perf_counter()
    exe = fn.lower(keys, pb).compile()
    t1 = time.perf_counter()
    out = jax.block_until_ready(exe(keys, pb))
    t2 = time.perf_counter()
    return t1 - t0, t2 - t1, int(np.asarray(out.total_steps).sum()), out


def time_peer(peer_class, cfg, runs):
    """(seconds, run-steps, result) of a peer on the library's first ``runs``
    run keys (the same keys time_library uses)."""
    kd = np.asarray(jax.random.key_data(jax.random.split(jax.random.key(0), runs)), np.uint32)
    peer = peer_class(cfg)
    t0 = time.perf_counter()
    out = peer.run(kd)
    return time.perf_counter() - t0, int(out.total_steps.sum()), out


def time_numba(cfg, runs, parallel=False):
    """(seconds, run-steps) of the Numba peer on the library's first ``runs``
    run keys, after a compile on two runs (compile excluded)."""
    kd = np.asarray(jax.random.key_data(jax.random.split(jax.random.key(0), runs)), np.uint32)
    peer = numba_loop.NumbaPeer(cfg)
    peer.run(kd[:2], parallel=parallel)
    t0 = time.perf_counter()
    out = peer.run(kd, parallel=parallel)
    return time.perf_counter() - t0, int(out.total_steps.sum())


def devices_subprocess(robot: str, B: int, n_devices: int, lanes, kinematics: str = "exact") -> dict:
    """Library throughput with ``n_devices`` virtual CPU devices, the batch
    sharded over them with ``shard_map`` as in the sweep runner (a fresh
    process: the device count is fixed at start)."""
    code = f"""
import json, time, jax, jax.numpy as jnp, numpy as np
import sys; sys.path.insert(0, {str(ROOT)!r})
from bench.throughput import load, batch_inputs
from dmarl_jax import config as C, train
from dmarl_jax.engine import sharding
cfg = load({robot!r}, {kinematics!r}); spec = C.train_spec(cfg)
keys, pb = batch_inputs(cfg, {B})
kd = jax.random.key_data(keys)
mesh = sharding.batch_mesh()
kd, pb = sharding.put_batch((np.asarray(kd), jax.tree.map(np.asarray, pb)), mesh)
batch = train.make_train_batch(spec, lanes={lanes!r})
# shard_map, as the sweep runner: each device loops over its own runs (a
# jit-partitioned while_loop would agree on its condition every iteration).
fn = jax.jit(sharding.shard_batch_fn(lambda k, p: batch(jax.random.wrap_key_data(k), p), mesh))
t0 = time.perf_counter(); exe = fn.lower(kd, pb).compile(); t1 = time.perf_counter()
out = jax.block_until_ready(exe(kd, pb)); t2 = time.perf_counter()
print(json.dumps(dict(devices=len(jax.devices()), compile_s=t1 - t0, run_s=t2 - t1,
                      steps=int(np.asarray(out.total_steps).sum()))))
"""
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={n_devices}",
               JAX_PLATFORMS="cpu")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       timeout=900)
    if p.returncode != 0:
        return {"devices": n_devices, "error": p.stderr.strip().splitlines()[-1:]}
    return json.loads(p.stdout.strip().splitlines()[-1])


def same_results(lib, peer) -> float:
    """Fraction of runs whose every episode (steps, success) is identical.
    Over 100 episodes a float32 near-tie or sign can resolve differently in
    NumPy and XLA (last-ulp sin/cos), after which a run takes another path;
    tests/test_peers.py checks exact agreement on cases without such ties."""
    same = (np.asarray(lib.steps) == peer.steps).all(-1) & (np.asarray(lib.success) == peer.success).all(-1)
    return float(same.mean())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="B = 30 and 1,000, planar only: under 3 minutes")
    ap.add_argument("--robots", nargs="+", choices=list(CONFIGS), default=None)
    ap.add_argument("--batch", nargs="+", type=int, default=None)
    ap.add_argument("--lanes", type=int, default=None,
                    help="lanes of the library's loop (default: make_train_batch's own choice, auto_lanes)")
    ap.add_argument("--loop-runs", type=int, default=3)
    ap.add_argument("--kinematics", choices=["exact", "rotated"], default="exact",
                    help="the library's env.kinematics (the peers compute exact kinematics)")
    args = ap.parse_args(argv)
    robots = args.robots or (["planar"] if args.quick else ["planar", "scara"])
    batches = args.batch or ([30, 1000] if args.quick else [1, 30, 1000, 10000])
    t_start = time.perf_counter()
    print(f"machine: {os.cpu_count()} CPU cores; jax {jax.__version__}; devices {jax.devices()}")
    print(f"library kinematics: {args.kinematics}")
    print("run-steps/s = environment steps of all runs / run seconds (compile excluded)\n")
    headline, numpy_rate, numba_rate = {}, {}, {}
    for robot in robots:
        cfg = load(robot, args.kinematics)
        J = C.train_spec(cfg).env.n_joints
        loop_s, loop_steps, _ = time_peer(python_loop.LoopPeer, cfg, args.loop_runs)
        loop_rate = loop_steps / loop_s
        print(f"[{robot}] peer (b) python_loop: {loop_rate:,.0f} run-steps/s "
              f"({args.loop_runs} runs, {loop_s:.1f} s)")
        nb_rate = float("nan")
        if numba_loop is None:
            print(f"[{robot}] peer (c) numba: not installed (pip install -e \".[bench]\"); skipped")
        else:
            for parallel in (False, True):
                nb_s, nb_steps = time_numba(cfg, 1000, parallel)
                rate_c = nb_steps / nb_s
                print(f"[{robot}] peer (c) numba {'prange, every core' if parallel else '@njit, one core'}: "
                      f"{rate_c:,.0f} run-steps/s ({1e9 / rate_c:.0f} ns per run-step; 1,000 runs, {nb_s:.2f} s)")
                numba_rate[(robot, parallel)] = rate_c
            nb_rate = numba_rate[(robot, False)]
        hdr = (f"{'B':>6} {'lanes':>6} {'compile s':>9} {'run s':>8} {'run-steps/s':>13} "
               f"{'agent-steps/s':>14} {'numpy s':>8} {'numpy/s':>12} {'x numpy':>8} {'x loop':>8} {'x numba':>8} "
               f"identical runs")
        print(hdr)
        for B in batches:
            lanes = args.lanes if args.lanes else "auto"
            shown = train.lanes.lanes_for(B, lanes) or B
            comp, run, steps, lib = time_library(cfg, B, lanes)
            rate = steps / run
            if B <= 10000:
                np_s, np_steps, peer = time_peer(numpy_batch.BatchPeer, cfg, B)
                np_rate = np_steps / np_s
                same = same_results(lib, peer)
            else:
                np_s, np_rate, same = float("nan"), float("nan"), None
            print(f"{B:>6} {shown:>6} {comp:>9.2f} {run:>8.2f} {rate:>13,.0f} {rate * J:>14,.0f} "
                  f"{np_s:>8.2f} {np_rate:>12,.0f} {rate / np_rate:>8.1f} {rate / loop_rate:>8.0f} "
                  f"{rate / nb_rate:>8.2f} {'-' if same is None else f'{same:.0%}'}")
            headline[(robot, B)] = (rate, rate / np_rate, rate / loop_rate, rate / nb_rate)
            if B == 1000:
                numpy_rate[robot] = np_rate
        # Lanes at the largest batch: where the loop's work per lane saturates.
        B = max(batches)
        if B >= 1000:
            print(f"[{robot}] lanes at B = {B}:", end="")
            for lanes in (None, 1024, 256, 128, 64, 32):
                if lanes is not None and lanes >= B:
                    continue
                _, run, steps, _ = time_library(cfg, B, lanes)
                print(f"  {lanes or B}: {steps / run:,.0f}/s", end="", flush=True)
            print()
    # 1 vs 2 virtual CPU devices (batch sharded), planar, B = 1,000.
    robot = robots[0]
    np_rate_1000 = numpy_rate.get(robot)
    print(f"\n[{robot}] virtual CPU devices at B = 1000 (subprocesses, batch sharded, "
          f"{args.lanes or 'auto'} lanes per device):")
    for n in (1, 2):
        r = devices_subprocess(robot, 1000, n, args.lanes or "auto", args.kinematics)
        if "error" in r:
            print(f"  {n} device(s): failed: {r['error']}")
            continue
        rate = r["steps"] / r["run_s"]
        vs = f", {rate / np_rate_1000:.1f} x numpy_batch (one core)" if np_rate_1000 else ""
        if (robot, False) in numba_rate:
            vs += (f", {rate / numba_rate[(robot, False)]:.2f} x numba @njit (one core), "
                   f"{rate / numba_rate[(robot, True)]:.2f} x numba prange (every core)")
        print(f"  {n} device(s): compile {r['compile_s']:.2f} s, run {r['run_s']:.2f} s, "
              f"{rate:,.0f} run-steps/s{vs}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\npeak memory (this process): {peak:.0f} MiB; wall {time.perf_counter() - t_start:.0f} s")
    key = (robots[0], 1000) if (robots[0], 1000) in headline else next(iter(headline))
    rate, x_np, x_loop, x_numba = headline[key]
    print(f"speedup_vs_numpy_batch={x_np:.2f} speedup_vs_python_loop={x_loop:.0f} speedup_vs_numba={x_numba:.2f} "
          f"run_steps_per_s={rate:.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
