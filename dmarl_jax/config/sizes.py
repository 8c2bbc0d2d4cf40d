"""The sizes a config asks for: steps per run (the int32 step counter),
environment steps in all, and the bytes of one run's float32 tables;
the check that they fit."""

from __future__ import annotations

import math

from dmarl_jax.agents import architectures, learners
from dmarl_jax.config import build
from dmarl_jax.config.schema import ConfigError

# Per-config sanity limits (grids.py limits the number of settings, the
# engine's plan the memory of whole batches).
MAX_TOTAL_STEPS = 10**12  # settings x restarts x episodes x max_steps
MAX_RUN_STEPS = 2**31 - 2  # a run's int32 step counter n and draw index n + 1
MAX_Q_TABLE_BYTES = 2**30  # the float32 tables of one run


def steps_requested(cfg: dict) -> int:
    """Environment steps of one config: restarts x episodes x max_steps."""
    ex = cfg["experiment"]
    return ex["restarts"] * ex["episodes"] * cfg["env"]["max_steps"]


def check_sizes(cfg: dict, source: str):
    """Steps per run and in all, and the bytes of one run's tables."""
    ex = cfg["experiment"]
    per_run = ex["episodes"] * cfg["env"]["max_steps"]
    if per_run > MAX_RUN_STEPS:
        raise ConfigError(
            f"{source}: experiment.episodes x env.max_steps = {per_run:,} steps per run "
            f"overflows the int32 step counter; allowed: at most {MAX_RUN_STEPS:,}"
        )
    total = steps_requested(cfg)
    if total > MAX_TOTAL_STEPS:
        raise ConfigError(
            f"{source}: experiment.restarts x experiment.episodes x env.max_steps = "
            f"{total:.3g} environment steps; allowed: at most {MAX_TOTAL_STEPS:.0e}"
        )
    N, S, A = table_shape(cfg)
    copies = table_copies(cfg)
    entries = N * S * A
    nbytes = 4 * copies * entries  # table_bytes
    if nbytes > MAX_Q_TABLE_BYTES:
        arch = cfg["agent"]["architecture"]
        extra = f" (x{copies}: the {cfg['agent']['learner']} learner's extra table)" if copies > 1 else ""
        other = ""
        if arch != "per_joint":
            spec = build.env_spec(cfg)
            n_pj = math.prod(architectures.get("per_joint").table_shape(spec))
            other = f'; or agent.architecture = "per_joint": {n_pj:,} entries'
        raise ConfigError(
            f"{source}: agent.architecture = {arch!r} needs {N:,} float32 table(s) of {S:,} states x "
            f"{A:,} actions = {entries:.4g} entries, {nbytes:.4g} bytes ({nbytes / 2**30:.3g} GiB){extra}; "
            f"allowed: at most {MAX_Q_TABLE_BYTES / 2**30:.3g} GiB per run (fewer joints, "
            f"observation.joint_bins or actions.increments{other})"
        )


def table_shape(cfg: dict) -> tuple:
    """(agents, states, actions) of one run's Q tables, from the config
    alone: the architecture's shape in exact Python integers, however large
    (no array is made)."""
    return architectures.get(cfg["agent"]["architecture"]).table_shape(build.env_spec(cfg))


def table_entries(cfg: dict) -> int:
    """Q-table entries of one run (all agents)."""
    return math.prod(table_shape(cfg))


def table_copies(cfg: dict) -> int:
    """Tables of that shape one run carries: Q, and the learner's extra
    table if it has one (the lenient learner's temperatures)."""
    return 1 + (learners.get(cfg["agent"]["learner"]).init_extra is not None)


def table_bytes(cfg: dict) -> int:
    """Bytes of one run's float32 tables."""
    return 4 * table_copies(cfg) * table_entries(cfg)
