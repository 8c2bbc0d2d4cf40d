"""The main job and the sweep engine's command line:
``python -m dmarl_jax.sweep [--config FILE ...] [--set k=v ...] [--out DIR]
[--resume DIR] [--quiet]``.

With no ``--config`` it runs the built-in default: the paper's two robots
(``paper_planar.toml`` and ``paper_scara.toml``, shipped in the package),
30 restarts x 100 episodes each, and prints episodes to convergence beside
the paper's figures. With configs that have a [sweep] section it runs every
setting x restart in memory-sized chunks, sharded over all devices, saves
each chunk as it finishes (so an interrupted sweep continues with
``--resume DIR``), and ends with a results folder and a ranked table.
"""

from __future__ import annotations

import argparse
import datetime as dt
import difflib
import json
import math
import os
import sys
import time
from importlib import resources
from pathlib import Path

import numpy as np

from dmarl_jax import config as C, grid, metrics, results, runner, sharding
from dmarl_jax.runner import ExperimentResult

# Paper, Sec. 5: mean and best episodes to convergence over 30 restarts.
PAPER = {"planar_3link": {"mean": 50, "best": 4}, "scara": {"mean": 67, "best": 23}}
DEFAULT_CONFIGS = ("paper_planar.toml", "paper_scara.toml")
#: Virtual CPU devices on a CPU-only machine when --devices is not given:
#: one per core, at most 8. XLA runs a CPU device's program mostly on one
#: thread, so one device leaves the other cores idle; on the 2-core machine
#: two devices ran sweeps 1.6 to 1.9 times faster (README, "The main job
#: and sweeps", Devices).
MAX_AUTO_CPU_DEVICES = 8
MANIFEST_VERSION = 1


class UsageError(ValueError):
    """Bad command-line input (one line, exit code 2)."""


def builtin_config_path(name: str) -> Path:
    """Path of a config shipped with the package (configs/ in the repo)."""
    return Path(str(resources.files("dmarl_jax") / "configs" / name))


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit code 2, no usage dump
        print(f"error: {message} (see python -m dmarl_jax.sweep --help)", file=sys.stderr)
        raise SystemExit(2)


