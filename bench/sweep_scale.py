"""How fast the sweep engine runs a big grid: by default 1,000 settings
(10 beta x 10 n x 10 alpha) x 30 restarts x 100 episodes on the planar arm
(paper_planar.toml's task), through ``python -m dmarl_jax.sweep`` as a user
runs it. Prints wall, compile and run seconds, runs per second and run-steps
per second; with a reduced grid (``--alphas 1``: 100 settings) it also
extrapolates the run time to the full grid.

``--devices 1 2`` measures each device count on the same grid, one after
the other on the same machine (a fresh process each: the virtual CPU device
count is fixed when JAX starts), and prints the ratio.

Examples::

    python bench/sweep_scale.py                    # the full grid
    python bench/sweep_scale.py --alphas 1         # 100 settings, extrapolated
    python bench/sweep_scale.py --alphas 1 --devices 1 2
    python bench/sweep_scale.py --alphas 1 --chunk-runs 64 128 256

A benchmark prints figures; it asserts nothing.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BASE = """
[experiment]
name = "scale"
seed = 0
restarts = {restarts}
episodes = {episodes}

[robot]
name = "planar_3link"

[env]
max_steps = 400
tolerance = 1.0
start = "home"
goal = "annulus"
goal_r_low = 8.98
goal_r_high = 23.375
first_quadrant = true
goal_z = 0.0

[observation]
joint_bins = 0
angle = "absolute"

[actions]
step = 0.02

[reward]
kind = "continuous"

[agent]
gamma = 0.9
epsilon = 0.01
epsilon_decay = 0.99

[sweep]
grid = {{ "reward.beta" = {betas}, "reward.n" = {ns}, "agent.alpha" = {alphas} }}
"""


def grid_values(n_beta, n_n, n_alpha):
    """The full grid's axes, cut to the first values when reduced (so a
    reduced grid is a subset of the full one)."""
    betas = [float(f"{x:.4g}") for x in np.geomspace(0.1, 10.0, 10)][:n_beta]
    ns = [float(f"{x:.3g}") for x in np.linspace(0.5, 5.0, 10)][:n_n]
    alphas = [float(f"{x:.3g}") for x in np.linspace(0.05, 0.5, 10)][:n_alpha]
    return betas, ns, alphas


def measure(cfg_path: Path, devices: int | None, chunk_runs: int | None, folder: Path) -> dict:
    cmd = [
        sys.executable,
        "-m",
        "dmarl_jax.sweep",
        "--config",
        str(cfg_path),
        "--out",
        str(folder),
        "--quiet",
        "--force",
    ]
    if devices:
        cmd += ["--devices", str(devices)]
    if chunk_runs:
        cmd += ["--chunk-runs", str(chunk_runs)]
    env = dict(os.environ)
    if devices:
        # The user's XLA_FLAGS would override --devices' virtual CPU count.
        env["XLA_FLAGS"] = " ".join(
            f for f in env.get("XLA_FLAGS", "").split() if not f.startswith("--xla_force_host_platform_device_count")
        )
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True, env=env)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    if p.returncode != 0:
        raise SystemExit(f"sweep failed ({p.returncode}):\n{p.stderr}")
    meta = json.loads((folder / "meta.json").read_text())
    exp = meta["experiments"][0]
    manifest = json.loads((folder / "manifest.json").read_text())
    chunk = manifest["experiments"][0]["groups"][0]["chunk_runs"]
    with np.load(folder / "results.npz") as z:
        total = z["scale.total_steps"].reshape(-1)  # setting-major, as the chunks
    # Had every run its own lane, a chunk's loop would run as long as its
    # longest run: the fraction of run-slots that would do work. The runner
    # refills lanes on a CPU (train.lanes.auto_lanes), which recovers most
    # of the rest; this shows what the refill is up against.
    n_dev = len(meta["environment"]["devices_used"])
    B = -(-chunk // n_dev) * n_dev
    slots = 0
    for a in range(0, len(total), chunk):
        part = total[a : a + chunk]
        part = np.concatenate([part, np.full(B - len(part), part[-1])]).reshape(n_dev, -1)
        slots += int(part.max(axis=1).sum()) * part.shape[1]
    used = total.sum() / slots
    return {
        "wall_s": wall,
        "cpu_s": cpu,
        "compile_s": meta["compile_s"],
        "run_s": meta["run_s"],
        "run_steps": exp["run_steps"],
        "runs": meta["estimate"]["runs"],
        "devices": len(meta["environment"]["devices_used"]),
        "chunks": meta["chunks"],
        "settings": len(exp["settings"]),
        "chunk": chunk,
        "used": used,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--betas", type=int, default=10)
    ap.add_argument("--ns", type=int, default=10)
    ap.add_argument("--alphas", type=int, default=10)
    ap.add_argument("--restarts", type=int, default=30)
    ap.add_argument("--episodes", type=int, default=100)
    ap.add_argument(
        "--devices", type=int, nargs="*", default=[None], help="device counts to compare (default: the sweep's default)"
    )
    ap.add_argument(
        "--chunk-runs",
        type=int,
        nargs="*",
        default=[None],
        help="chunk sizes to compare (default: the sweep's default)",
    )
    args = ap.parse_args(argv)
    betas, ns, alphas = grid_values(args.betas, args.ns, args.alphas)
    n_set = len(betas) * len(ns) * len(alphas)
    full = 1000 * 30 * 100  # settings x restarts x episodes of the target grid
    print(
        f"grid: {len(betas)} beta x {len(ns)} n x {len(alphas)} alpha = {n_set} settings x "
        f"{args.restarts} restarts x {args.episodes} episodes (planar arm, max_steps 400); "
        f"{os.cpu_count()} CPU cores"
    )
    with tempfile.TemporaryDirectory() as tmp:
        cfg = Path(tmp) / "scale.toml"
        cfg.write_text(BASE.format(restarts=args.restarts, episodes=args.episodes, betas=betas, ns=ns, alphas=alphas))
        rows = []
        for dev in args.devices:
            for cr in args.chunk_runs:
                r = measure(cfg, dev, cr, Path(tmp) / f"out-{len(rows)}")
                r["chunk_runs"] = cr
                rows.append(r)
                scale = full / (r["runs"] * args.episodes)
                extra = (
                    f"; full grid ~{r['wall_s'] - r['run_s'] + r['run_s'] * scale:.0f} s (run time x {scale:.3g})"
                    if scale > 1.001
                    else ""
                )
                print(
                    f"devices {r['devices']}, chunk_runs {r['chunk']} ({r['chunks']} chunks; one lane per run "
                    f"would keep {r['used']:.0%} of slots busy): "
                    f"wall {r['wall_s']:.1f} s (CPU {r['cpu_s']:.1f} s), compile {r['compile_s']:.1f} s, "
                    f"run {r['run_s']:.1f} s, "
                    f"{r['runs'] / r['run_s']:.0f} runs/s, {r['run_steps'] / r['run_s']:.3g} run-steps/s"
                    f"{extra}",
                    flush=True,
                )
        if len(rows) > 1:
            base = rows[0]
            for r in rows[1:]:
                print(
                    f"run time ratio (devices {base['devices']}, chunk {base['chunk_runs'] or 'auto'}) / "
                    f"(devices {r['devices']}, chunk {r['chunk_runs'] or 'auto'}): "
                    f"{base['run_s'] / r['run_s']:.2f}"
                )


if __name__ == "__main__":
    main()
