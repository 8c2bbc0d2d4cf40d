"""The final files of a results folder: summary.csv, results.npz and the
plots, then meta.json with ``"complete": true`` and the record of the other
files, written last.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
from collections.abc import Callable
from pathlib import Path

from dmarl_jax.engine import files, store
from dmarl_jax.engine.execute import ExperimentResult


def experiments_meta(all_results: list[ExperimentResult], out: Path) -> list[dict]:
    """meta.json's ``experiments``: each one's name, robot, settings,
    restarts, the sha256 of its saved config, and times."""
    rows = []
    for r in all_results:
        name = r.cfg["experiment"]["name"]
        rows.append(
            {
                "name": name,
                "robot": r.cfg["robot"]["name"],
                "settings": r.overrides,
                "restarts": r.cfg["experiment"]["restarts"],
                "episodes": r.cfg["experiment"]["episodes"],
                "config_sha256": files.sha256_hex((out / f"{name}.toml").read_bytes()),
                "compile_s": r.compile_s,
                "run_s": r.run_s,
                "run_steps": r.run_steps,
            }
        )
    return rows


@dataclasses.dataclass(frozen=True)
class Report:
    """What the final files say, from the layer above (:mod:`dmarl_jax.report`).

    Attributes:
      rows: an experiment's summary.csv rows (``report.tables.summary_rows``).
      figures: ``figures(plots_folder, experiment) -> paths written``; None
        for no figures.
    """

    rows: Callable[[ExperimentResult], list[dict]]
    figures: Callable[[Path, ExperimentResult], list[Path]] | None = None


def write_final(out: Path, all_results: list[ExperimentResult], meta: dict, report: Report, log: Callable) -> dict:
    """Writes summary.csv, results.npz and the plots, then meta.json with
    ``"complete": true`` and the files' record last (a reader that sees it
    may trust every other file, and checks each against the record)."""
    rows: list[dict] = []
    arrays: dict = {}
    plots: list[str] = []
    plot_errors: list[str] = []
    for res in all_results:
        name = res.cfg["experiment"]["name"]
        rows.extend(report.rows(res))
        for k, v in res.arrays.items():
            arrays[f"{name}.{k}"] = v
        if report.figures is None:
            continue
        try:
            plots.extend(str(p.relative_to(out)) for p in report.figures(out / "plots", res))
        except Exception as err:  # noqa: BLE001 - a failed figure must not lose the numbers
            plot_errors.append(f"{name}: {type(err).__name__}: {err}")
            log(f"[{name}] warning: plots failed: {err}")
    text = files.csv_text(rows)
    record, npz = store.final_record(text, arrays)
    files.atomic_write_text(out / "summary.csv", text)
    files.atomic_write_bytes(out / "results.npz", npz)
    meta = dict(
        meta,
        version=store.META_VERSION,
        complete=True,
        plots=plots,
        plot_errors=plot_errors,
        files=record,
        experiments=experiments_meta(all_results, out),
        finished=dt.datetime.now().isoformat(timespec="seconds"),
    )
    files.atomic_write_text(out / "meta.json", files.json_text(meta))
    return meta