def _positive_int(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return v


def _positive_float(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return v


def parse_args(argv):
    p = _Parser(
        prog="python -m dmarl_jax.sweep",
        description="Train MA-SARSA agents for every setting x restart of the given configs "
                    "and report episodes to convergence.")
    p.add_argument("--config", action="append", metavar="FILE",
                   help="a TOML config (repeatable, one experiment each); default: the paper's two robots")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value in every config, e.g. --set agent.alpha=0.5, "
                        "--set sweep.chunk_runs=64 (repeatable)")
    p.add_argument("--out", metavar="DIR", help="results folder, new or empty (default: runs/sweep-<time>)")
    p.add_argument("--resume", metavar="DIR",
                   help="continue an interrupted sweep in DIR: compute only its missing chunks")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr; print only the final table")
    p.add_argument("--devices", type=_positive_int, metavar="N",
                   help="devices to shard the batch over (default: all; on a CPU one virtual device "
                        f"per core, at most {MAX_AUTO_CPU_DEVICES})")
    p.add_argument("--chunk-runs", type=_positive_int, metavar="N",
                   help="runs per compiled call (default: sweep.chunk_runs, else from the memory budget)")
    p.add_argument("--memory-gb", type=_positive_float, metavar="GB",
                   help="device memory a chunk may use, per device (default: sweep.memory_gb, else a "
                        "safe fraction of the device)")
    p.add_argument("--max-hours", type=_positive_float, metavar="H",
                   help="refuse a sweep whose worst case would take longer (default: sweep.max_hours, else 24)")
    p.add_argument("--force", action="store_true", help="run a sweep even if it exceeds the memory or time limits")
    p.add_argument("--distributed", action="store_true",
                   help="multi-host: call jax.distributed.initialize() first (one process per host)")
    args = p.parse_args(argv)
    if args.resume and args.out:
        p.error("--resume DIR continues a sweep in DIR; --out cannot be given with it")
    if args.chunk_runs == 1:
        p.error("--chunk-runs must be >= 2")
    return args


def _parse_sets(items) -> list[tuple[str, object]]:
    overrides = []
    for item in items:
        if "=" not in item:
            raise C.ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. agent.alpha=0.5")
        key, value = item.split("=", 1)
        overrides.append((key.strip(), C.parse_value(value.strip())))
    return overrides


def apply_sets(cfg: dict, overrides) -> dict:
    """``cfg`` with each ``(section.key, value)`` of --set applied. A key the
    sweep varies is refused (the sweep's values would silently win)."""
    for key, value in overrides:
        if key.startswith("sweep."):
            cfg = grid.set_sweep_value(cfg, key.split(".", 1)[1], value, source=f"--set {key}")
            continue
        new = C.set_value(cfg, key, value, source=f"--set {key}")  # a bad value is named first
        if key in grid.swept_keys(cfg.get("sweep")):
            raise C.ConfigError(f"--set {key}: {cfg['experiment']['name']}'s sweep varies {key}; "
                                f"change its values in [sweep] instead (or --set sweep.grid=...)")
        cfg = new
    return cfg


def load_configs(args, paths=None) -> list[tuple[dict, str]]:
    """(validated config, TOML text to save) for each requested config."""
    paths = paths or args.config or [str(builtin_config_path(n)) for n in DEFAULT_CONFIGS]
    overrides = _parse_sets(args.set)
    out = []
    for path in paths:
        cfg = apply_sets(C.load(path), overrides)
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
    # The other definitions need no bootstrap: one vectorised pass each.
    others = {}
    for name in metrics.DEFINITIONS:
        if name != head:
            e = metrics.episodes_to_convergence(res.arrays["success"], res.arrays["steps"], name)
            conv = e >= 0
            n = conv.sum(axis=1)
            with np.errstate(invalid="ignore", divide="ignore"):
                mean = np.where(n > 0, np.where(conv, e, 0).sum(axis=1) / np.maximum(n, 1), np.nan)
            others[name] = (mean, n / e.shape[1])
    rows = []
    for i, (ov, s) in enumerate(zip(res.overrides, res.summary(head))):
        row = {"experiment": cfg["experiment"]["name"], "robot": cfg["robot"]["name"], "setting": i}
        row.update({k: (json.dumps(v) if isinstance(v, list) else v) for k, v in ov.items()})
        row.update(s)
        for name, (mean, converged) in others.items():
            row[f"{name}.mean"] = float(mean[i])
            row[f"{name}.converged"] = float(converged[i])
        rows.append(row)
    return rows


def ranked(res: ExperimentResult) -> list[int]:
    """Settings from best to worst: mean episodes to convergence with
    never-converged runs counted as K (so a setting where few runs converge
    early does not rank first), ties by index."""
    stats = res.summary()
    return sorted(range(len(stats)), key=lambda i: (stats[i]["mean_censored"], i))


def print_table(all_results: list[ExperimentResult], file=None, top: int = 10):
    """The final table. Experiments of one setting: every definition (the
    headline first) beside the paper's figures. Sweeps: the ``top`` best
    settings under the headline definition, ranked, with their 95% CIs and
    swept values."""
    file = file or sys.stdout
    single = [r for r in all_results if len(r.overrides) == 1]
    if single:
        hdr = (f"{'robot':<13} {'protocol':<24} {'definition':<19} {'mean':>6} {'median':>6} {'best':>5} "
               f"{'conv.':>6} {'95% CI':>13} {'paper mean':>10} {'paper best':>10}")
        print(hdr, file=file)
        print("-" * len(hdr), file=file)
        for res in single:
            cfg = res.cfg
            robot = cfg["robot"]["name"]
            paper = PAPER.get(robot, {"mean": "-", "best": "-"})
            head = cfg["metrics"]["definition"]
            for d in [head] + [d for d in metrics.DEFINITIONS if d != head]:
                s = res.summary(d)[0]
                ci = f"[{_fmt(s['ci_low'])}, {_fmt(s['ci_high'])}]"
                print(f"{robot:<13} {cfg['experiment']['name'][-24:]:<24} {d:<19} {_fmt(s['mean']):>6} "
                      f"{_fmt(s['median']):>6} {s['best'] if s['best'] >= 0 else '-':>5} "
                      f"{s['converged']:>6.2f} {ci:>13} {paper['mean']:>10} {paper['best']:>10}", file=file)
    for res in all_results:
        if len(res.overrides) > 1:
            print_ranking(res, file=file, top=top)
    print("mean/median/best/CI over the runs that converged; conv. = fraction of runs that converged.",
          file=file)
    for d in dict.fromkeys(r.cfg["metrics"]["definition"] for r in all_results):
        print(f"headline definition {d}: {metrics.DEFINITIONS[d].text}", file=file)


def print_ranking(res: ExperimentResult, file=None, top: int = 10):
    """The ``top`` best settings of a sweep, ranked by :func:`ranked`."""
    file = file or sys.stdout
    cfg = res.cfg
    head = cfg["metrics"]["definition"]
    K = cfg["experiment"]["episodes"]
    stats = res.summary(head)
    keys = grid.swept_keys(cfg.get("sweep"))
    order = ranked(res)[:top]
    print(f"\n{cfg['experiment']['name']} ({cfg['robot']['name']}): best {len(order)} of {len(stats)} settings "
          f"x {cfg['experiment']['restarts']} restarts, by mean episodes to convergence under {head} "
          f"(cens.: never-converged runs counted as {K})", file=file)
    cols = [f"{k:>{max(len(k), 8)}}" for k in keys]
    hdr = (f"{'rank':>4} {'setting':>7} {'cens.':>6} {'mean':>6} {'median':>6} {'best':>5} {'conv.':>6} "
           f"{'95% CI':>13}  " + " ".join(cols))
    print(hdr, file=file)
    print("-" * len(hdr), file=file)
    for rank, i in enumerate(order, 1):
        s = stats[i]
        ci = f"[{_fmt(s['ci_low'])}, {_fmt(s['ci_high'])}]"
        vals = " ".join(f"{_value(res.overrides[i].get(k, '')):>{max(len(k), 8)}}" for k in keys)
        print(f"{rank:>4} {'#' + str(i):>7} {s['mean_censored']:>6.1f} {_fmt(s['mean']):>6} {_fmt(s['median']):>6} "
              f"{s['best'] if s['best'] >= 0 else '-':>5} {s['converged']:>6.2f} {ci:>13}  {vals}", file=file)


def _value(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def write_plots(out: Path, res: ExperimentResult, rows: list[dict]) -> list[str]:
    """plots/<experiment>-heatmap.png (sweeps over two or more keys) and
    plots/<experiment>-curves.png (best and worst settings). Returns the
    files written."""
    from dmarl_jax import sweep_plots  # noqa: PLC0415 (matplotlib only when writing)

    name = res.cfg["experiment"]["name"]
    head = res.cfg["metrics"]["definition"]
    sweep = res.cfg.get("sweep") or {}
    written = []
    axes = sweep.get("plot_axes") or sweep_plots.default_axes(grid.swept_keys(sweep), rows)
    if axes and len(rows) > 1:
        png = sweep_plots.heatmap_png(rows, axes, title=f"{name}: mean episodes to convergence "
                                      f"({head}; never-converged runs count as "
                                      f"{res.cfg['experiment']['episodes']})")
        results.atomic_write_bytes(out / "plots" / f"{name}-heatmap.png", png)
        written.append(f"plots/{name}-heatmap.png")
    order = ranked(res)
    pick = [order[0]] if len(order) == 1 else [order[0], order[-1]]
    labels = [("best" if j == 0 else "worst") + f" #{i}: "
              + (", ".join(f"{k}={sweep_plots._label(v)}" for k, v in res.overrides[i].items()) or name)
              for j, i in enumerate(pick)]
    png = sweep_plots.curves_png(res.arrays["steps"][pick], res.arrays["success"][pick], labels,
                                 title=f"{name} ({res.cfg['robot']['name']}): learning curves")
    results.atomic_write_bytes(out / "plots" / f"{name}-curves.png", png)
    written.append(f"plots/{name}-curves.png")
    if len(res.overrides) == 1:
        # The paper's Figs. 7 to 10: learning curve, arm trace of the last
        # four goals, and the histogram of episodes to convergence.
        from dmarl_jax import plots as paper_plots  # noqa: PLC0415

        for path in paper_plots.write_paper_figures(out / "plots", [res]):
            written.append(f"plots/{Path(path).name}")
    return written


def write_final(out: Path, all_results, meta: dict, log) -> dict:
    """Writes summary.csv, results.npz and the plots, then meta.json with
    ``"complete": true`` last (a reader that sees it may trust every other
    file)."""
    rows, arrays = [], {}
    plots, plot_errors = [], []
    for res in all_results:
        name = res.cfg["experiment"]["name"]
        these = summary_rows(res)
        rows.extend(these)
        for k, v in res.arrays.items():
            arrays[f"{name}.{k}"] = v
        try:
            plots.extend(write_plots(out, res, these))
        except Exception as err:  # noqa: BLE001 - a failed figure must not lose the numbers
            plot_errors.append(f"{name}: {type(err).__name__}: {err}")
            log(f"[{name}] warning: plots failed: {err}")
    results.atomic_write_text(out / "summary.csv", results.csv_text(rows))
    results.atomic_save_npz(out / "results.npz", arrays)
    meta = dict(meta, complete=True, plots=plots, plot_errors=plot_errors,
                finished=dt.datetime.now().isoformat(timespec="seconds"))
    results.atomic_write_text(out / "meta.json", json.dumps(meta, indent=2, default=str))
    return meta


def _progress(quiet: bool):
    if quiet:
        return None
    from tqdm import tqdm  # noqa: PLC0415

    return lambda total: tqdm(total=total, unit="chunk", desc="sweep", file=sys.stderr, dynamic_ncols=True,
                              smoothing=0.1)


def _first_difference(a: str, b: str) -> str:
    for line in difflib.unified_diff(a.splitlines(), b.splitlines(), lineterm="", n=0):
        if line.startswith(("-", "+")) and not line.startswith(("---", "+++")):
            return line
    return "(the recorded settings differ)"


def _default_out() -> Path:
    base = Path("runs") / f"sweep-{dt.datetime.now():%Y%m%d-%H%M%S}"
    out, n = base, 1
    while out.exists():
        n += 1
        out = base.with_name(f"{base.name}-{n}")
    return out


def _manifest(p: runner.Plan, loaded) -> dict:
    return {
        "version": MANIFEST_VERSION,
        "plan_id": p.id,
        "code": runner.code_fingerprint(),
        "experiments": [{"name": e.name, "hash": e.hash, "config": f"{e.name}.toml",
                         "settings": len(e.configs), "restarts": e.cfg["experiment"]["restarts"],
                         "groups": [{"group": g.index, "settings": len(g.settings), "runs": g.runs,
                                     "chunk_runs": g.chunk_runs, "chunks": g.n_chunks}
                                    for g in e.groups]}
                        for e in p.experiments],
        "chunks": p.n_chunks,
        "estimate": p.estimate,
    }


def prepare(args):
    """Reads and checks everything a sweep needs, writing nothing.

    Returns:
      (out folder, loaded configs, plan, manifest of a resumed sweep or None).
    Raises:
      config.ConfigError, runner.PlanError, UsageError.
    """
    manifest = None
    paths = None
    if args.resume:
        out = Path(args.resume)
        manifest = results.read_json(out / "manifest.json")
        if manifest is None:
            raise UsageError(f"--resume {out}: no readable manifest.json there (not a sweep folder, or one "
                             f"killed before it planned anything: start it again with --out {out})")
        if manifest.get("version") != MANIFEST_VERSION or "experiments" not in manifest:
            raise UsageError(f"--resume {out}: manifest version {manifest.get('version')!r}; "
                             f"allowed: {MANIFEST_VERSION}")
        if not args.config:
            paths = [str(out / e["config"]) for e in manifest["experiments"]]
    else:
        out = Path(args.out) if args.out else _default_out()
    loaded = load_configs(args, paths)
    if manifest is None and out.exists():
        # A sweep killed before its manifest was written leaves at most its
        # lock, temporaries and config copies: such a folder starts afresh.
        own = {".lock"} | {f"{c['experiment']['name']}.toml" for c, _ in loaded}
        if not out.is_dir():
            raise UsageError(f"--out {out} exists and is not a folder")
        others = [f.name for f in out.iterdir() if f.name not in own and not f.name.endswith(".tmp")]
        if others:
            hint = (f"it holds a sweep: continue it with --resume {out}" if "manifest.json" in others
                    else "choose a new or empty folder")
            raise UsageError(f"--out {out} exists and is not empty ({hint})")
    stored = None
    if manifest is not None:
        names = [c["experiment"]["name"] for c, _ in loaded]
        want = [e["name"] for e in manifest["experiments"]]
        if names != want:
            raise UsageError(f"--resume {out}: the sweep ran experiments {want}; the configs given are {names}")
        stored = {f"{e['name']}-{g['group']}": g["chunk_runs"]
                  for e in manifest["experiments"] for g in e["groups"]}
    n_dev = args.devices
    if n_dev is not None and n_dev > len(_devices()):
        raise UsageError(f"--devices {n_dev}: only {len(_devices())} device(s) here "
                         f"({_devices()[0].platform}); allowed: 1 to {len(_devices())}")
    p = runner.plan([c for c, _ in loaded], n_devices=n_dev, chunk_runs=args.chunk_runs,
                    memory_gb=args.memory_gb, max_hours=args.max_hours,
                    force=args.force or manifest is not None, chunk_runs_of=stored)
    if manifest is not None:
        for e, rec, (_, text) in zip(p.experiments, manifest["experiments"], loaded):
            if e.hash != rec["hash"]:
                saved = (out / rec["config"]).read_text() if (out / rec["config"]).is_file() else ""
                raise UsageError(f"--resume {out}: experiment {e.name}'s config differs from the one the "
                                 f"sweep started with (first difference: {_first_difference(saved, text)}); "
                                 f"resume with the same config and --set, or start a new --out")
        if p.id != manifest["plan_id"]:
            raise UsageError(f"--resume {out}: the chunk plan differs from the stored one; start a new --out")
        if manifest.get("code") != runner.code_fingerprint() and not args.force:
            raise UsageError(f"--resume {out}: the code that computes the numbers (dmarl_jax's numeric "
                             f"modules, or jax, jaxlib, numpy) changed since the sweep started, so its "
                             f"chunks would mix two programs; start a new --out, or --force to resume anyway")
    return out, loaded, p, manifest


def _devices():
    import jax  # noqa: PLC0415

    return jax.devices()


def _environment(p: runner.Plan) -> dict:
    import jax  # noqa: PLC0415

    env = results.environment_info()
    env["devices_used"] = [str(d) for d in jax.devices()[:p.n_devices]]
    env["process_count"] = jax.process_count()
    env["xla_flags"] = os.environ.get("XLA_FLAGS", "")
    return env


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv)
    log = (lambda *a: None) if args.quiet else (lambda *a: print(*a, file=sys.stderr, flush=True))
    if args.distributed:
        sharding.initialize_distributed()
    # Before anything starts JAX's backends: virtual CPU devices, one per
    # core (a no-op on accelerators and when XLA_FLAGS already chose).
    sharding.configure_cpu_devices(args.devices or min(os.cpu_count() or 1, MAX_AUTO_CPU_DEVICES))
    try:
        out, loaded, p, manifest = prepare(args)
    except (C.ConfigError, runner.PlanError, UsageError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    import jax  # noqa: PLC0415

    writer = jax.process_index() == 0
    started = dt.datetime.now().isoformat(timespec="seconds")
    t0 = time.perf_counter()
    store = results.FolderStore(out)
    lock = results.FolderLock(out)
    if writer:
        try:
            lock.acquire()
        except RuntimeError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        if manifest is None and (out / "manifest.json").exists():  # another sweep got there first
            lock.release()
            print(f"error: --out {out}: another sweep started in this folder; continue it with "
                  f"--resume {out}", file=sys.stderr)
            return 2
    meta: dict = {}
    try:
        old_meta = results.read_json(out / "meta.json") or {}
        if manifest is not None and old_meta.get("complete") is True:
            res, _ = runner.execute(p, store)  # every chunk is there: assembles only
            log(f"{out} is complete; nothing to compute")
            print_table(res)
            print(f"results in {out}")
            return 0
        sessions = old_meta.get("sessions", [])
        # Recorded now, so that a session that is killed still shows up.
        sessions.append({"started": started, "state": "running", "command": argv})
        meta = {"complete": False, "command": ["python", "-m", "dmarl_jax.sweep", *argv],
                "started": old_meta.get("started", started), "plan_id": p.id, "chunks": p.n_chunks,
                "estimate": p.estimate, "environment": _environment(p), "sessions": sessions}
        if writer:
            # The configs, then the manifest (from then on the folder can be
            # resumed), then meta.json saying "incomplete". Until a meta.json
            # says "complete": true, no reader takes the folder as final.
            if manifest is None:
                for cfg, text in loaded:
                    results.atomic_write_text(out / f"{cfg['experiment']['name']}.toml", text)
                results.atomic_write_text(out / "manifest.json", json.dumps(_manifest(p, loaded), indent=2))
            results.atomic_write_text(out / "meta.json", json.dumps(meta, indent=2, default=str))
            store.clean_temporaries()
        for e in p.experiments:
            log(f"[{e.name}] {e.cfg['robot']['name']}: {len(e.configs)} setting(s) x "
                f"{e.cfg['experiment']['restarts']} restarts x {e.cfg['experiment']['episodes']} episodes, "
                f"{sum(g.n_chunks for g in e.groups)} chunk(s) in {len(e.groups)} compiled group(s)")
        all_results, info = runner.execute(p, store, progress=_progress(args.quiet), log=log,
                                           writer=writer)
        if not writer:
            return 0
        for res in all_results:
            log(f"[{res.cfg['experiment']['name']}] compile {res.compile_s:.1f} s, run {res.run_s:.1f} s, "
                f"{res.run_steps / max(res.run_s, 1e-9):.3g} run-steps/s")
        sessions[-1].update(state="finished", wall_s=time.perf_counter() - t0, **info)
        meta.update(
            wall_s=sum(s.get("wall_s", 0.0) for s in sessions),
            compile_s=sum(s.get("compile_s", 0.0) for s in sessions),
            run_s=sum(r.run_s for r in all_results),
            resumed=len(sessions) - 1,
            experiments=[{"name": r.cfg["experiment"]["name"], "robot": r.cfg["robot"]["name"],
                          "settings": r.overrides, "compile_s": r.compile_s, "run_s": r.run_s,
                          "run_steps": r.run_steps} for r in all_results])
        write_final(out, all_results, meta, log)
    except KeyboardInterrupt:
        if writer and meta.get("sessions"):
            sessions[-1].update(state="interrupted", wall_s=time.perf_counter() - t0)
            results.atomic_write_text(out / "meta.json", json.dumps(meta, indent=2, default=str))
        print(f"\ninterrupted; the finished chunks are saved. Continue with: "
              f"python -m dmarl_jax.sweep --resume {out}", file=sys.stderr)
        return 130
    finally:
        lock.release()
    print_table(all_results)
    print(f"results written to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
