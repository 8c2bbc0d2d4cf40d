"""Values found by module name: the learners and the architectures are
packages of one module each, named after the value it holds. Listing the
names imports nothing (the config schema reads them without loading JAX)."""

from __future__ import annotations

import importlib
import pkgutil


class Registry:
    """The modules of a package, each holding one value under ``attr``.

    Attributes:
      names: every module's name, in alphabetical order.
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
