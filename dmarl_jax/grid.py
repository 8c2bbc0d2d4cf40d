"""The [sweep] section of a config: grids, explicit lists and random samples
of settings, each a dict of ``section.key`` overrides."""

from __future__ import annotations

import itertools
import json
import zlib

import numpy as np

from dmarl_jax import config as config_mod

SWEEP_KEYS = ("grid", "settings", "random", "samples", "sample_seed")


def validate_sweep(raw, source: str) -> dict:
    """Checks a [sweep] table.

    ``grid``: a table ``{"section.key" = [values, ...]}``, crossed;
    ``settings``: a list of tables of overrides, used as given;
    ``random``: a table ``{"section.key" = [low, high]}`` sampled uniformly
    ``samples`` times with ``sample_seed``. At most one of the three.
    """
    C = config_mod
    if not isinstance(raw, dict):
        raise C.ConfigError(f"{source}: [sweep] must be a table")
    for k in raw:
        if k not in SWEEP_KEYS:
            raise C.ConfigError(f"{source}: unknown key sweep.{k}{C._suggest(k, SWEEP_KEYS)}; "
                                f"allowed: {', '.join(SWEEP_KEYS)}")
    modes = [k for k in ("grid", "settings", "random") if k in raw]
    if len(modes) != 1:
        raise C.ConfigError(f"{source}: [sweep] needs exactly one of grid, settings, random; got {modes or 'none'}")
    out = {"mode": modes[0]}
    if "grid" in raw:
        grid = raw["grid"]
        if not isinstance(grid, dict) or not grid:
            raise C.ConfigError(f"{source}: sweep.grid must be a non-empty table of section.key = [values]")
        out["grid"] = {}
        for dotted, values in grid.items():
            field = C.field_of(dotted, f"{source}: sweep.grid")
            if not isinstance(values, list) or not values:
                raise C.ConfigError(f"{source}: sweep.grid.{dotted} must be a non-empty list of values")
            out["grid"][dotted] = [C._coerce(field, v, f"{source}: sweep.grid.{dotted}") for v in values]
    elif "settings" in raw:
        sets = raw["settings"]
        if not isinstance(sets, list) or not sets or not all(isinstance(s, dict) for s in sets):
            raise C.ConfigError(f"{source}: sweep.settings must be a non-empty list of tables")
        out["settings"] = []
        for i, s in enumerate(sets):
            out["settings"].append({d: C._coerce(C.field_of(d, f"{source}: sweep.settings[{i}]"), v,
                                                 f"{source}: sweep.settings[{i}].{d}") for d, v in s.items()})
    else:
        rnd = raw["random"]
        if not isinstance(rnd, dict) or not rnd:
            raise C.ConfigError(f"{source}: sweep.random must be a non-empty table of section.key = [low, high]")
        out["random"] = {}
        for dotted, bounds in rnd.items():
            field = C.field_of(dotted, f"{source}: sweep.random")
            if field.kind != "float" or not isinstance(bounds, list) or len(bounds) != 2:
                raise C.ConfigError(f"{source}: sweep.random.{dotted} must be [low, high] of a float key")
            lo, hi = (C._coerce(field, v, f"{source}: sweep.random.{dotted}") for v in bounds)
            if lo > hi:
                raise C.ConfigError(f"{source}: sweep.random.{dotted}: low {lo} exceeds high {hi}")
            out["random"][dotted] = [lo, hi]
        samples = raw.get("samples", 16)
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise C.ConfigError(f"{source}: sweep.samples must be an integer >= 1, got {samples!r}")
        seed = raw.get("sample_seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise C.ConfigError(f"{source}: sweep.sample_seed must be an integer >= 0, got {seed!r}")
        out["samples"], out["sample_seed"] = samples, seed
    return out


def dumps_sweep(sweep: dict) -> str:
    """The [sweep] table as TOML text."""
    v = config_mod._toml_value
    mode = sweep["mode"]
    if mode == "grid":
        body = ", ".join(f'"{k}" = {v(x)}' for k, x in sweep["grid"].items())
        return f"[sweep]\ngrid = {{ {body} }}\n"
    if mode == "settings":
        rows = ",\n  ".join("{ " + ", ".join(f'"{k}" = {v(x)}' for k, x in s.items()) + " }"
                            for s in sweep["settings"])
        return f"[sweep]\nsettings = [\n  {rows},\n]\n"
    body = ", ".join(f'"{k}" = {v(x)}' for k, x in sweep["random"].items())
    return (f"[sweep]\nrandom = {{ {body} }}\nsamples = {sweep['samples']}\n"
            f"sample_seed = {sweep['sample_seed']}\n")


def expand(cfg: dict) -> list[dict]:
    """The list of override dicts of a config's sweep ([{}] without one)."""
    sweep = cfg.get("sweep")
    if not sweep:
        return [{}]
    if sweep["mode"] == "grid":
        keys = list(sweep["grid"])
        return [dict(zip(keys, combo)) for combo in itertools.product(*sweep["grid"].values())]
    if sweep["mode"] == "settings":
        return [dict(s) for s in sweep["settings"]]
    rng = np.random.default_rng(sweep["sample_seed"])
    keys = list(sweep["random"])
    draws = rng.uniform(size=(sweep["samples"], len(keys)))
    return [{k: float(lo + u * (hi - lo)) for k, (lo, hi), u in zip(keys, sweep["random"].values(), row)}
            for row in draws]


def setting_id(overrides: dict) -> int:
    """A stable 31-bit id of a setting's coordinates (its override values),
    folded into the seed so that a setting's results do not depend on which
    other settings share the sweep."""
    text = json.dumps(sorted(overrides.items()), sort_keys=True)
    return zlib.crc32(text.encode()) & 0x7FFFFFFF
