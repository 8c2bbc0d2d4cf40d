"""Configs as files and text: reading a TOML file, writing a config back as
TOML, and changing values (``--set``), each change validated as a whole."""

from __future__ import annotations

import tomllib
from pathlib import Path

from dmarl_jax.config import grids
from dmarl_jax.config.checks import check_settings, validate
from dmarl_jax.config.schema import ConfigError, coerce, field_of


def load(path) -> dict:
    """Reads and validates a TOML config file.

    Raises:
      ConfigError: the file is missing, unreadable, not TOML, or invalid.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such config file")
    try:
        text = path.read_text(encoding="utf-8")
        raw = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: not valid TOML: {one_line(err)}") from None
    except OSError as err:
        raise ConfigError(f"{path}: cannot read: {err.strerror or err}") from None
    return validate(raw, str(path))


def one_line(err) -> str:
    """An exception's message on one line."""
    return " ".join(str(err).split())


def _sections(cfg: dict) -> dict:
    """A mutable copy of a config's sections (not its sweep)."""
    return {s: dict(v) for s, v in cfg.items() if s != "sweep"}


def set_value(cfg: dict, dotted: str, value, source: str = "override") -> dict:
    """A copy of ``cfg`` with ``section.key`` set to ``value`` (validated)."""
    field = field_of(dotted, source)
    section, key = dotted.split(".")
    raw = _sections(cfg)
    raw[section][key] = coerce(field, value, f"{source}: {dotted}")
    out = validate(raw, source)
    if "sweep" in cfg:
        out["sweep"] = cfg["sweep"]
        # A swept key is overridden by every setting, which then stay as
        # checked; any other key changes every setting, so check them again.
        if dotted not in grids.swept_keys(cfg["sweep"]):
            check_settings(out, source)
    return out


def with_overrides(cfg: dict, overrides: dict, source: str = "override") -> dict:
    """A copy of ``cfg`` with every ``section.key`` of ``overrides`` set at
    once, then validated (so per-joint lists may change with the robot)."""
    raw = _sections(cfg)
    for dotted, value in overrides.items():
        field = field_of(dotted, source)
        section, key = dotted.split(".")
        raw[section][key] = coerce(field, value, f"{source}: {dotted}")
    out = validate(raw, source)
    if "sweep" in cfg:
        out["sweep"] = cfg["sweep"]
    return out


def set_sweep_value(cfg: dict, key: str, value, source: str) -> dict:
    """A copy of ``cfg`` with ``sweep.<key>`` set (``--set sweep.chunk_runs=64``,
    ``--set 'sweep.grid={"agent.alpha" = [0.1, 0.3]}'``). Setting one of grid,
    settings or random replaces the sweep's mode."""
    raw = grids.raw_sweep(cfg.get("sweep") or {"mode": None})
    if key in grids.MODE_KEYS:
        for k in grids.MODE_KEYS + ("samples", "sample_seed"):
            raw.pop(k, None)
    raw[key] = value
    out = dict(cfg)
    out["sweep"] = grids.validate_sweep(raw, source)
    check_settings(out, source)
    return out


def parse_value(text: str):
    """Parses the value of a ``--set key=value`` as a TOML value, falling back
    to a bare string (so ``--set robot.name=scara`` works)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_sets(items) -> list[tuple[str, object]]:
    """``KEY=VALUE`` texts (``--set``) as (key, parsed value) pairs."""
    overrides = []
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. agent.alpha=0.5")
        key, value = item.split("=", 1)
        overrides.append((key.strip(), parse_value(value.strip())))
    return overrides


def apply_sets(cfg: dict, overrides) -> dict:
    """``cfg`` with each ``(section.key, value)`` of --set applied; a
    ``sweep.<key>`` sets the sweep. A key the sweep varies is refused (the
    sweep's values would silently win)."""
    for key, value in overrides:
        if key.startswith("sweep."):
            cfg = set_sweep_value(cfg, key.split(".", 1)[1], value, source=f"--set {key}")
            continue
        new = set_value(cfg, key, value, source=f"--set {key}")  # a bad value is named first
        if key in grids.swept_keys(cfg.get("sweep")):
            raise ConfigError(f"--set {key}: {cfg['experiment']['name']}'s sweep varies {key}; "
                              f"change its values in [sweep] instead (or --set sweep.grid=...)")
        cfg = new
    return cfg


def dumps(cfg: dict) -> str:
    """The config as TOML text (every key, defaults included); ``validate``
    of its parse gives ``cfg`` back."""
    lines = []
    for section, body in cfg.items():
        if section == "sweep":
            continue
        lines.append(f"[{section}]")
        for key, value in body.items():
            if value is None:
                continue
            lines.append(f"{key} = {toml_value(value)}")
        lines.append("")
    if "sweep" in cfg:
        lines.append(dumps_sweep(cfg["sweep"]))
    return "\n".join(lines)


def dumps_sweep(sweep: dict) -> str:
    """The [sweep] table as TOML text."""
    v = toml_value
    mode = sweep["mode"]
    lines = ["[sweep]"]
    if mode == "grid":
        body = ", ".join(f'"{k}" = {v(x)}' for k, x in sweep["grid"].items())
        lines.append(f"grid = {{ {body} }}")
    elif mode == "settings":
        rows = ",\n  ".join("{ " + ", ".join(f'"{k}" = {v(x)}' for k, x in s.items()) + " }"
                            for s in sweep["settings"])
        lines.append(f"settings = [\n  {rows},\n]")
    elif mode == "random":
        body = ", ".join(f'"{k}" = {v(x)}' for k, x in sweep["random"].items())
        lines += [f"random = {{ {body} }}", f"samples = {sweep['samples']}",
                  f"sample_seed = {sweep['sample_seed']}"]
    for k in ("trace",) + grids.ENGINE_KEYS:
        if k in sweep:
            lines.append(f"{k} = {v(sweep[k])}")
    return "\n".join(lines) + "\n"


def toml_value(v) -> str:
    """One value as TOML text."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return str(v)
