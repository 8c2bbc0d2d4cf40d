"""Plans a sweep: the settings of each config and their static groups (one
compiled program each: :mod:`dmarl_jax.engine.settings`), the runs' keys,
and memory-sized chunks of each group's flat (setting x restart) batch;
refused before any work when it does not fit or would take too long (the
estimates and the limits: :mod:`dmarl_jax.engine.budget`).

Two properties the rest of the engine relies on:

- A run's key is ``fold_in(fold_in(key(seed), setting_id), restart)``
  (:func:`run_keys`) and its numbers depend only on its key and params, so
  they do not depend on the chunk it runs in, the chunk size, the device
  count, or which other settings share the sweep.
- Every chunk of a group has the same shape (the last one is padded with
  copies of a run, dropped afterwards), so a group compiles once.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from dmarl_jax import config as C
from dmarl_jax.config import checks, grids
from dmarl_jax.engine import budget, sharding
from dmarl_jax.engine.budget import PlanError  # the planner's refusal, raised by the limits it checks
from dmarl_jax.engine.settings import setting_configs, static_groups, traces
from dmarl_jax.train.spec import Params, TrainSpec


def run_keys(seed: int, setting_ids, restarts: int) -> jax.Array:
    """[S * R] keys: fold_in(fold_in(key(seed), setting_id), restart).

    A run's key depends only on the base seed, its setting's coordinates and
    its restart index, never on the other settings or restarts of a sweep."""
    sid = np.repeat(np.asarray(setting_ids, np.uint32), restarts)
    rid = np.tile(np.arange(restarts, dtype=np.uint32), len(setting_ids))
    return jax.random.wrap_key_data(_key_data(jax.random.key(seed), sid, rid))


@jax.jit
def _key_data_jit(base, sid, rid):
    fold = lambda s, r: jax.random.fold_in(jax.random.fold_in(base, s), r)
    return jax.random.key_data(jax.vmap(fold)(sid, rid))


def _key_data(base, sid, rid) -> jax.Array:
    """[B, ...] raw key data of the runs (setting id ``sid``, restart ``rid``)."""
    return _key_data_jit(base, jnp.asarray(sid, jnp.uint32), jnp.asarray(rid, jnp.uint32))


def _stack_params(param_iter, n: int, report: Callable = lambda text: None) -> Params:
    """``n`` settings' Params (host leaves) stacked: leaves [n, ...], filled
    one setting at a time (``report`` hears how many are done)."""
    out: list = []
    treedef = None
    for j, p in enumerate(param_iter):
        if j % 4096 == 0:
            report(f"{j:,} of {n:,} settings of a group built")
        leaves = jax.tree.leaves(p)
        if treedef is None:
            treedef = jax.tree.structure(p)
            out = [np.empty((n,) + np.shape(x), np.asarray(x).dtype) for x in leaves]
        for a, x in zip(out, leaves):
            a[j] = x
    return jax.tree.unflatten(treedef, out)


def stack_params(param_list, restarts: int) -> Params:
    """Stacks S settings' Params and repeats each R times: leaves [S * R, ...]."""
    stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *param_list)
    return jax.tree.map(lambda x: jnp.repeat(x, restarts, axis=0), stacked)


# -- plans --------------------------------------------------------------------


def config_hash(cfg: dict, trace_episodes=(), return_q=False) -> str:
    """sha256 of everything that fixes an experiment's numbers: the config
    with every value explicit, minus the engine options that change none
    (grids.ENGINE_KEYS), and what is recorded."""
    c = dict(cfg)
    if "sweep" in c:
        c["sweep"] = {k: v for k, v in c["sweep"].items() if k not in grids.ENGINE_KEYS}
    text = C.dumps(c) + json.dumps({"trace": list(trace_episodes), "return_q": bool(return_q)})
    return hashlib.sha256(text.encode()).hexdigest()


