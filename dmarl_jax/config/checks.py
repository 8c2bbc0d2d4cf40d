"""What a config must satisfy beyond each key's own type and range, and
every setting of a sweep likewise. :func:`validate` is the entry point:
raw TOML dict in, complete config out, or one ConfigError before any work
starts. :func:`check_consistency` runs the checks of one config, in
order: its structure (:mod:`.structure`), the goal ranges, its sizes
(:mod:`.sizes`), its float32 bounds (:mod:`.numerics`) and the reach of
annulus goals (:mod:`.reach`). :func:`check_settings` runs them for every
setting of a sweep, once per group of settings that share a structure."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from dmarl_jax.config import grids
from dmarl_jax.config.numerics import check_numerics, numeric_terms
from dmarl_jax.config.reach import check_goal_reach, goal_gap
from dmarl_jax.config.schema import SCHEMA, ConfigError, short
from dmarl_jax.config.sizes import MAX_TOTAL_STEPS, check_sizes, steps_requested
from dmarl_jax.config.structure import check_structure
from dmarl_jax.config.values import coerce_sections

# The engine reads these from the base config only, and stacks every
# setting's results into [settings, restarts, episodes] arrays.
_UNSWEEPABLE = "experiment"
#: A progress callback: called with one line of text.
Progress = Callable[[str], None]
#: A sweep's check reports progress once it has run this long (seconds),
#: then at most this often.
PROGRESS_AFTER_S = 3.0
PROGRESS_EVERY_S = 10.0
#: The keys whose values :func:`check_settings` checks for a whole column
#: of settings at once: the traced scalars that no check of a config's
#: structure (:mod:`.structure`, :func:`~dmarl_jax.config.sizes.check_sizes`) reads. Every
#: other swept key splits the settings into groups, each checked once.
COLUMN_KEYS = frozenset(
    f"{section}.{key}"
    for section, fields in SCHEMA.items()
    for key, f in fields.items()
    if not f.static and section != "robot" and f.kind in ("float", "floats", "float_or_home")
)


def validate(raw: dict, source: str = "config", progress: Progress | None = None) -> dict:
    """Checks a raw config dict and fills defaults.

    Besides each key's type and range (finite, within float32), it checks
    what would make a run fail or silently go wrong later: per-joint lists
    against the robot, sizes (steps per run, Q-table bytes, total steps),
    a bound on the Q values against float32 overflow
    (:func:`~dmarl_jax.config.numerics.check_numerics`) and annulus goals
    out of the robot's reach (:func:`~dmarl_jax.config.reach.check_goal_reach`).
    With a ``[sweep]``, every setting is checked the same way
    (:func:`check_settings`) before any work starts.

    Args:
      raw: the config as TOML reads it.
      source: names the config in messages (its path, say).
      progress: called with a line of text while a large sweep is checked
        (see :func:`check_settings`); default silent.

    Returns:
      a dict with every section of the schema (and ``sweep`` if given).
    Raises:
      ConfigError: one line naming ``source``, the key and what is allowed.
    """
    out = coerce_sections(raw, source)
    check_consistency(out, source)
    if "sweep" in raw:
        out["sweep"] = grids.validate_sweep(raw["sweep"], source)
        check_settings(out, source, progress)
    return out


def check_consistency(cfg: dict, source: str):
    """Every check of one complete config beyond its keys' own types and
    ranges, in this order: :func:`~dmarl_jax.config.structure.check_structure`,
    the goal ranges, :func:`~dmarl_jax.config.sizes.check_sizes`,
    :func:`~dmarl_jax.config.numerics.check_numerics`,
    :func:`~dmarl_jax.config.reach.check_goal_reach`.

    Raises:
      ConfigError: the first that fails, starting with ``source``.
    """
    check_structure(cfg, source)
    e = cfg["env"]
    if e["goal_r_low"] > e["goal_r_high"]:
        raise ConfigError(f"{source}: env.goal_r_low ({e['goal_r_low']}) exceeds env.goal_r_high ({e['goal_r_high']})")
    if e["goal_phi_low"] > e["goal_phi_high"]:
        raise ConfigError(
            f"{source}: env.goal_phi_low ({e['goal_phi_low']}) exceeds env.goal_phi_high ({e['goal_phi_high']})"
        )
    check_sizes(cfg, source)
    check_numerics(cfg, source)
    check_goal_reach(cfg, source)


def check_settings(cfg: dict, source: str = "config", progress: Progress | None = None):
    """Checks every setting of ``cfg["sweep"]`` as a merged config, as
    :func:`validate` does for the config itself, and the steps the whole
    sweep asks for; call it again after changing a sweep by other means.

    The error is that of the first setting that fails, as checking the
    settings one by one in order would give, but the work is done once
    per group of settings that agree in every swept key outside
    :data:`COLUMN_KEYS` (the structure: robot, sizes, ...), and for the
    column keys' values with array arithmetic over the group; a setting
    the arrays flag is then checked on its own, which gives its message.

    Args:
      cfg: a validated config with a ``sweep``.
      source: names the config in messages.
      progress: called with a line of text once the check has run
        :data:`PROGRESS_AFTER_S` seconds, then every
        :data:`PROGRESS_EVERY_S`; default silent.

    Raises:
      ConfigError: naming the setting's index and values.
    """
    for dotted in grids.swept_keys(cfg.get("sweep")):
        if dotted.split(".")[0] == _UNSWEEPABLE:
            raise ConfigError(
                f"{source}: sweep over {dotted}: [experiment] keys (name, seed, restarts, "
                f"episodes) are shared by every setting and cannot be swept; "
                f"use one config per value"
            )
    base = {s: v for s, v in cfg.items() if s != "sweep"}
    overrides = grids.expand(cfg)
    report = Reporter(progress, f"{source}: checking {len(overrides):,} sweep settings")
    columns = _columns(base, overrides, grids.swept_keys(cfg.get("sweep")))
    groups = _groups(overrides, [k for k in grids.swept_keys(cfg.get("sweep")) if k not in columns], report)
    steps = np.empty(len(overrides), np.int64)
    flagged: list[int] = []
    done = 0
    for idx in groups:
        rep = _merged(base, overrides[idx[0]])
        steps[idx] = min(steps_requested(rep), MAX_TOTAL_STEPS + 1)
        if not _structure_ok(rep):
            flagged.append(int(idx[0]))
        else:
            may_fail = _values_may_fail(_merged(rep, {k: col[idx] for k, col in columns.items()}))
            flagged.extend(idx[np.broadcast_to(may_fail, idx.shape)].tolist())
        done += len(idx)
        report(f"{done:,} done")
    over = np.flatnonzero(np.cumsum(steps) > MAX_TOTAL_STEPS)  # exact: at most 10^6 x (10^12 + 1)
    first_over = int(over[0]) if len(over) else len(overrides)
    for i in sorted(flagged):
        if i > first_over:
            break
        text = ", ".join(f"{k}={short(v, 40)}" for k, v in overrides[i].items())
        check_consistency(_merged(base, overrides[i]), f"{source}: sweep setting {i} ({text})")
    report(f"all {len(overrides):,} done", last=True)
    if len(over):
        raise ConfigError(
            f"{source}: the sweep asks for more than {MAX_TOTAL_STEPS:.0e} environment "
            f"steps (settings x experiment.restarts x experiment.episodes x "
            f"env.max_steps; {grids.count(cfg):,} settings); allowed: at most "
            f"{MAX_TOTAL_STEPS:.0e}"
        )


class Reporter:
    """Calls ``progress`` with ``prefix: text (N s)`` once
    :data:`PROGRESS_AFTER_S` have passed, then every
    :data:`PROGRESS_EVERY_S`, and a last time if it ever did."""

    def __init__(self, progress: Progress | None, prefix: str):
        self.progress, self.prefix = progress, prefix
        self.start = time.monotonic()
        self.last: float | None = None

    def __call__(self, text: str, last: bool = False):
        if self.progress is None:
            return
        now = time.monotonic()
        due = now - self.start >= PROGRESS_AFTER_S and (self.last is None or now - self.last >= PROGRESS_EVERY_S)
        if due or (last and self.last is not None):
            self.last = now
            self.progress(f"{self.prefix}: {text} ({now - self.start:.0f} s)")


def _merged(base: dict, overrides: dict) -> dict:
    """``base`` with ``section.key`` overrides (new section dicts, values shared)."""
    out = {s: dict(v) for s, v in base.items()}
    for dotted, value in overrides.items():
        section, key = dotted.split(".")
        out[section][key] = value
    return out


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _columns(base: dict, overrides: list, swept: list) -> dict:
    """{key: float64 [settings]} of the swept :data:`COLUMN_KEYS` whose
    value is a number in every setting (the base's where one is not set)."""
    out = {}
    for dotted in swept:
        if dotted not in COLUMN_KEYS:
            continue
        section, key = dotted.split(".")
        default = base[section][key]
        values = [ov.get(dotted, default) for ov in overrides]
        if all(map(_is_number, values)):
            out[dotted] = np.asarray(values, np.float64)
    return out


def _frozen(v):
    return tuple(v) if isinstance(v, list) else v


def _groups(overrides: list, keys: list, report: Reporter) -> list[np.ndarray]:
    """The setting indices (ascending) of each distinct combination of the
    ``keys``' values, in order of first appearance."""
    if not keys:
        return [np.arange(len(overrides))]
    missing = object()
    index: dict[tuple, list[int]] = {}
    for i, ov in enumerate(overrides):
        index.setdefault(tuple(_frozen(ov.get(k, missing)) for k in keys), []).append(i)
        if i % 100_000 == 0:
            report(f"grouping, {i:,} done")
    return [np.asarray(v) for v in index.values()]


def _structure_ok(cfg: dict) -> bool:
    """Whether ``cfg`` passes the checks that read no :data:`COLUMN_KEYS`."""
    try:
        check_structure(cfg, "")
        check_sizes(cfg, "")
    except ConfigError:
        return False
    return True


def _values_may_fail(cfg: dict) -> np.ndarray:
    """Per setting, whether a check that reads :data:`COLUMN_KEYS` might
    fail: ``cfg`` holds float64 arrays for them (one entry per setting);
    exact where the checks use only exactly rounded arithmetic, with the
    slack of :func:`~dmarl_jax.config.numerics.numeric_terms` where they
    use logarithms and powers."""
    e = cfg["env"]
    bad = (e["goal_r_low"] > e["goal_r_high"]) | (e["goal_phi_low"] > e["goal_phi_high"])
    for value, limit, slack in numeric_terms(cfg).values():
        if value is not None:
            bad = bad | (value > limit * (1 - slack))
    gap = goal_gap(cfg)
    if gap is not None:
        bad = bad | (gap[0] > gap[1])
    return np.asarray(bad)
