"""The [sweep] section of a config: grids, explicit lists and random samples
of settings, each a dict of ``section.key`` overrides, and the sweep
engine's options (chunking, memory budget, time limit, plot axes, traces)."""

from __future__ import annotations

import itertools
import json
import math
import zlib
from typing import Any

import numpy as np

from dmarl_jax.config import schema as S, values as V
from dmarl_jax.config.schema import ConfigError

MODE_KEYS = ("grid", "settings", "random")
#: Options of the sweep engine that change no number of any run (a sweep
#: resumed with other values of these still matches its manifest).
ENGINE_KEYS = ("chunk_runs", "memory_gb", "max_hours", "plot_axes")
SWEEP_KEYS = MODE_KEYS + ("samples", "sample_seed", "trace") + ENGINE_KEYS
#: Most settings one experiment may hold (a guard against a typo such as a
#: grid of 10^9 points, which would exhaust memory before any check ran).
MAX_SETTINGS = 10**6


def _int(raw, key, source, low, default):
    v = raw.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int) or v < low:
        raise ConfigError(f"{source}: sweep.{key} must be an integer >= {low}, got {v!r}")
    return v


def _positive(raw, key, source):
    v = raw.get(key)
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise ConfigError(f"{source}: sweep.{key} must be a number > 0, got {v!r}")
    return float(v)


def flatten(sweep: dict) -> dict:
    """Accepts unquoted dotted keys in [sweep]: TOML reads
    ``grid = { agent.alpha = [...] }`` as a nested table, the quoted form
    ``"agent.alpha"`` as one key; both mean the same."""

    def flat(table, prefix=""):
        out = {}
        for k, v in table.items():
            if isinstance(v, dict):
                out.update(flat(v, f"{prefix}{k}."))
            else:
                out[f"{prefix}{k}"] = v
        return out

    out = dict(sweep)
    for mode in ("grid", "random"):
        if isinstance(out.get(mode), dict):
            out[mode] = flat(out[mode])
    if isinstance(out.get("settings"), list):
        out["settings"] = [flat(s) if isinstance(s, dict) else s for s in out["settings"]]
    return out


def validate_sweep(raw, source: str) -> dict:
    """Checks a [sweep] table.

    ``grid``: a table ``{"section.key" = [values, ...]}``, crossed;
    ``settings``: a list of tables of overrides, used as given;
    ``random``: a table ``{"section.key" = [low, high]}`` of float keys
    (a per-joint key such as ``actions.step`` gets one number for every
    joint) sampled uniformly ``samples`` times with ``sample_seed``. At most one of the three (none:
    one setting, the config itself).

    Engine options: ``trace`` (record the joint paths of the last episodes;
    default: only when the experiment has one setting), ``chunk_runs``
    (runs per compiled call; 0 or absent: from the memory budget),
    ``memory_gb`` (memory the sweep may use; default: half of what is
    free), ``max_hours`` (refuse a sweep whose worst case would take
    longer; default 24), ``plot_axes`` (two swept keys for the heatmap).
    """
    raw = _known_keys(raw, source)
    modes = [k for k in MODE_KEYS if k in raw]
    if len(modes) > 1:
        raise ConfigError(f"{source}: [sweep] takes at most one of grid, settings, random; got {modes}")
    out: dict[str, Any] = {"mode": modes[0] if modes else None}
    if out["mode"] is not None:
        out.update(_MODES[out["mode"]](raw, source))
    for k in ("samples", "sample_seed"):
        if k in raw and out["mode"] != "random":
            raise ConfigError(f"{source}: sweep.{k} applies to sweep.random only")
    out.update(_engine_options(raw, out, source))
    return out


def _known_keys(raw, source: str) -> dict:
    """A [sweep] table flattened (:func:`flatten`), once it is a table of
    known keys, none nested too deep."""
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: [sweep] must be a table")
    for k, v in raw.items():
        if V.too_deep(v):
            raise V.nesting_error(f"{source}: sweep.{k}")
    raw = flatten(raw)
    for k in raw:
        if k not in SWEEP_KEYS:
            raise ConfigError(
                f"{source}: unknown key sweep.{k}{S.suggest(k, SWEEP_KEYS)}; allowed: {', '.join(SWEEP_KEYS)}"
            )
    return raw


