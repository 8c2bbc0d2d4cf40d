"""The settings of a config's sweep: each setting's overrides and config
(of one shard of them), their static groups (one compiled program each) and
the episodes an experiment traces. :mod:`dmarl_jax.engine.plan` plans their
chunks."""

from __future__ import annotations

from collections.abc import Callable

from dmarl_jax import config as C
from dmarl_jax.config import grids

#: (four consecutive goals, as the paper's Figs. 8 and 10).
TRACE_LAST = 4


def shard_of(overrides: list, shard: tuple | None) -> list:
    """The settings of shard ``(k, n)``: every n-th one from the k-th (all
    of them for None). A run's numbers do not depend on the other settings,
    so shards computed apart and merged equal one sweep."""
    if shard is None:
        return list(overrides)
    k, n = shard
    return [ov for i, ov in enumerate(overrides) if i % n == k]


def setting_configs(
    cfg: dict, shard: tuple | None = None, report: Callable[[str], None] = lambda text: None
) -> tuple[list[dict], list[dict]]:
    """(overrides, configs) of every setting of a config's sweep (of one
    shard of it, see :func:`shard_of`); ``report`` hears how many are done."""
    overrides = shard_of(grids.expand(cfg), shard)
    configs = []
    for i, ov in enumerate(overrides):
        if i % 4096 == 0:
            report(f"{i:,} of {len(overrides):,} settings read")
        # All of a setting's values at once: a setting may change the robot and its per-joint lists
        # together. Checked already: validating a config with a sweep checks every setting.
        configs.append(C.with_overrides(cfg, ov, source=f"sweep setting {i}", checked=True) if ov else cfg)
    return overrides, configs


def traces(cfg: dict) -> tuple[int, ...]:
    """The episodes whose joint paths an experiment records: the last
    :data:`TRACE_LAST` when ``sweep.trace`` says so, by default only for an
    experiment of one setting (a big sweep's traces would dwarf its logs)."""
    sweep = cfg.get("sweep") or {}
    on = sweep.get("trace", grids.count(cfg) == 1)
    K = cfg["experiment"]["episodes"]
    return tuple(range(max(0, K - TRACE_LAST), K)) if on else ()


def static_groups(sweep: dict, overrides: list[dict], configs: list[dict]) -> list[list[int]]:
    """The settings (indices) of each static group, in order of first
    appearance: settings whose ``config.static_key`` is the same compile to
    one program. A setting's static key depends only on the static keys it
    sets, so it is computed once per combination of their values."""
    static_swept = [k for k in grids.swept_keys(sweep) if C.field_of(k).static]
    by_key: dict[tuple, list[int]] = {}
    key_of: dict = {}
    for i, (ov, c) in enumerate(zip(overrides, configs)):
        which = repr([ov.get(k) for k in static_swept])
        if which not in key_of:
            key_of[which] = C.static_key(c)
        by_key.setdefault(key_of[which], []).append(i)
    return list(by_key.values())
