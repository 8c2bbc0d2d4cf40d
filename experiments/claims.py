"""The paper's two claims, tested with one command.

1. Per-joint agents on reduced states learn a good global policy where one
   table over the product state and the joint action (``centralized``, the
   "classical RL" the paper argues against) explodes combinatorially.
2. Continuous rewards (eq. 4/5) make learnable what rewards in {-1, 0, +1}
   (``discrete``) cannot.

Beside the paper's learner (per-joint SARSA) it runs what came after it:
independent Q-learning, hysteretic learners (SARSA and Q-learning targets)
and lenient learners, and, beside the rewards, potential-based progress
shaping (Ng et al. 1999) on top of each.

``python experiments/claims.py [--quick] [--restarts R]`` prints:

- the claims table: for each robot x learner x reward, episodes to
  convergence (``sustained_success``: mean over converged runs, its
  bootstrap 95% CI, best, converged fraction), final success rate (last
  10 episodes), table entries, wall time (compile + run);
- the scaling table: planar chains of N = 2..12 links, per-joint and
  centralized SARSA: table entries, memory, episodes to convergence,
  run-steps per second, up to the N where the centralized table is refused.

Every run is built from the shipped configs (paper_planar.toml,
paper_scara.toml) with overrides and goes through
:func:`dmarl_jax.engine.execute.run_experiment`. ``--quick`` runs 10 restarts and
centralized chains up to N = 5; the full run 30 restarts and up to N = 7,
and prints its own wall time at the end.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import tomllib
from importlib import resources

from dmarl_jax.engine import sharding

#: Learners of the claims table: (label, agent.* overrides).
LEARNERS = (
    ("SARSA per-joint (paper)", {"agent.learner": "sarsa"}),
    ("Q-learning per-joint", {"agent.learner": "q_learning"}),
    ("hysteretic SARSA", {"agent.learner": "hysteretic"}),
    ("hysteretic Q", {"agent.learner": "hysteretic_q"}),
    ("lenient Q", {"agent.learner": "lenient"}),
    ("SARSA centralized", {"agent.learner": "sarsa", "agent.architecture": "centralized"}),
)

#: Rewards of the claims table: (label, reward.* overrides); "paper" keeps
#: the shipped config's kind (continuous on the planar arm, the authors'
#: variant of eq. 4/5 on the SCARA).
REWARDS = (
    ("paper eq.4/5", {}),
    ("paper + shaping", {"reward.shaping": True}),
    ("discrete", {"reward.kind": "discrete"}),
    ("discrete + shaping", {"reward.kind": "discrete", "reward.shaping": True}),
)

ROBOTS = (("planar", "paper_planar.toml"), ("scara", "paper_scara.toml"))


def shipped(name: str) -> dict:
    """A shipped config, as its raw TOML dict."""
    text = resources.files("dmarl_jax").joinpath("configs", name).read_text(encoding="utf-8")
    return tomllib.loads(text)


def build(raw: dict, overrides: dict, restarts: int):
    """A validated config: ``raw`` with ``section.key`` overrides."""
    from dmarl_jax import config as C  # noqa: PLC0415

    raw = {s: dict(v) for s, v in raw.items()}
    for dotted, value in {**overrides, "experiment.restarts": restarts}.items():
        section, key = dotted.split(".")
        raw.setdefault(section, {})[key] = value
    return C.validate(raw, "claims")


def run(cfg: dict) -> dict:
    """Runs one config; its statistics, table size and timings."""
    from dmarl_jax import config as C  # noqa: PLC0415
    from dmarl_jax.engine import execute  # noqa: PLC0415
    from dmarl_jax.report import tables  # noqa: PLC0415

    t0 = time.perf_counter()
    res = execute.run_experiment(cfg, trace_episodes=())
    wall = time.perf_counter() - t0
    stats = tables.summaries(res)[0]
    return {
        **stats,
        "entries": C.table_entries(cfg),
        "bytes": C.table_bytes(cfg),
        "wall_s": wall,
        "compile_s": res.compile_s,
        "run_s": res.run_s,
        "steps_per_s": res.run_steps / max(res.run_s, 1e-9),
    }


def _conv(s: dict) -> str:
    if s["converged"] == 0:
        return "never"
    return f"{s['mean']:.1f} [{s['ci_low']:.1f}, {s['ci_high']:.1f}]"


def _mem(b: int) -> str:
    for unit, size in (("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if b >= size:
            return f"{b / size:,.3g} {unit}" if b < 1000 * size else f"{b / size:,.0f} {unit}"
    return f"{b} B"


def claims_table(restarts: int, out=print) -> list[dict]:
    """Runs and prints robot x learner x reward."""
    rows = []
    out(
        "| robot | learner | reward | episodes to conv. mean [95% CI] | best | converged | "
        "final success | table entries | wall s |"
    )
    out("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for robot, fname in ROBOTS:
        raw = shipped(fname)
        for lname, lov in LEARNERS:
            for rname, rov in REWARDS:
                s = run(build(raw, {**lov, **rov}, restarts))
                rows.append({"robot": robot, "learner": lname, "reward": rname, **s})
                out(
                    f"| {robot} | {lname} | {rname} | {_conv(s)} | {s['best'] if s['best'] >= 0 else '-'} | "
                    f"{s['converged']:.0%} | {s['final_success_rate']:.0%} | {s['entries']:,} | "
                    f"{s['wall_s']:.1f} |"
                )
    return rows


def scaling_table(restarts: int, max_links: int, max_central_links: int, out=print) -> list[dict]:
    """Planar chains of N links: per-joint vs centralized SARSA."""
    from dmarl_jax import config as C  # noqa: PLC0415

    raw = shipped("paper_planar.toml")
    rows = []
    out(
        "| N | architecture | table entries | memory | episodes to conv. mean [95% CI] | converged | "
        "final success | run-steps/s | wall s |"
    )
    out("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    refused_at = None
    for N in range(2, max_links + 1):
        for arch in ("per_joint", "centralized"):
            ov = {"robot.name": "planar_chain", "robot.n_links": N, "agent.architecture": arch}
            try:
                cfg = build(raw, ov, restarts)
            except C.ConfigError as err:
                if refused_at is None:
                    refused_at = (N, str(err))
                J_entries = 27 * 5**N
                out(
                    f"| {N} | {arch} | {J_entries:,} | {_mem(4 * J_entries)} | refused (table too large) "
                    f"| - | - | - | - |"
                )
                rows.append({"N": N, "architecture": arch, "refused": str(err)})
                continue
            if arch == "centralized" and N > max_central_links:
                out(
                    f"| {N} | {arch} | {C.table_entries(cfg):,} | {_mem(C.table_bytes(cfg))} | "
                    f"not run (time: each step scans {5**N:,} joint actions) | - | - | - | - |"
                )
                rows.append({"N": N, "architecture": arch, "entries": C.table_entries(cfg), "skipped": True})
                continue
            s = run(cfg)
            rows.append({"N": N, "architecture": arch, **s})
            out(
                f"| {N} | {arch} | {s['entries']:,} | {_mem(s['bytes'])} | {_conv(s)} | "
                f"{s['converged']:.0%} | {s['final_success_rate']:.0%} | {s['steps_per_s']:.3g} | "
                f"{s['wall_s']:.1f} |"
            )
    if refused_at is not None:
        out(f"\nFirst refusal, N = {refused_at[0]}: {refused_at[1]}")
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="10 restarts, centralized chains up to N = 5")
    ap.add_argument("--restarts", type=int, default=None, help="restarts per setting (default 30; 10 quick)")
    ap.add_argument("--max-links", type=int, default=12, help="longest planar chain of the scaling table")
    ap.add_argument("--skip-claims", action="store_true", help="print the scaling table only")
    args = ap.parse_args(argv)
    # One virtual CPU device per core, as the sweep CLI (before JAX starts).
    sharding.configure_cpu_devices(min(os.cpu_count() or 1, 8))
    import jax  # noqa: PLC0415

    restarts = args.restarts or (10 if args.quick else 30)
    max_central = 5 if args.quick else 7
    t0 = time.perf_counter()
    dev = jax.devices()
    print(
        f"# claims: {restarts} restarts x 100 episodes per setting; {len(dev)} x {dev[0].platform} "
        f"device(s), {os.cpu_count()} cores; convergence = sustained_success"
    )
    if not args.skip_claims:
        print("\n## Claims: robot x learner x reward\n")
        claims_table(restarts)
    print(f"\n## Scaling: planar chains, SARSA per-joint vs centralized ({restarts} restarts)\n")
    scaling_table(restarts, args.max_links, max_central)
    print(f"\ntotal wall time: {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
