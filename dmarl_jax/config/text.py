"""Scans of TOML text before (or instead of) parsing it: the key of a value
nested too deep for tomllib's recursion (:func:`too_deep_key`) and the key
of an integer too long for Python's int-string conversion
(:func:`long_integer_key`), so that either is refused in one line naming
its key."""

from __future__ import annotations

import re
import sys
import tomllib

from dmarl_jax.config.schema import SCHEMA, ConfigError
from dmarl_jax.config.values import MAX_NESTING

# What the nesting scan of TOML text stops at: strings (skipped whole),
# comments, and the brackets of arrays, inline tables and table headers.
_TOKEN = re.compile(r'"""|\'\'\'|["\'#\[\]{}]')
_STRING_END = {
    '"': re.compile(r'(?:[^"\\\n]|\\.)*"?'),
    "'": re.compile(r"[^'\n]*'?"),
    '"""': re.compile(r'(?:[^"\\]|\\.|"(?!""))*(?:"""|$)"{0,2}', re.DOTALL),
    "'''": re.compile(r"(?:[^']|'(?!''))*(?:'''|$)'{0,2}", re.DOTALL),
}


def too_deep_key(text: str) -> str | None:
    """The key of the first value of TOML ``text`` whose arrays or inline
    tables nest more than :data:`~dmarl_jax.config.values.MAX_NESTING`
    deep (``section.key`` as written), or None. A scan of the brackets
    outside strings and comments, without recursion: tomllib recurses once
    per level and would exhaust Python's stack on such a value."""
    depth, pos, n = 0, 0, len(text)
    section, value_start = "", 0
    while True:
        m = _TOKEN.search(text, pos)
        if m is None:
            return None
        tok, i = m.group(), m.start()
        if tok in _STRING_END:
            string = _STRING_END[tok].match(text, i + len(tok))  # matches, if only the empty string
            pos = n if string is None else string.end()
        elif tok == "#":
            end = text.find("\n", i)
            pos = n if end < 0 else end
        elif tok in "]}":
            depth, pos = max(depth - 1, 0), i + 1
        elif depth == 0 and tok == "[" and not text[text.rfind("\n", 0, i) + 1 : i].strip():
            # A table header: the section of the keys that follow.
            end = text.find("\n", i)
            pos = n if end < 0 else end
            section = text[i:pos].split("#", 1)[0].strip().strip("[]").strip()
        else:
            if depth == 0:
                value_start = i
            depth, pos = depth + 1, i + 1
            if depth > MAX_NESTING:
                line = text[text.rfind("\n", 0, value_start) + 1 : value_start]
                key = line.split("=", 1)[0].strip()
                return f"{section}.{key}" if section else key


def _long_integer(limit: int) -> re.Pattern:
    """A decimal integer literal of more than ``limit`` digits (Python's
    int-string limit, ``sys.get_int_max_str_digits()``), not part of a float."""
    return re.compile(rf"(?<![\w.])[+-]?[0-9](?:_?[0-9]){{{limit},}}(?![\w.])")


# What :func:`long_integer_key` writes over a long integer to find its key: a
# float no config holds, valid TOML inside a string as outside one.
_MARK = 1.2345678987654321e-300


def long_integer_key(text: str) -> str | None:
    """The dotted key (``section.key``; deeper for a [sweep] table) of the
    first decimal integer of TOML ``text`` too long for Python's int-string
    conversion, or None where none is found."""
    limit = sys.get_int_max_str_digits()
    if limit <= 0:
        return None
    marked = _long_integer(limit).sub(repr(_MARK), text)
    try:
        raw = tomllib.loads(marked)
    except ValueError:
        return None
    stack: list[tuple[str, object]] = [("", raw)]
    while stack:
        where, value = stack.pop(0)
        if isinstance(value, dict):
            stack[:0] = [(f"{where}.{k}" if where else str(k), v) for k, v in value.items()]
        elif isinstance(value, list):
            stack[:0] = [(where, v) for v in value]
        elif isinstance(value, float) and value == _MARK:
            return where
    return None


def long_integer_error(where: str, key: str | None) -> ConfigError:
    """The one-line error of an integer too long to read, at ``key`` (None:
    unknown) of ``where``; ``allowed`` names the key's range where the
    schema has one."""
    limit = sys.get_int_max_str_digits()
    allowed = f"integers of at most {limit:,} digits"
    if key is not None and key.count(".") == 1:
        section, name = key.split(".")
        field = SCHEMA.get(section, {}).get(name)
        if field is not None and field.allowed:
            allowed = field.allowed
    at = f"{key}: " if key and not where.endswith(key) else ""
    return ConfigError(f"{where}: {at}an integer of more than {limit:,} digits, too long to read; allowed: {allowed}")
