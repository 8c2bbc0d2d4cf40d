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
  ``prange`` on every core; general (learner, reward and robot chosen at
  run time);
* peer (d) ``bench/peers/numba_specialised.py``: the same, one kernel per
  paper protocol with the config's numbers compiled in (what a researcher
  who writes the loop for one protocol gets); ``speedup_vs_numba`` is
  against this peer on one core.

The Numba peers' compile time (their first call, on two runs) is reported
apart and excluded from their rates. Numba is a bench extra
(``pip install -e ".[bench]"``); without it peers (c) and (d) are skipped.

A run-step is one environment step of one run (reset iterations are not
counted); agent-steps are run-steps x joints. Each peer gives the library's
per-episode results when fed the same random draws (tests/test_peers.py).
It also reports where the library's throughput saturates in B, the lane
count (``make_train_batch(lanes=...)``), 1 vs 2 virtual CPU devices (in
subprocesses), and peak memory. ``--repeats R`` (R > 1) adds R rounds
at B = 1,000 that time the library, peer (d) and peer (c) in turn, one
core each, and takes the headline ratios as the medians of the rounds'
ratios (on a machine whose speed drifts, alternating keeps each ratio's
programs under the same conditions). It prints figures; it asserts
nothing. The last line is machine-readable.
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

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from bench.peers import numpy_batch, python_loop  # noqa: E402
from dmarl_jax import config as C, train  # noqa: E402

try:
    from bench.peers import numba_loop, numba_specialised
except ImportError:  # numba is a bench extra
    numba_loop = numba_specialised = None

CONFIGS = {"planar": "paper_planar.toml", "scara": "paper_scara.toml"}


def load(robot: str, kinematics: str = "exact") -> dict:
    """The robot's paper protocol, with the library's ``env.kinematics``
    (the peers always compute exact kinematics)."""
    return C.with_overrides(C.load(ROOT / "configs" / CONFIGS[robot]), {"env.kinematics": kinematics})


def batch_inputs(cfg, B, seed=0):
    p = C.params(cfg)
    keys = jax.random.split(jax.random.key(seed), B)
    return keys, jax.tree.map(lambda x: jnp.broadcast_to(x, (B,) + x.shape), p)


def compile_library(cfg, B, lanes="auto"):
    """(compile s, a function that runs the compiled batch of B runs once
    and returns (run s, result))."""
    spec = C.train_spec(cfg)
    keys, pb = batch_inputs(cfg, B)
    fn = jax.jit(train.make_train_batch(spec, lanes=lanes))
    t0 = time.perf_counter()
    exe = fn.lower(keys, pb).compile()
    compile_s = time.perf_counter() - t0

    def run():
        t1 = time.perf_counter()
        out = jax.block_until_ready(exe(keys, pb))
        return time.perf_counter() - t1, out

    return compile_s, run


def time_library(cfg, B, lanes="auto"):
    """(compile s, run s, run-steps, result) of one jitted batch of B runs."""
    comp, run = compile_library(cfg, B, lanes)
    run_s, out = run()
    return comp, run_s, int(np.asarray(out.total_steps).sum()), out


def time_peer(peer_class, cfg, runs):
    """(seconds, run-steps, result) of a peer on the library's first ``runs``
    run keys (the same keys time_library uses)."""
    kd = np.asarray(jax.random.key_data(jax.random.split(jax.random.key(0), runs)), np.uint32)
    peer = peer_class(cfg)
    t0 = time.perf_counter()
    out = peer.run(kd)
    return time.perf_counter() - t0, int(out.total_steps.sum()), out


def numba_peer(kind: str, cfg):
    """Peer (c), ``general``, or peer (d), ``specialised``, for ``cfg``."""
    return numba_loop.NumbaPeer(cfg) if kind == "general" else numba_specialised.SpecialisedPeer(cfg)


def time_numba(cfg, runs, parallel=False, kind="general"):
    """(seconds, run-steps, compile seconds) of a Numba peer on the
    library's first ``runs`` run keys. Compile seconds: its first call, on
    two runs (0 where this process compiled it already); excluded from the
    seconds."""
    kd = np.asarray(jax.random.key_data(jax.random.split(jax.random.key(0), runs)), np.uint32)
    peer = numba_peer(kind, cfg)
    t0 = time.perf_counter()
    peer.run(kd[:2], parallel=parallel)
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    out = peer.run(kd, parallel=parallel)
    return time.perf_counter() - t0, int(out.total_steps.sum()), compile_s


