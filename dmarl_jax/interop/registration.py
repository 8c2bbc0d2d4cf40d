"""The Gymnasium ids ``dmarl_jax/<config>-v0``, one per shipped config,
registered by ``import dmarl_jax`` without importing Gymnasium.

:func:`register_envs` registers the ids with their entry points as strings
(Gymnasium imports :mod:`dmarl_jax.interop.gymnasium_env` on the first
``gymnasium.make``), so it imports nothing of the library's.
:func:`register_on_import`, which ``import dmarl_jax`` calls, runs it at
once where Gymnasium is already imported, and otherwise right after
Gymnasium's own ``import gymnasium`` (a one-shot finder on
``sys.meta_path`` that wraps Gymnasium's loader): ``import dmarl_jax,
gymnasium; gymnasium.make("dmarl_jax/paper_planar-v0")`` works in either
order, and where Gymnasium is never imported nothing of it is. (Gymnasium
1.x loads no plugins from package entry points.)

This module imports only the standard library.
"""

from __future__ import annotations

import importlib.abc
import sys
from importlib import resources

NAMESPACE = "dmarl_jax"
VERSION = 0
MODULE = "dmarl_jax.interop.gymnasium_env"
ENTRY_POINT = f"{MODULE}:ReachGymEnv"
VECTOR_ENTRY_POINT = f"{MODULE}:ReachVectorEnv"


def env_id(name: str) -> str:
    """The Gymnasium id of a shipped config: ``dmarl_jax/<name>-v0``."""
    return f"{NAMESPACE}/{name}-v{VERSION}"


def shipped_names() -> list[str]:
    """The shipped configs' names, sorted (``dmarl_jax.config.shipped()``,
    read here without importing the config layer)."""
    folder = resources.files("dmarl_jax") / "configs"
    return sorted(p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml") and p.is_file())


def register_envs(gymnasium) -> list[str]:
    """Register ``dmarl_jax/<name>-v0`` for every shipped config in the
    ``gymnasium`` module's registry: ``ReachGymEnv`` as entry point,
    ``ReachVectorEnv`` as vector entry point, the config's name as the
    keyword ``name_or_path``, no TimeLimit wrapper (the env truncates at its
    own step limit). Ids already registered are left as they are.

    Returns:
      The ids this call registered.
    """
    added = []
    for name in shipped_names():
        id_ = env_id(name)
        if id_ in gymnasium.envs.registration.registry:
            continue
        gymnasium.register(
            id=id_, entry_point=ENTRY_POINT, vector_entry_point=VECTOR_ENTRY_POINT, kwargs={"name_or_path": name}
        )
        added.append(id_)
    return added


class _RegisterAfterImport(importlib.abc.MetaPathFinder):
    """Finds ``gymnasium`` through the other finders, once, and has its
    loader call :func:`register_envs` after running the package."""

    def find_spec(self, fullname, path, target=None):
        if fullname != "gymnasium":
            return None
        if self in sys.meta_path:
            sys.meta_path.remove(self)
        for finder in sys.meta_path:
            spec = finder.find_spec(fullname, path, target) if hasattr(finder, "find_spec") else None
            if spec is not None:
                break
        else:
            return None
        loader = spec.loader
        if loader is not None and hasattr(loader, "exec_module"):
            run = loader.exec_module

            def exec_module(module):
                run(module)
                register_envs(module)

            loader.exec_module = exec_module
        return spec


def register_on_import() -> None:
    """:func:`register_envs` now if Gymnasium is imported, else once
    ``import gymnasium`` has run (nothing where it never is)."""
    if "gymnasium" in sys.modules:
        register_envs(sys.modules["gymnasium"])
    elif not any(isinstance(f, _RegisterAfterImport) for f in sys.meta_path):
        sys.meta_path.insert(0, _RegisterAfterImport())