def _grid(raw: dict, source: str) -> dict:
    """``sweep.grid``: each key's distinct values, checked as that key's."""
    grid = raw["grid"]
    if not isinstance(grid, dict) or not grid:
        raise ConfigError(f"{source}: sweep.grid must be a non-empty table of section.key = [values]")
    out: dict[str, list] = {}
    for dotted, values in grid.items():
        field = S.field_of(dotted, f"{source}: sweep.grid")
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{source}: sweep.grid.{dotted} must be a non-empty list of values")
        vals = [V.coerce(field, v, f"{source}: sweep.grid.{dotted}") for v in values]
        seen = [json.dumps(v) for v in vals]
        dup = next((v for i, v in enumerate(vals) if seen[i] in seen[:i]), None)
        if dup is not None:
            raise ConfigError(f"{source}: sweep.grid.{dotted} lists {dup!r} twice; allowed: distinct values")
        out[dotted] = vals
    n = math.prod(len(v) for v in out.values())
    if n > MAX_SETTINGS:
        raise ConfigError(f"{source}: sweep.grid has {n} settings; allowed: at most {MAX_SETTINGS}")
    return {"grid": out}


def _settings(raw: dict, source: str) -> dict:
    """``sweep.settings``: distinct tables of overrides, each value checked."""
    sets = raw["settings"]
    if not isinstance(sets, list) or not sets or not all(isinstance(s, dict) for s in sets):
        raise ConfigError(f"{source}: sweep.settings must be a non-empty list of tables")
    if len(sets) > MAX_SETTINGS:
        raise ConfigError(f"{source}: sweep.settings has {len(sets)} entries; allowed: at most {MAX_SETTINGS}")
    out = []
    first: dict[str, int] = {}
    for i, s in enumerate(sets):
        ov = {
            d: V.coerce(S.field_of(d, f"{source}: sweep.settings[{i}]"), v, f"{source}: sweep.settings[{i}].{d}")
            for d, v in s.items()
        }
        text = json.dumps(sorted(ov.items()))
        if text in first:
            raise ConfigError(
                f"{source}: sweep.settings[{i}] repeats sweep.settings[{first[text]}]; allowed: distinct settings"
            )
        first[text] = i
        out.append(ov)
    return {"settings": out}


def _random(raw: dict, source: str) -> dict:
    """``sweep.random``: [low, high] of float keys, with ``samples`` and
    ``sample_seed``."""
    rnd = raw["random"]
    if not isinstance(rnd, dict) or not rnd:
        raise ConfigError(f"{source}: sweep.random must be a non-empty table of section.key = [low, high]")
    out: dict[str, list] = {}
    for dotted, bounds in rnd.items():
        field = S.field_of(dotted, f"{source}: sweep.random")
        if field.kind not in ("float", "floats") or not isinstance(bounds, list) or len(bounds) != 2:
            raise ConfigError(f"{source}: sweep.random.{dotted} must be [low, high] of a float key")
        if any(v is None or isinstance(v, bool) or not isinstance(v, (int, float)) for v in bounds):
            raise ConfigError(
                f"{source}: sweep.random.{dotted} must be [low, high], two numbers; got {S.short(bounds)}"
            )
        lo, hi = (V.coerce(field, v, f"{source}: sweep.random.{dotted}") for v in bounds)
        if lo >= hi:
            raise ConfigError(
                f"{source}: sweep.random.{dotted}: low {lo} must be below high {hi} "
                f"(for one value, set {dotted} itself or use sweep.grid)"
            )
        out[dotted] = [lo, hi]
    samples = _int(raw, "samples", source, 1, 16)
    if samples > MAX_SETTINGS:
        raise ConfigError(f"{source}: sweep.samples is {samples}; allowed: at most {MAX_SETTINGS}")
    return {"random": out, "samples": samples, "sample_seed": _int(raw, "sample_seed", source, 0, 0)}