def alternate(cfg, B, lanes, repeats):
    """Rounds of (library, specialised, general) at B runs, each program
    timed once per round, one core for the peers (all compiled before the
    first round).

    Returns:
      ([repeats, 3] run-steps/s, the three programs' last results).
    """
    kd = np.asarray(jax.random.key_data(jax.random.split(jax.random.key(0), B)), np.uint32)
    _, lib_run = compile_library(cfg, B, lanes)
    peers = [numba_peer(kind, cfg) for kind in ("specialised", "general")]
    for peer in peers:
        peer.run(kd[:2])
    rounds = []
    for _ in range(repeats):
        run_s, out = lib_run()
        rates, results = [int(np.asarray(out.total_steps).sum()) / run_s], [out]
        for peer in peers:
            t0 = time.perf_counter()
            res = peer.run(kd)
            rates.append(int(res.total_steps.sum()) / (time.perf_counter() - t0))
            results.append(res)
        rounds.append(rates)
    return np.asarray(rounds), results


def learning_statistics(res) -> str:
    """Mean steps per episode, first and last 10 episodes, and the success
    rate of the last 10, over a result's runs."""
    steps, success = np.asarray(res.steps), np.asarray(res.success)
    return (
        f"steps/episode {steps[:, :10].mean():.1f} first 10, {steps[:, -10:].mean():.1f} last 10; "
        f"success {success[:, -10:].mean():.1%} last 10"
    )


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
    env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={n_devices}", JAX_PLATFORMS="cpu")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=False, timeout=900)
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
    ap.add_argument(
        "--lanes",
        type=int,
        default=None,
        help="lanes of the library's loop (default: make_train_batch's own choice, auto_lanes)",
    )
    ap.add_argument("--loop-runs", type=int, default=3)
    ap.add_argument(
        "--kinematics",
        choices=["exact", "rotated"],
        default="exact",
        help="the library's env.kinematics (the peers compute exact kinematics)",
    )
    ap.add_argument(
        "--repeats",
        type=int,
        default=1,
        help="rounds of library / specialised / general Numba at B = 1,000, alternated; the "
        "headline ratios are the rounds' medians (default 1: no rounds, the table's ratios)",
    )
    args = ap.parse_args(argv)
    robots = args.robots or (["planar"] if args.quick else ["planar", "scara"])
    batches = args.batch or ([30, 1000] if args.quick else [1, 30, 1000, 10000])
    t_start = time.perf_counter()
    print(f"machine: {os.cpu_count()} CPU cores; jax {jax.__version__}; devices {jax.devices()}")
    print(f"library kinematics: {args.kinematics}")
    print("run-steps/s = environment steps of all runs / run seconds (compile excluded)\n")
    headline, numpy_rate, numba_rate = {}, {}, {}
    labels = {"general": "peer (c) numba general", "specialised": "peer (d) numba specialised"}
    nan = float("nan")
    for robot in robots:
        cfg = load(robot, args.kinematics)
        J = C.train_spec(cfg).env.n_joints
        loop_s, loop_steps, _ = time_peer(python_loop.LoopPeer, cfg, args.loop_runs)
        loop_rate = loop_steps / loop_s
        print(f"[{robot}] peer (b) python_loop: {loop_rate:,.0f} run-steps/s ({args.loop_runs} runs, {loop_s:.1f} s)")
        if numba_loop is None:
            print(f'[{robot}] peers (c), (d) numba: not installed (pip install -e ".[bench]"); skipped')
        else:
            for kind in ("general", "specialised"):
                for parallel in (False, True):
                    try:
                        nb_s, nb_steps, nb_compile = time_numba(cfg, 1000, parallel, kind)
                    except NotImplementedError as e:
                        print(f"[{robot}] {labels[kind]}: {e}; skipped")
                        break
                    rate_c = nb_steps / nb_s
                    print(
                        f"[{robot}] {labels[kind]} {'prange, every core' if parallel else '@njit, one core'}: "
                        f"{rate_c:,.0f} run-steps/s ({1e9 / rate_c:.0f} ns per run-step; 1,000 runs, "
                        f"{nb_s:.2f} s; compile {nb_compile:.2f} s apart)"
                    )
                    numba_rate[(robot, kind, parallel)] = rate_c
        nb_spec = numba_rate.get((robot, "specialised", False), nan)
        nb_gen = numba_rate.get((robot, "general", False), nan)
        hdr = (
            f"{'B':>6} {'lanes':>6} {'compile s':>9} {'run s':>8} {'run-steps/s':>13} "
            f"{'agent-steps/s':>14} {'numpy s':>8} {'numpy/s':>12} {'x numpy':>8} {'x loop':>8} {'x numba':>8} "
            f"{'x nb gen':>8} identical runs"
        )
        print("x numba: against peer (d), specialised, one core; x nb gen: peer (c), general, one core")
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
                np_s, np_rate, same = nan, nan, None
            print(
                f"{B:>6} {shown:>6} {comp:>9.2f} {run:>8.2f} {rate:>13,.0f} {rate * J:>14,.0f} "
                f"{np_s:>8.2f} {np_rate:>12,.0f} {rate / np_rate:>8.1f} {rate / loop_rate:>8.0f} "
                f"{rate / nb_spec:>8.2f} {rate / nb_gen:>8.2f} {'-' if same is None else f'{same:.0%}'}"
            )
            headline[(robot, B)] = [rate, rate / np_rate, rate / loop_rate, rate / nb_spec, rate / nb_gen]
            if B == 1000:
                numpy_rate[robot] = np_rate
        if args.repeats > 1 and numba_specialised is not None and (robot, "specialised", False) in numba_rate:
            B, lanes = 1000, args.lanes or "auto"
            rounds, (lib, spec, gen) = alternate(cfg, B, lanes, args.repeats)
            print(
                f"[{robot}] B = {B}, {args.repeats} rounds alternated (run-steps/s: library, numba "
                f"specialised, numba general; one core each for the peers):"
            )
            for r in rounds:
                print(
                    f"  {r[0]:,.0f}  {r[1]:,.0f}  {r[2]:,.0f}   x numba {r[0] / r[1]:.2f}, x nb gen {r[0] / r[2]:.2f}"
                )
            med = np.median(rounds, axis=0)
            x_spec, x_gen = np.median(rounds[:, 0] / rounds[:, 1]), np.median(rounds[:, 0] / rounds[:, 2])
            print(
                f"  medians: {med[0]:,.0f}  {med[1]:,.0f}  {med[2]:,.0f}   x numba {x_spec:.2f} "
                f"(range {np.min(rounds[:, 0] / rounds[:, 1]):.2f}-{np.max(rounds[:, 0] / rounds[:, 1]):.2f}), "
                f"x nb gen {x_gen:.2f}"
            )
            print(
                f"  identical runs (every episode's steps and success) against the library: specialised "
                f"{same_results(lib, spec):.0%}, general {same_results(lib, gen):.0%}"
            )
            for name, res in (("library", lib), ("specialised", spec), ("general", gen)):
                print(f"  {name:>11}: {learning_statistics(res)}")
            if (robot, B) in headline:
                headline[(robot, B)][0] = med[0]
                headline[(robot, B)][3:] = [x_spec, x_gen]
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
    print(
        f"\n[{robot}] virtual CPU devices at B = 1000 (subprocesses, batch sharded, "
        f"{args.lanes or 'auto'} lanes per device):"
    )
    for n in (1, 2):
        r = devices_subprocess(robot, 1000, n, args.lanes or "auto", args.kinematics)
        if "error" in r:
            print(f"  {n} device(s): failed: {r['error']}")
            continue
        rate = r["steps"] / r["run_s"]
        vs = f", {rate / np_rate_1000:.1f} x numpy_batch (one core)" if np_rate_1000 else ""
        for kind in ("specialised", "general"):
            if (robot, kind, False) in numba_rate:
                vs += (
                    f", {rate / numba_rate[(robot, kind, False)]:.2f} x numba {kind} @njit (one core), "
                    f"{rate / numba_rate[(robot, kind, True)]:.2f} x numba {kind} prange (every core)"
                )
        print(f"  {n} device(s): compile {r['compile_s']:.2f} s, run {r['run_s']:.2f} s, {rate:,.0f} run-steps/s{vs}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\npeak memory (this process): {peak:.0f} MiB; wall {time.perf_counter() - t_start:.0f} s")
    key = (robots[0], 1000) if (robots[0], 1000) in headline else next(iter(headline))
    rate, x_np, x_loop, x_numba, x_numba_general = headline[key]
    print(
        f"speedup_vs_numpy_batch={x_np:.2f} speedup_vs_python_loop={x_loop:.0f} speedup_vs_numba={x_numba:.2f} "
        f"speedup_vs_numba_general={x_numba_general:.2f} run_steps_per_s={rate:.0f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
