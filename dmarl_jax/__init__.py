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
from a config, as ``gymnax.make`` (all loaded on first use).
"""

from __future__ import annotations

import importlib

__version__ = "0.2.0"

_SHORT_NAMES = {
    "env": "dmarl_jax.core.env",
    "robots": "dmarl_jax.core.robots",
    "kinematics": "dmarl_jax.core.kinematics",
    "metrics": "dmarl_jax.report.metrics",
}


def __getattr__(name: str):
    if name == "make":
        return importlib.import_module("dmarl_jax.interop.make").make
    if name in _SHORT_NAMES:
        return importlib.import_module(_SHORT_NAMES[name])
    raise AttributeError(f"module 'dmarl_jax' has no attribute {name!r}")