#: The check of each sweep mode: the raw [sweep] table -> its validated entries.
_MODES = {"grid": _grid, "settings": _settings, "random": _random}


def _engine_options(raw: dict, sweep: dict, source: str) -> dict:
    """The engine options a [sweep] table gives (``sweep``: its mode's
    entries, validated, whose swept keys ``plot_axes`` must name)."""
    out: dict[str, Any] = {}
    if "trace" in raw:
        if not isinstance(raw["trace"], bool):
            raise ConfigError(f"{source}: sweep.trace must be true or false, got {raw['trace']!r}")
        out["trace"] = raw["trace"]
    if "chunk_runs" in raw:
        v = raw["chunk_runs"]
        if isinstance(v, bool) or not isinstance(v, int) or v < 0 or v == 1:
            raise ConfigError(f"{source}: sweep.chunk_runs must be 0 (automatic) or an integer >= 2, got {v!r}")
        out["chunk_runs"] = v
    for k in ("memory_gb", "max_hours"):
        v = _positive(raw, k, source)
        if v is not None:
            out[k] = v
    if "plot_axes" in raw:
        axes = raw["plot_axes"]
        swept = swept_keys(sweep)
        if (
            not isinstance(axes, list)
            or len(axes) != 2
            or not all(isinstance(a, str) for a in axes)
            or axes[0] == axes[1]
        ):
            raise ConfigError(
                f"{source}: sweep.plot_axes must be two different swept keys, got {axes!r}; "
                f"allowed: {', '.join(swept) or 'none (nothing is swept)'}"
            )
        for a in axes:
            if a not in swept:
                raise ConfigError(
                    f"{source}: sweep.plot_axes names {a!r}, which is not swept"
                    f"{S.suggest(a, swept)}; allowed: {', '.join(swept) or 'none'}"
                )
        out["plot_axes"] = list(axes)
    return out


def raw_sweep(sweep: dict) -> dict:
    """The TOML-level table of a validated [sweep] (validate_sweep's inverse)."""
    return {k: v for k, v in sweep.items() if k != "mode"}


def count(cfg: dict) -> int:
    """Number of settings of a config's sweep, without expanding it."""
    sweep = cfg.get("sweep") or {"mode": None}
    if sweep["mode"] == "grid":
        return math.prod(len(v) for v in sweep["grid"].values())
    if sweep["mode"] == "settings":
        return len(sweep["settings"])
    if sweep["mode"] == "random":
        return sweep["samples"]
    return 1


def swept_keys(sweep: dict | None) -> list[str]:
    """The ``section.key`` names a (validated) sweep varies, in order."""
    if not sweep or sweep["mode"] is None:
        return []
    if sweep["mode"] == "grid":
        return list(sweep["grid"])
    if sweep["mode"] == "random":
        return list(sweep["random"])
    return list(dict.fromkeys(k for s in sweep["settings"] for k in s))


def expand(cfg: dict) -> list[dict]:
    """The list of override dicts of a config's sweep ([{}] without one)."""
    sweep = cfg.get("sweep")
    if not sweep or sweep["mode"] is None:
        return [{}]
    if sweep["mode"] == "grid":
        keys = list(sweep["grid"])
        return [dict(zip(keys, combo)) for combo in itertools.product(*sweep["grid"].values())]
    if sweep["mode"] == "settings":
        return [dict(s) for s in sweep["settings"]]
    rng = np.random.default_rng(sweep["sample_seed"])
    keys = list(sweep["random"])
    draws = rng.uniform(size=(sweep["samples"], len(keys)))
    return [
        {k: float(lo + u * (hi - lo)) for k, (lo, hi), u in zip(keys, sweep["random"].values(), row)} for row in draws
    ]


def setting_id(overrides: dict) -> int:
    """A stable 31-bit id of a setting's coordinates (its override values),
    folded into the seed so that a setting's results do not depend on which
    other settings share the sweep."""
    text = json.dumps(sorted(overrides.items()), sort_keys=True)
    return zlib.crc32(text.encode()) & 0x7FFFFFFF
