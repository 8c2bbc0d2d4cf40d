"""The main job: ``python -m dmarl_jax.sweep [--config FILE ...] [--set k=v ...]
[--out DIR] [--quiet]``.

With no ``--config`` it runs the built-in default: the paper's two robots
(``paper_planar.toml`` and ``paper_scara.toml``, shipped in the package),
30 restarts x 100 episodes each, and prints episodes to convergence beside
the paper's figures.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import sys
import time
from importlib import resources
from pathlib import Path

import numpy as np

from dmarl_jax import config as C, grid, metrics, results
from dmarl_jax.runner import ExperimentResult, run_experiment

# Paper, Sec. 5: mean and best episodes to convergence over 30 restarts.
PAPER = {"planar_3link": {"mean": 50, "best": 4}, "scara": {"mean": 67, "best": 23}}
DEFAULT_CONFIGS = ("paper_planar.toml", "paper_scara.toml")
TRACE_EPISODES = (96, 97, 98, 99)  # four consecutive goals, as the paper's Figs. 8 and 10


def builtin_config_path(name: str) -> Path:
    """Path of a config shipped with the package (configs/ in the repo)."""
    return Path(str(resources.files("dmarl_jax") / "configs" / name))


def parse_args(argv):
    p = argparse.ArgumentParser(
        prog="python -m dmarl_jax.sweep",
        description="Train MA-SARSA agents for every setting x restart of the given configs "
                    "and report episodes to convergence.")
    p.add_argument("--config", action="append", metavar="FILE",
                   help="a TOML config (repeatable); default: the paper's two robots")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value, e.g. --set agent.alpha=0.5 (repeatable)")
    p.add_argument("--out", metavar="DIR", help="results folder (default: runs/sweep-<time>)")
    p.add_argument("--quiet", action="store_true", help="print only the final table")
    return p.parse_args(argv)


def load_configs(args) -> list[tuple[dict, str]]:
    """(validated config, TOML text to save) for each requested config."""
    paths = args.config or [str(builtin_config_path(n)) for n in DEFAULT_CONFIGS]
    overrides = []
    for item in args.set:
        if "=" not in item:
            raise C.ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. agent.alpha=0.5")
        key, value = item.split("=", 1)
        overrides.append((key.strip(), C.parse_value(value.strip())))
    out = []
    for path in paths:
        cfg = C.load(path)
        for key, value in overrides:
            cfg = C.set_value(cfg, key, value, source=f"--set {key}")
        out.append((cfg, C.dumps(cfg)))
    names = [c["experiment"]["name"] for c, _ in out]
    if len(set(names)) != len(names):
        raise C.ConfigError(f"experiment.name must differ between configs, got {names}")
    return out


def _fmt(x, digits=1):
    if isinstance(x, float) and math.isnan(x):
        return "-"
    return f"{x:.{digits}f}" if isinstance(x, float) else str(x)


def summary_rows(res: ExperimentResult) -> list[dict]:
    """One row per setting: swept values, then every statistic of the
    headline definition, then mean and converged fraction of the others."""
    cfg = res.cfg
    head = cfg["metrics"]["definition"]
    rows = []
    for i, ov in enumerate(res.overrides):
        succ, steps = res.arrays["success"][i], res.arrays["steps"][i]
        s = metrics.summarize(succ, steps, head)
        row = {"experiment": cfg["experiment"]["name"], "robot": cfg["robot"]["name"], "setting": i}
        row.update({k: (json.dumps(v) if isinstance(v, list) else v) for k, v in ov.items()})
        row.update(s)
        for name in metrics.DEFINITIONS:
            if name != head:
                o = metrics.summarize(succ, steps, name)
                row[f"{name}.mean"] = o["mean"]
                row[f"{name}.converged"] = o["converged"]
        rows.append(row)
    return rows


def print_table(all_results: list[ExperimentResult], file=sys.stdout):
    """The final table: for single-setting experiments every definition (the
    headline first); for sweeps the ten best settings under the headline."""
    hdr = (f"{'robot':<13} {'protocol':<24} {'definition':<19} {'mean':>6} {'median':>6} {'best':>5} "
           f"{'conv.':>6} {'95% CI':>13} {'paper mean':>10} {'paper best':>10}")
    print(hdr, file=file)
    print("-" * len(hdr), file=file)
    for res in all_results:
        cfg = res.cfg
        robot = cfg["robot"]["name"]
        paper = PAPER.get(robot, {"mean": "-", "best": "-"})
        head = cfg["metrics"]["definition"]
        if len(res.overrides) == 1:
            order = [head] + [d for d in metrics.DEFINITIONS if d != head]
            lines = [(cfg["experiment"]["name"], d, metrics.summarize(
                res.arrays["success"][0], res.arrays["steps"][0], d)) for d in order]
        else:
            stats = res.summary(head)
            rank = sorted(range(len(stats)), key=lambda i: (stats[i]["mean_censored"], i))[:10]
            lines = [(f"{cfg['experiment']['name']}#{i}", head, stats[i]) for i in rank]
        for proto, d, s in lines:
            ci = f"[{_fmt(s['ci_low'])}, {_fmt(s['ci_high'])}]"
            print(f"{robot:<13} {proto[-24:]:<24} {d:<19} {_fmt(s['mean']):>6} {_fmt(s['median']):>6} "
                  f"{s['best'] if s['best'] >= 0 else '-':>5} {s['converged']:>6.2f} {ci:>13} "
                  f"{paper['mean']:>10} {paper['best']:>10}", file=file)
        if len(res.overrides) > 1:
            for i in rank:
                print(f"  #{i}: {res.overrides[i]}", file=file)
    print("mean/median/best/CI over the runs that converged; conv. = fraction of runs that converged.",
          file=file)
    for d in dict.fromkeys(r.cfg["metrics"]["definition"] for r in all_results):
        print(f"headline definition {d}: {metrics.DEFINITIONS[d].text}", file=file)


def write_results(out: Path, all_results, texts, meta: dict):
    """Writes configs, summary.csv, results.npz and, last, meta.json (whose
    ``complete`` flag tells a reader that every other file is final)."""
    rows, arrays = [], {}
    for res, text in zip(all_results, texts):
        name = res.cfg["experiment"]["name"]
        results.atomic_write_text(out / f"{name}.toml", text)
        rows.extend(summary_rows(res))
        for k, v in res.arrays.items():
            arrays[f"{name}.{k}"] = v
    results.atomic_write_text(out / "summary.csv", results.csv_text(rows))
    results.atomic_save_npz(out / "results.npz", arrays)
    results.atomic_write_text(out / "meta.json", json.dumps(meta, indent=2, default=str))


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        loaded = load_configs(args)
    except C.ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else Path("runs") / f"sweep-{dt.datetime.now():%Y%m%d-%H%M%S}"
    log = (lambda *a: None) if args.quiet else (lambda *a: print(*a, file=sys.stderr, flush=True))
    started = dt.datetime.now().isoformat(timespec="seconds")
    t0 = time.perf_counter()
    all_results = []
    for cfg, _ in loaded:
        name = cfg["experiment"]["name"]
        log(f"[{name}] {cfg['robot']['name']}: {len(grid.expand(cfg))} setting(s) x "
            f"{cfg['experiment']['restarts']} restarts x {cfg['experiment']['episodes']} episodes")
        trace = tuple(e for e in TRACE_EPISODES if e < cfg["experiment"]["episodes"])
        res = run_experiment(cfg, trace_episodes=trace)
        log(f"[{name}] compile {res.compile_s:.1f} s, run {res.run_s:.1f} s, "
            f"{res.run_steps / max(res.run_s, 1e-9):.3g} run-steps/s")
        all_results.append(res)
    meta = {
        "complete": True,
        "command": ["python", "-m", "dmarl_jax.sweep", *(sys.argv[1:] if argv is None else argv)],
        "started": started,
        "wall_s": time.perf_counter() - t0,
        "experiments": [{"name": r.cfg["experiment"]["name"], "robot": r.cfg["robot"]["name"],
                         "settings": r.overrides, "compile_s": r.compile_s, "run_s": r.run_s,
                         "run_steps": r.run_steps} for r in all_results],
        "environment": results.environment_info(),
    }
    write_results(out, all_results, [t for _, t in loaded], meta)
    print_table(all_results)
    print(f"results written to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
