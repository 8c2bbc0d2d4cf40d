"""Tables of an experiment's results: statistics per setting, the ranking
of a sweep's settings, summary.csv rows, and the CLI's final table beside
the paper's figures."""

from __future__ import annotations

import json
import math
import sys

import numpy as np

from dmarl_jax.config import grids
from dmarl_jax.engine.execute import ExperimentResult
from dmarl_jax.report import metrics

#: Paper, Sec. 5: mean and best episodes to convergence over 30 restarts.
PAPER = {"planar_3link": {"mean": 50, "best": 4}, "scara": {"mean": 67, "best": 23}}


def summaries(res: ExperimentResult, definition: str | None = None) -> list[dict]:
    """One :func:`dmarl_jax.report.metrics.summarize` dict per setting under
    ``definition`` (default: the config's headline one), memoised on
    ``res``."""
    definition = definition or res.cfg["metrics"]["definition"]
    key = ("summaries", definition)
    if key not in res.cache:
        res.cache[key] = [
            metrics.summarize(res.arrays["success"][i], res.arrays["steps"][i], definition)
            for i in range(len(res.overrides))
        ]
    return res.cache[key]


def fmt(x, digits=1) -> str:
    """A statistic for a table: NaN as '-'."""
    if isinstance(x, float) and math.isnan(x):
        return "-"
    return f"{x:.{digits}f}" if isinstance(x, float) else str(x)


def value_text(v, digits: int = 4) -> str:
    """A swept value for a table, a label or a tick: a float to ``digits``
    significant digits, a tuple (a list value as a heatmap's axis holds it)
    as ``[a, b]`` of such values, None (a setting without the key) blank,
    anything else as ``str``."""
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    if isinstance(v, tuple):
        return "[" + ", ".join(value_text(x, digits) for x in v) + "]"
    return str(v)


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
    for i, (ov, s) in enumerate(zip(res.overrides, summaries(res, head))):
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
    stats = summaries(res)
    return sorted(range(len(stats)), key=lambda i: (stats[i]["mean_censored"], i))


def print_table(all_results: list[ExperimentResult], file=None, top: int = 10):
    """The final table. Experiments of one setting: every definition (the
    headline first) beside the paper's figures. Sweeps: the ``top`` best
    settings under the headline definition, ranked, with their 95% CIs and
    swept values."""
    file = file or sys.stdout
    single = [r for r in all_results if len(r.overrides) == 1]
    if single:
        hdr = (
            f"{'robot':<13} {'protocol':<24} {'definition':<19} {'runs':>5} {'mean':>6} {'median':>6} "
            f"{'best':>5} {'conv.':>6} {'95% CI':>13} {'final':>6} {'paper mean':>10} {'paper best':>10}"
        )
        print(hdr, file=file)
        print("-" * len(hdr), file=file)
        for res in single:
            cfg = res.cfg
            robot = cfg["robot"]["name"]
            paper = PAPER.get(robot, {"mean": "-", "best": "-"})
            head = cfg["metrics"]["definition"]
            for d in [head] + [d for d in metrics.DEFINITIONS if d != head]:
                s = summaries(res, d)[0]
                ci = f"[{fmt(s['ci_low'])}, {fmt(s['ci_high'])}]"
                print(
                    f"{robot:<13} {cfg['experiment']['name'][-24:]:<24} {d:<19} {s['runs']:>5} "
                    f"{fmt(s['mean']):>6} {fmt(s['median']):>6} {s['best'] if s['best'] >= 0 else '-':>5} "
                    f"{s['converged']:>6.2f} {ci:>13} {s['final_success_rate']:>6.2f} {paper['mean']:>10} "
                    f"{paper['best']:>10}",
                    file=file,
                )
    for res in all_results:
        if len(res.overrides) > 1:
            print_ranking(res, file=file, top=top)
    print(
        "mean/median/best/CI over the runs that converged; conv. = fraction of runs that converged; "
        "final = success rate over the last 10 episodes.",
        file=file,
    )
    for d in dict.fromkeys(r.cfg["metrics"]["definition"] for r in all_results):
        print(f"headline definition {d}: {metrics.DEFINITIONS[d].text}", file=file)


def print_ranking(res: ExperimentResult, file=None, top: int = 10):
    """The ``top`` best settings of a sweep, ranked by :func:`ranked`."""
    file = file or sys.stdout
    cfg = res.cfg
    head = cfg["metrics"]["definition"]
    K = cfg["experiment"]["episodes"]
    stats = summaries(res, head)
    keys = grids.swept_keys(cfg.get("sweep"))
    order = ranked(res)[:top]
    print(
        f"\n{cfg['experiment']['name']} ({cfg['robot']['name']}): best {len(order)} of {len(stats)} settings "
        f"x {cfg['experiment']['restarts']} restarts, by mean episodes to convergence under {head} "
        f"(cens.: never-converged runs counted as {K})",
        file=file,
    )
    cols = [f"{k:>{max(len(k), 8)}}" for k in keys]
    hdr = (
        f"{'rank':>4} {'setting':>7} {'cens.':>6} {'mean':>6} {'median':>6} {'best':>5} {'conv.':>6} "
        f"{'95% CI':>13}  " + " ".join(cols)
    )
    print(hdr, file=file)
    print("-" * len(hdr), file=file)
    for rank, i in enumerate(order, 1):
        s = stats[i]
        ci = f"[{fmt(s['ci_low'])}, {fmt(s['ci_high'])}]"
        vals = " ".join(f"{value_text(res.overrides[i].get(k, '')):>{max(len(k), 8)}}" for k in keys)
        print(
            f"{rank:>4} {'#' + str(i):>7} {s['mean_censored']:>6.1f} {fmt(s['mean']):>6} {fmt(s['median']):>6} "
            f"{s['best'] if s['best'] >= 0 else '-':>5} {s['converged']:>6.2f} {ci:>13}  {vals}",
            file=file,
        )
