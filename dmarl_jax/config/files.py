"""Configs as files and text: reading a TOML file or a shipped config by
name, writing a config back as TOML, and changing values (``--set``: every
change applied, then the config validated as a whole)."""

from __future__ import annotations

import os
import tomllib
from importlib import resources
from pathlib import Path

from dmarl_jax.config import grids
from dmarl_jax.config.checks import Progress, check_consistency, check_settings, validate
from dmarl_jax.config.schema import ConfigError, field_of, suggest
from dmarl_jax.config.text import long_integer_error, long_integer_key, too_deep_key
from dmarl_jax.config.values import coerce, coerce_sections, nesting_error

#: The file suffix of a config; a shipped config's name is its file's stem.
SUFFIX = ".toml"


def shipped_folder() -> Path:
    """The folder of the configs shipped inside the package
    (``dmarl_jax/configs``; ``configs/`` in a checkout points to it)."""
    return Path(str(resources.files("dmarl_jax") / "configs"))


def shipped() -> list[str]:
    """The names of the shipped configs, sorted: what ``load(name)`` and
    ``--config NAME`` accept besides a file."""
    return sorted(p.stem for p in shipped_folder().glob(f"*{SUFFIX}") if p.is_file())


def _stem(name: str) -> str:
    """A config's name without its ``.toml``."""
    return name.removesuffix(SUFFIX)


def shipped_path(name: str) -> Path:
    """The file of the shipped config ``name`` (``"paper_scara"`` or
    ``"paper_scara.toml"``).

    Raises:
      ConfigError: no shipped config has that name (the names are listed).
    """
    stem, names = _stem(name), shipped()
    if stem not in names:
        raise ConfigError(f"{name}: no shipped config of that name{suggest(stem, names)}; allowed: {', '.join(names)}")
    return shipped_folder() / f"{stem}{SUFFIX}"


def find(path) -> Path:
    """The file that :func:`load` reads for ``path``: ``path`` itself when it
    exists (an existing path always wins, whatever the folder), else the
    shipped config of that name when ``path`` is a bare name (no folder
    part; with or without ``.toml``).

    Raises:
      ConfigError: one line naming what was looked for: ``path`` is a
        folder, or neither a file nor a shipped config (whose names it
        lists).
    """
    text = os.fspath(path)
    allowed = f"allowed: a TOML file or a shipped config's name: {', '.join(shipped())}"
    if not text:
        raise ConfigError(f"an empty config name; {allowed}")
    given = Path(text)
    try:
        exists, is_file = given.exists(), given.is_file()
    except OSError as err:
        raise ConfigError(f"{text}: cannot read: {err.strerror or err}") from None
    if exists:
        if not is_file:
            raise ConfigError(f"{text}: no such config file (it exists, but not as a file)")
        return given
    names = shipped()
    if given.name == text:  # a bare name
        stem = _stem(text)
        if stem in names:
            return shipped_folder() / f"{stem}{SUFFIX}"
        raise ConfigError(
            f"{text}: no such config file, nor a shipped config of that name{suggest(stem, names)}; {allowed}"
        )
    stem = _stem(given.name)
    hint = f" (the shipped config {stem!r} is found by its name alone)" if stem in names else ""
    raise ConfigError(f"{text}: no such config file{hint}; {allowed}")


def shipped_listing() -> list[str]:
    """One line per shipped config: its name, then its experiment's name
    and robot (``python -m dmarl_jax.sweep --list-configs``)."""
    width = max((len(n) for n in shipped()), default=0)
    lines = []
    for name in shipped():
        cfg = load(shipped_path(name))
        sweep = f", a {cfg['sweep']['mode']} sweep" if cfg.get("sweep") else ""
        lines.append(
            f"{name:<{width}}  experiment {cfg['experiment']['name']}, robot {cfg['robot']['name']}, "
            f"{cfg['experiment']['restarts']} restarts{sweep}"
        )
    return lines


def load(path, progress: Progress | None = None) -> dict:
    """Reads and validates a TOML config: a file, or a shipped config by
    name (:func:`find`: an existing file always wins).

    Args:
      path: the file, or a shipped config's name (``"paper_scara"``, see
        :func:`shipped`).
      progress: called with a line of text while a large sweep is checked
        (:func:`dmarl_jax.config.checks.check_settings`); default silent.

    Raises:
      ConfigError: the file is missing (and no shipped config has that
        name), unreadable, not TOML, nests arrays too deep
        (:data:`~dmarl_jax.config.values.MAX_NESTING`), holds an integer
        too long for Python to read (:func:`long_integer_key` names it),
        or is invalid.
    """
    path = find(path)
    try:
        text = path.read_text(encoding="utf-8")
        deep = too_deep_key(text)
        if deep is not None:
            raise nesting_error(f"{path}: {deep}")
        raw = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: not valid TOML: {one_line(err)}") from None
    except ConfigError:
        raise
    except ValueError:  # an integer past Python's int-string digit limit
        raise long_integer_error(str(path), long_integer_key(text)) from None
    except OSError as err:
        raise ConfigError(f"{path}: cannot read: {err.strerror or err}") from None
    return validate(raw, str(path), progress)


def one_line(err) -> str:
    """An exception's message on one line."""
    return " ".join(str(err).split())


def _sections(cfg: dict) -> dict:
    """A mutable copy of a config's sections (not its sweep)."""
    return {s: dict(v) for s, v in cfg.items() if s != "sweep"}


def set_value(cfg: dict, dotted: str, value, source: str = "override", progress: Progress | None = None) -> dict:
    """A copy of ``cfg`` with ``section.key`` set to ``value`` (validated;
    ``progress`` as :func:`load`'s)."""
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
            check_settings(out, source, progress)
    return out