@dataclasses.dataclass
class Group:
    """Settings of one experiment that share their static structure: one
    compiled program, run over ``n_chunks`` chunks of ``chunk_runs`` runs.

    The group's flat batch is setting-major: run ``b`` is restart
    ``b % restarts`` of setting ``settings[b // restarts]`` (neighbouring
    runs of one setting tend to last alike, which keeps a chunk's slowest
    run close to its typical one).
    """

    experiment: str
    index: int
    spec: TrainSpec
    settings: list[int]
    restarts: int
    chunk_runs: int
    params: Params  # numpy leaves [len(settings), ...]
    setting_ids: np.ndarray  # [len(settings)] uint32

    @property
    def runs(self) -> int:
        return len(self.settings) * self.restarts

    @property
    def n_chunks(self) -> int:
        return -(-self.runs // self.chunk_runs)

    def chunk_name(self, c: int) -> str:
        return f"{self.experiment}-{self.index}-{c}"

    def chunk_bounds(self, c: int) -> tuple[int, int]:
        return c * self.chunk_runs, min((c + 1) * self.chunk_runs, self.runs)


@dataclasses.dataclass
class ExperimentPlan:
    """One config's settings (one shard of them), their groups, and what is
    recorded."""

    cfg: dict
    overrides: list
    configs: list
    groups: list[Group]
    trace_episodes: tuple
    return_q: bool
    hash: str
    shard: tuple | None = None

    @property
    def name(self) -> str:
        return self.cfg["experiment"]["name"]


@dataclasses.dataclass
class Plan:
    """Everything a sweep will compute, and its cost estimate."""

    experiments: list[ExperimentPlan]
    n_devices: int
    estimate: dict

    @property
    def groups(self) -> list[Group]:
        return [g for e in self.experiments for g in e.groups]

    @property
    def n_chunks(self) -> int:
        return sum(g.n_chunks for g in self.groups)

    @property
    def id(self) -> str:
        """A hash of the plan: configs and chunk layout. Stored in every
        chunk file, so chunks of another plan are never mixed in."""
        h = hashlib.sha256()
        for e in self.experiments:
            h.update(e.hash.encode())
            if e.shard is not None:
                h.update(f"shard {e.shard[0]}/{e.shard[1]}".encode())
            for g in e.groups:
                h.update(f"{g.index}:{g.chunk_runs}:{g.settings}".encode())
        return h.hexdigest()[:16]


# -- planning -----------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class PlanOptions:
    """How :func:`plan` plans; every field has a default.

    Attributes:
      n_devices: devices to shard over (default: all of jax.devices()).
      chunk_runs: runs per chunk; default each config's ``sweep.chunk_runs``
        or, when 0 or absent, the most that fit the memory budget, capped by
        :data:`budget.CHUNK_RUNS_PER_DEVICE
        <dmarl_jax.engine.budget.CHUNK_RUNS_PER_DEVICE>` per device.
      memory_gb: device memory a chunk may use, per device; default
        ``sweep.memory_gb`` or a safe fraction of the device (60% of an
        accelerator's memory; on a CPU a quarter of the free host memory,
        shared between the virtual devices).
      max_hours: refuse a sweep whose worst case (every episode to the step
        limit) would take longer at :data:`budget.NOMINAL_RUN_STEPS_PER_S
        <dmarl_jax.engine.budget.NOMINAL_RUN_STEPS_PER_S>` per device;
        default ``sweep.max_hours`` or 24.
      force: plan anyway (a chunk of one run per device at least).
      return_q: also return the final Q tables.
      trace_episodes: episodes whose joint paths are recorded, for every
        config (those past a config's last episode are dropped); default
        each config's :func:`~dmarl_jax.engine.settings.traces`.
      chunk_runs_of: ``{"<experiment>-<group>": chunk_runs}`` to reproduce
        a stored plan (resume).
      shard: ``(k, n)``: plan only shard k of n of every config's settings
        (:func:`~dmarl_jax.engine.settings.shard_of`).
      progress: called with a line of text while a large sweep is planned
        (after a few seconds, then every few); default silent.
    """

    n_devices: int | None = None
    chunk_runs: int | None = None
    memory_gb: float | None = None
    max_hours: float | None = None
    force: bool = False
    return_q: bool = False
    trace_episodes: tuple | None = None
    chunk_runs_of: dict | None = None
    shard: tuple | None = None
    progress: Callable[[str], None] | None = None


@dataclasses.dataclass(frozen=True)
class _Devices:
    """What a plan shards over: ``n`` devices like ``first``, of ``platform``."""

    n: int
    first: object
    platform: str


def plan(cfgs: list[dict], options: PlanOptions | None = None, **fields) -> Plan:
    """Plans the chunks of one or more configs.

    Args:
      cfgs: validated configs (one experiment each; names must differ).
      options: how to plan (default: :class:`PlanOptions`'s defaults).
      fields: :class:`PlanOptions` fields that replace those of ``options``,
        e.g. ``plan(cfgs, chunk_runs=4)``.

    Raises:
      PlanError: refused, with the estimate.
      config.ConfigError: a setting's values do not validate.
    """
    o = dataclasses.replace(options or PlanOptions(), **fields)
    devices = jax.devices()
    dev = _Devices(n=o.n_devices or len(devices), first=devices[0], platform=devices[0].platform)
    host_free = sharding.host_memory_bytes()
    if not o.force:
        # From the sweeps' values alone: a sweep too long for the limit is refused before any setting is built.
        quick = [budget.worst_run_steps(cfg, o.shard) for cfg in cfgs]
        budget.check_time(sum(r for r, _ in quick), sum(s for _, s in quick), dev.n, _limit_hours(cfgs, o))
    planned = [_plan_experiment(cfg, o, dev) for cfg in cfgs]
    experiments = [e for e, _ in planned]
    estimate = _estimate(cfgs, experiments, [c for _, costs in planned for c in costs], o, dev, host_free)
    return Plan(experiments=experiments, n_devices=dev.n, estimate=estimate)


def _plan_experiment(cfg: dict, o: PlanOptions, dev: _Devices) -> tuple[ExperimentPlan, list[dict]]:
    """One config's plan, and the cost of each of its groups
    (:func:`budget.run_bytes <dmarl_jax.engine.budget.run_bytes>`, with the
    ``chunk_device`` bytes of one of its chunks per device).

    Raises:
      PlanError: a shard holds none of the settings, or a group's chunk
        does not fit the device budget (unless ``o.force``).
    """
    name = cfg["experiment"]["name"]
    sweep = cfg.get("sweep") or {}
    report = checks.Reporter(o.progress, f"{name}: planning")
    overrides, configs = _shard_settings(cfg, o.shard, report)
    tr = _trace_episodes(cfg, o.trace_episodes)
    R = cfg["experiment"]["restarts"]
    groups_of = static_groups(sweep, overrides, configs)
    device_b = budget.device_budget(
        o.memory_gb if o.memory_gb is not None else sweep.get("memory_gb"), dev.first, dev.n
    )
    want = o.chunk_runs if o.chunk_runs is not None else sweep.get("chunk_runs", 0)
    groups, costs = [], []
    for gi, idx in enumerate(groups_of):
        spec = C.train_spec(configs[idx[0]], trace_episodes=tr, return_q=o.return_q)
        params = _stack_params((C.params(configs[i], host=True) for i in idx), len(idx), report)
        cost = budget.run_bytes(spec, params)
        cr = budget.chunk_runs(
            len(idx) * R,
            cost["device"],
            device_b,
            dev.n,
            dev.platform,
            want=want,
            stored=(o.chunk_runs_of or {}).get(f"{name}-{gi}"),
            force=o.force,
        )
        costs.append({**cost, "chunk_device": budget.check_chunk(name, cr, cost, device_b, dev.n, o.force)})
        groups.append(
            Group(
                experiment=name,
                index=gi,
                spec=spec,
                settings=idx,
                restarts=R,
                chunk_runs=cr,
                params=params,
                setting_ids=np.asarray([grids.setting_id(overrides[i]) for i in idx], np.uint32),
            )
        )
    e = ExperimentPlan(
        cfg=cfg,
        overrides=overrides,
        configs=configs,
        groups=groups,
        trace_episodes=tr,
        return_q=o.return_q,
        hash=config_hash(cfg, tr, o.return_q),
        shard=o.shard,
    )
    return e, costs


def _shard_settings(cfg: dict, shard: tuple | None, report: Callable) -> tuple[list[dict], list[dict]]:
    """:func:`~dmarl_jax.engine.settings.setting_configs` of a shard that holds at least one setting.

    Raises:
      PlanError: the shard holds none.
    """
    overrides, configs = setting_configs(cfg, shard, report)
    if not overrides:
        assert shard is not None, "a validated sweep holds at least one setting; only a shard can hold none"
        raise PlanError(
            f"{cfg['experiment']['name']}: shard {shard[0]}/{shard[1]} holds none of its "
            f"{grids.count(cfg)} settings; allowed: at most {grids.count(cfg)} shards"
        )
    return overrides, configs


def _trace_episodes(cfg: dict, asked: tuple | None) -> tuple:
    """The episodes an experiment traces: those ``asked`` for that it has,
    by default :func:`~dmarl_jax.engine.settings.traces`."""
    K = cfg["experiment"]["episodes"]
    return traces(cfg) if asked is None else tuple(t for t in asked if t < K)


def _limit_hours(cfgs: list[dict], o: PlanOptions) -> float:
    """The worst-case hours a plan may take: ``o.max_hours``, else the
    smallest ``sweep.max_hours`` of the configs, else the default."""
    if o.max_hours is not None:
        return o.max_hours
    return min((c.get("sweep") or {}).get("max_hours", budget.DEFAULT_MAX_HOURS) for c in cfgs)


def _estimate(
    cfgs: list[dict],
    experiments: list[ExperimentPlan],
    costs: list[dict],
    o: PlanOptions,
    dev: _Devices,
    host_free: float,
) -> dict:
    """A plan's cost estimate, once it passes the sweep-wide limits (the
    worst-case time, the results' host memory); ``costs``: each group's, in
    the groups' order.

    Raises:
      PlanError: a limit is exceeded (unless ``o.force``).
    """
    groups = [g for e in experiments for g in e.groups]
    worst_steps = sum(g.runs * g.spec.episodes * g.spec.env.max_steps for g in groups)
    host_bytes = sum(g.runs * c["output"] for g, c in zip(groups, costs))
    runs = sum(g.runs for g in groups)
    worst_h = budget.check_time(runs, worst_steps, dev.n, _limit_hours(cfgs, o), o.force)
    budget.check_host(runs, host_bytes, host_free, o.force)
    chunk_device = max([0] + [c["chunk_device"] for c in costs])
    return {
        "runs": runs,
        "worst_run_steps": int(worst_steps),
        "worst_hours": worst_h,
        "host_result_bytes": int(host_bytes),
        "chunk_device_bytes": int(chunk_device),
        "n_devices": dev.n,
        "platform": dev.platform,
    }
