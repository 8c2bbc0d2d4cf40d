"""dmarl_jax: distributed (per-joint) tabular reinforcement learning on
multi-link robot arms, as one vectorised JAX program.

The package is layered; each layer imports only the ones above it here:

- ``core``: robots, kinematics, observations, rewards, random words, the env;
- ``agents``: TD targets, action selection, schedules, learners, architectures;
- ``train``: one run as a pure function, the lockstep lane batcher, greedy rollouts;
- ``config``: the TOML schema, its checks, sweep grids, the build of specs and params;
- ``interop``: ``make`` (gymnax's), the Gymnasium env and vector env;
- ``engine``: plans, execution, sharding, the results store, controllers;
- ``report``: metrics, tables, figures;
- ``cli_common``: what the command lines share (one-line argument errors);
- ``sweep``, ``control``, ``plots``: the command lines.

``dmarl_jax.env``, ``dmarl_jax.robots``, ``dmarl_jax.kinematics`` and
``dmarl_jax.metrics`` name the modules of ``core`` and ``report`` that users
reach for most, and ``dmarl_jax.make(name)`` builds an env and its params
from a config, as ``gymnax.make``; ``dmarl_jax.make_multi_agent(name)``
the joints as agents (JaxMARL's protocol) and ``dmarl_jax.parallel_env(name)``
the same as a PettingZoo ``ParallelEnv`` (all loaded on first use). Where
Gymnasium is imported, before or after, ``import dmarl_jax`` registers the
ids ``dmarl_jax/<config>-v0`` (:mod:`dmarl_jax.interop.registration`).

Run as a command (``python -m dmarl_jax.<command>``, a ``dmarl-*`` script),
the package makes Ctrl-C and SIGTERM exit 130 and 143 from its first line,
while the command loads JAX and before it has written anything; the command
then takes them over (:mod:`dmarl_jax.engine.interrupts`).
"""

from __future__ import annotations

import importlib
import os
import signal
import sys
from importlib import metadata

try:
    __version__ = metadata.version("dmarl_jax")  # pyproject.toml's, as installed
except metadata.PackageNotFoundError:  # a checkout on sys.path, never installed
    __version__ = "0+unknown"

_SHORT_NAMES = {
    "env": "dmarl_jax.core.env",
    "robots": "dmarl_jax.core.robots",
    "kinematics": "dmarl_jax.core.kinematics",
    "metrics": "dmarl_jax.report.metrics",
}

_MULTI_AGENT = {"make_multi_agent": "dmarl_jax.interop.multi_agent", "parallel_env": "dmarl_jax.interop.pettingzoo_env"}


# The Gymnasium ids, registered once Gymnasium is imported (standard library only; Gymnasium is not imported here).
importlib.import_module("dmarl_jax.interop.registration").register_on_import()


def __getattr__(name: str):
    if name == "make":
        return importlib.import_module("dmarl_jax.interop.make").make
    if name in ("make_multi_agent", "parallel_env"):
        return getattr(importlib.import_module(_MULTI_AGENT[name]), name)
    if name in _SHORT_NAMES:
        return importlib.import_module(_SHORT_NAMES[name])
    raise AttributeError(f"module 'dmarl_jax' has no attribute {name!r}")


def _run_as_command() -> bool:
    """True while ``python -m dmarl_jax...`` finds its module (``sys.argv[0]``
    is ``-m`` then) and in a ``dmarl-*`` console script."""
    argv0 = sys.argv[0] if sys.argv else ""
    if os.path.basename(argv0).startswith("dmarl-"):
        return True
    if argv0 != "-m":
        return False
    args = sys.orig_argv[1:]
    for i, arg in enumerate(args):
        if arg.startswith("-m"):
            name = arg[2:] or (args[i + 1] if i + 1 < len(args) else "")
            return name == "dmarl_jax" or name.startswith("dmarl_jax.")
    return False


def _interrupted_while_loading(signum, frame):
    os.write(2, b"\ninterrupted; nothing was written\n")
    os._exit(128 + signum)  # nothing to clean up yet


if _run_as_command():
    for _sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(_sig, _interrupted_while_loading)