def with_overrides(cfg: dict, overrides: dict, source: str = "override", checked: bool = False) -> dict:
    """A copy of ``cfg`` with every ``section.key`` of ``overrides`` set at
    once, then validated (so per-joint lists may change with the robot).

    ``checked``: the combination is known to pass (a setting of a validated
    config's sweep, which :func:`~dmarl_jax.config.checks.check_settings`
    checked), so only the values are coerced: the same dict, without
    checking it a second time."""
    raw = _sections(cfg)
    for dotted, value in overrides.items():
        field = field_of(dotted, source)
        section, key = dotted.split(".")
        raw[section][key] = coerce(field, value, f"{source}: {dotted}")
    out = raw if checked else validate(raw, source)
    if "sweep" in cfg:
        out["sweep"] = cfg["sweep"]
    return out


def set_sweep_value(cfg: dict, key: str, value, source: str, progress: Progress | None = None) -> dict:
    """A copy of ``cfg`` with ``sweep.<key>`` set (``--set sweep.chunk_runs=64``,
    ``--set 'sweep.grid={"agent.alpha" = [0.1, 0.3]}'``). Setting one of grid,
    settings or random replaces the sweep's mode; ``progress`` as
    :func:`load`'s."""
    raw = grids.raw_sweep(cfg.get("sweep") or {"mode": None})
    if key in grids.MODE_KEYS:
        for k in grids.MODE_KEYS + ("samples", "sample_seed"):
            raw.pop(k, None)
    raw[key] = value
    out = dict(cfg)
    out["sweep"] = grids.validate_sweep(raw, source)
    check_settings(out, source, progress)
    return out


def parse_value(text: str, source: str = "--set", key: str | None = None):
    """Parses the value of a ``--set key=value`` as a TOML value, falling back
    to a bare string (so ``--set robot.name=scara`` works).

    Raises:
      ConfigError: the value nests arrays or inline tables deeper than
        :data:`~dmarl_jax.config.values.MAX_NESTING`, or is an integer too
        long for Python to read (named ``source``; ``key``, the
        ``section.key`` set, gives the allowed range).
    """
    toml = f"v = {text}"
    if too_deep_key(toml) is not None:
        raise nesting_error(source)
    try:
        return tomllib.loads(toml)["v"]
    except tomllib.TOMLDecodeError:
        return text
    except ValueError:  # an integer past Python's int-string digit limit
        raise long_integer_error(source, key) from None


def parse_sets(items) -> list[tuple[str, object]]:
    """``KEY=VALUE`` texts (``--set``) as (key, parsed value) pairs."""
    overrides = []
    for item in items:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. agent.alpha=0.5")
        key, value = item.split("=", 1)
        key = key.strip()
        overrides.append((key, parse_value(value.strip(), f"--set {key}", key)))
    return overrides


def apply_sets(cfg: dict, overrides, progress: Progress | None = None) -> dict:
    """``cfg`` with every ``(section.key, value)`` of --set applied, then
    checked once as a whole, so their order never matters (a key given
    twice keeps its last value); a ``sweep.<key>`` sets the sweep (one of
    grid, settings or random replaces its mode). A key the resulting sweep
    varies is refused (the sweep's values would silently win). ``progress``
    as :func:`load`'s.

    Raises:
      ConfigError: an unknown key or a bad value, naming its ``--set``;
        then the first check the changed config fails, naming every key
        set (``--set robot.lengths, env.goal_r_high: ...``).
    """
    overrides = list(overrides)
    if not overrides:
        return cfg
    raw: dict = _sections(cfg)
    sweep = grids.raw_sweep(cfg["sweep"]) if "sweep" in cfg else None
    set_keys, sweep_keys = [], []
    for key, value in overrides:
        source = f"--set {key}"
        if key.startswith("sweep."):
            name = key.split(".", 1)[1]
            sweep = dict(sweep or {})
            if name in grids.MODE_KEYS:
                for k in grids.MODE_KEYS + ("samples", "sample_seed"):
                    sweep.pop(k, None)
            sweep[name] = value
            sweep_keys.append(key)
            continue
        field = field_of(key, source)
        section, name = key.split(".")
        raw[section][name] = coerce(field, value, f"{source}: {key}")  # a bad value is named first
        set_keys.append(key)
    # validate's steps, with the refusal of a swept key before the settings' check.
    source = f"--set {', '.join(dict.fromkeys(k for k, _ in overrides))}"
    out = coerce_sections(raw, source)
    check_consistency(out, source)
    if sweep is None:
        return out
    # A sweep no --set changed was validated with cfg.
    out["sweep"] = (
        grids.validate_sweep(sweep, f"--set {', '.join(dict.fromkeys(sweep_keys))}") if sweep_keys else cfg["sweep"]
    )
    for key in set_keys:
        if key in grids.swept_keys(out["sweep"]):
            raise ConfigError(
                f"--set {key}: {cfg['experiment']['name']}'s sweep varies {key}; "
                f"change its values in [sweep] instead (or --set sweep.grid=...)"
            )
    check_settings(out, source, progress)
    return out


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
        rows = ",\n  ".join("{ " + ", ".join(f'"{k}" = {v(x)}' for k, x in s.items()) + " }" for s in sweep["settings"])
        lines.append(f"settings = [\n  {rows},\n]")
    elif mode == "random":
        body = ", ".join(f'"{k}" = {v(x)}' for k, x in sweep["random"].items())
        lines += [f"random = {{ {body} }}", f"samples = {sweep['samples']}", f"sample_seed = {sweep['sample_seed']}"]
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
