"""Values found by module name, and the config keys they declare.

The reward kinds (:mod:`dmarl_jax.core.rewards`), the learners and the
architectures (:mod:`dmarl_jax.agents`) are packages of one module each,
named after the value it holds. Listing the names imports nothing; a value
that has config keys declares them as :class:`Param` records, from which
the config schema, the build of the traced parameters and the checks
derive, so a new value is one module (plus its test) that nothing else
names.
"""

from __future__ import annotations

import collections
import dataclasses
import importlib
import math
import pkgutil
from typing import Any, TypedDict

import numpy as np


class Registry:
    """The modules of a package, each holding one value under ``attr``.

    Attributes:
      names: every module's name, in alphabetical order (modules whose
        name starts with ``_`` are not values).
    """

    def __init__(self, package: str, path, attr: str, kind: str):
        self.package, self.attr, self.kind = package, attr, kind
        self.names = tuple(sorted(m.name for m in pkgutil.iter_modules(path) if not m.name.startswith("_")))

    def get(self, name: str):
        """The value called ``name``.

        Raises:
          ValueError: no such module (the message lists the names).
        """
        if name not in self.names:
            raise ValueError(f"{self.kind} must be one of {self.names}, got {name!r}")
        value = getattr(importlib.import_module(f"{self.package}.{name}"), self.attr)
        if value.name != name:
            raise AssertionError(f"{self.package}.{name} holds a {self.kind} named {value.name!r}")
        return value

    def values(self) -> tuple:
        """Every value, in the order of :attr:`names` (imports every module)."""
        return tuple(self.get(n) for n in self.names)


@dataclasses.dataclass(frozen=True)
class Param:
    """A config key a value declares, with what the config schema needs to
    check it.

    Attributes:
      key: the key's name within its config section (``alpha_neg`` of
        ``[agent]``); a traced key is also its parameter's field name
        unless the value maps keys to fields itself (the reward kinds).
      default: its value when the config does not set it (None: unset).
      doc: one line for the schema's documentation.
      kind: the schema's kind of value: ``float`` (default) or ``int``.
      low, high: bounds of the allowed values (infinite: unbounded).
      low_open, high_open: the bound itself is not allowed.
      static: the key fixes shapes or control flow (a sweep over it
        compiles one program per value); otherwise a traced value.
    """

    key: str
    default: Any
    doc: str
    kind: str = "float"
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False
    static: bool = False


class Bounds(TypedDict, total=False):
    """Keyword arguments of :class:`Param` a module shares between its keys
    (``Param(key, default, doc, **bounds)``)."""

    low: float
    high: float
    low_open: bool
    high_open: bool


def merged(groups) -> dict[str, Param]:
    """{key: Param} of several values' declarations, in order of first
    declaration; a key two values declare must be declared alike (two
    learners sharing a rate, say).

    Args:
      groups: (owner name, Params) pairs.

    Raises:
      AssertionError: a key declared in two different ways.
    """
    out: dict[str, Param] = {}
    owner: dict[str, str] = {}
    for name, params in groups:
        for p in params:
            if p.key in out and out[p.key] != p:
                raise AssertionError(f"{name} declares {p.key!r} unlike {owner[p.key]}: {p} != {out[p.key]}")
            out.setdefault(p.key, p)
            owner.setdefault(p.key, name)
    return out


def traced_tuple(name: str, module: str, fields: dict[str, float], doc: str):
    """A NamedTuple class of float32 scalar fields, with defaults.

    Args:
      name: the class name.
      module: the module that holds it (for pickling and repr).
      fields: {field: default}, in order.
      doc: its docstring.
    """
    # Through a plain name: mypy special-cases a direct namedtuple call and needs a literal name and
    # fields, which these are not; the function's own type (a tuple class) is all there is to know.
    make = collections.namedtuple
    cls = make(name, tuple(fields), defaults=tuple(np.float32(v) for v in fields.values()), module=module)
    cls.__doc__ = doc
    return cls
