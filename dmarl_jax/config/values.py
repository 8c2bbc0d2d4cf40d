"""Raw TOML values coerced to the schema's fields: each value's type,
float32 range, choices and range, and a raw config's sections over the
defaults. Values nested too deep are refused before anything recurses
into them. What a config must satisfy beyond each key's own field is
checked in :mod:`dmarl_jax.config.checks`."""

from __future__ import annotations

import math

import numpy as np

from dmarl_jax.config.schema import SCHEMA, SECTIONS, ConfigError, Field, defaults, field_of, short, suggest

#: Most arrays or tables one value may nest: the schema's deepest value, a
#: [sweep] grid or settings list of per-joint lists written with unquoted
#: dotted keys (``grid = { actions.step = [[...], ...] }``), nests four.
#: Deeper values are refused before anything recurses into them.
MAX_NESTING = 4

# float32 limits: every float of a config becomes a float32 array (params).
F32_MAX = float(np.finfo(np.float32).max)  # about 3.4e38
F32_TINY = float(np.finfo(np.float32).tiny)  # smallest normal, about 1.2e-38


def too_deep(value, limit: int = MAX_NESTING) -> bool:
    """Whether ``value`` nests more than ``limit`` lists or dicts, found
    without recursion (so a value nested 10^5 deep is answered too)."""
    containers = (list, tuple, dict)
    stack = [(value, 1)] if isinstance(value, containers) else []
    while stack:
        v, depth = stack.pop()
        if depth > limit:
            return True
        children = v.values() if isinstance(v, dict) else v
        stack.extend((c, depth + 1) for c in children if isinstance(c, containers))
    return False


def nesting_error(where: str) -> ConfigError:
    """The error of a value that nests too deep (:func:`too_deep`)."""
    return ConfigError(
        f"{where}: arrays or tables nested more than {MAX_NESTING} deep; allowed: at most "
        f"{MAX_NESTING} levels of nesting"
    )


def coerce(field: Field, value, where: str):
    """``value`` as ``field`` wants it (type, float32 range, choices, range).

    Raises:
      ConfigError: one line starting with ``where``.
    """
    if isinstance(value, (list, dict)) and too_deep(value):
        raise nesting_error(where)

    def fail(expect):
        raise ConfigError(f"{where}: expected {expect}, got {short(value)}")

    def number(x):
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            fail("a number")
        try:
            x = float(x)
        except OverflowError:  # an integer beyond float64
            fail(f"a number within float32's range (|x| <= {F32_MAX:.3g})")
        if not math.isfinite(x):
            fail("a finite number")
        if abs(x) > F32_MAX:
            fail(f"a number within float32's range (|x| <= {F32_MAX:.3g})")
        if x != 0 and abs(x) < F32_TINY:
            # XLA on CPU flushes float32 subnormals to zero.
            fail(f"0 or a magnitude of at least {F32_TINY:.3g} (smaller values are 0 in float32)")
        return x

    k = field.kind
    if value is None and field.default is None:
        return None
    if isinstance(value, (list, dict)) and k in ("int", "float", "bool", "str", "float_or_home"):
        kind = {
            "int": "an integer",
            "float": "a number",
            "bool": "true or false",
            "str": "a string",
            "float_or_home": 'a number or "home"',
        }[k]
        fail(f"{kind} (one value; to try several, use a [sweep] grid)")
    if k == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            fail("an integer")
        v = value
    elif k == "ints":
        vals = value if isinstance(value, list) else [value]
        if not vals or any(isinstance(x, bool) or not isinstance(x, int) for x in vals):
            fail("an integer or a non-empty list of integers")
        v = value
    elif k == "float":
        v = number(value)
    elif k == "bool":
        if not isinstance(value, bool):
            fail("true or false")
        v = value
    elif k == "str":
        if not isinstance(value, str):
            fail("a string")
        v = value
    elif k in ("floats", "floats_or_none"):
        if isinstance(value, list):
            if not value:
                fail("a non-empty list of numbers")
            v = [number(x) for x in value]
        else:
            v = number(value)
    elif k == "float_or_home":
        if isinstance(value, str) and value != "home":
            fail('a number or "home"')
        v = value if value == "home" else number(value)
    else:  # pragma: no cover - schema bug
        raise AssertionError(k)
    if field.choices and v not in field.choices:
        raise ConfigError(f"{where}: {v!r} is not allowed; allowed: {field.allowed}{suggest(str(v), field.choices)}")
    if field.check is not None:
        vals = v if isinstance(v, list) else [v]
        for x in vals:
            if isinstance(x, (int, float)) and not field.check(x):
                raise ConfigError(f"{where}: {short(x)} is out of range; allowed: {field.allowed}")
    return v


def coerce_sections(raw, source: str = "config") -> dict:
    """Every section and key of a raw config (not [sweep]) coerced, over the
    defaults; unknown sections and keys refused.

    Raises:
      ConfigError: one line naming ``source`` and the key.
    """
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: a config must be a table of sections, got {type(raw).__name__}")
    out = defaults()
    for section, body in raw.items():
        if section == "sweep":
            continue
        if section not in SCHEMA:
            raise ConfigError(
                f"{source}: unknown section [{section}]{suggest(section, SECTIONS)}; allowed: {', '.join(SECTIONS)}"
            )
        if not isinstance(body, dict):
            raise ConfigError(f"{source}: [{section}] must be a table")
        for key, value in body.items():
            field = field_of(f"{section}.{key}", source)
            out[section][key] = coerce(field, value, f"{source}: {section}.{key}")
    return out
