"""Plans a sweep: the settings of each config, their static groups (one
compiled program each), the runs' keys, a memory estimate per run, and
memory-sized chunks of each group's flat (setting x restart) batch; refused
before any work when it does not fit or would take too long.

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
import math
from typing import Callable

import numpy as np
import jax
import jax.numpy as jnp

from dmarl_jax import config as C
from dmarl_jax.config import checks, grids
from dmarl_jax.engine import sharding
from dmarl_jax.train.run import make_init
from dmarl_jax.train.spec import Params, TrainSpec

#: (four consecutive goals, as the paper's Figs. 8 and 10).
TRACE_LAST = 4
#: Runs per device in one chunk when memory allows more. On a CPU larger
#: batches stop paying off (bench/sweep_scale.py): the lockstep loop runs
#: as long as its slowest run, so a chunk's cost grows with its size while
#: the vectorisation gain has flattened out. Accelerators want wide batches.
CHUNK_RUNS_PER_DEVICE = {"cpu": 1024, "default": 4096}
#: Run-steps per second per device assumed when bounding a sweep's time
#: before it starts: a conservative figure for one CPU core on the planar
#: arm (bench/sweep_scale.py measures the real one).
NOMINAL_RUN_STEPS_PER_S = 5e5
DEFAULT_MAX_HOURS = 24.0
#: Device memory per run is estimated as this many copies of the loop's
#: carry (the while_loop's input and output buffers and the step's
#: temporaries) plus the outputs and inputs.
CARRY_COPIES = 3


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


# -- settings and plans --------------------------------------------------------

def shard_of(overrides: list, shard: tuple | None) -> list:
    """The settings of shard ``(k, n)``: every n-th one from the k-th (all
    of them for None). A run's numbers do not depend on the other settings,
    so shards computed apart and merged equal one sweep."""
    if shard is None:
        return list(overrides)
    k, n = shard
    return [ov for i, ov in enumerate(overrides) if i % n == k]


def setting_configs(cfg: dict, shard: tuple | None = None,
                    report: Callable[[str], None] = lambda text: None) -> tuple[list[dict], list[dict]]:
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


def config_hash(cfg: dict, trace_episodes=(), return_q=False) -> str:
    """sha256 of everything that fixes an experiment's numbers: the config
    with every value explicit, minus the engine options that change none
    (grids.ENGINE_KEYS), and what is recorded."""
    c = dict(cfg)
    if "sweep" in c:
        c["sweep"] = {k: v for k, v in c["sweep"].items() if k not in grids.ENGINE_KEYS}
    text = C.dumps(c) + json.dumps({"trace": list(trace_episodes), "return_q": bool(return_q)})
    return hashlib.sha256(text.encode()).hexdigest()


def _tree_bytes(tree) -> int:
    def nbytes(x):
        if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
            return math.prod(x.shape) * 8  # a threefry key: two uint32 words
        return math.prod(x.shape) * np.dtype(x.dtype).itemsize
    return int(sum(nbytes(x) for x in jax.tree.leaves(tree)))


_RUN_BYTES: dict = {}


def run_bytes(spec: TrainSpec, params: Params) -> dict:
    """Bytes one run needs, from the shapes of its state and outputs
    (jax.eval_shape: a trace, no compile).

    Args:
      spec: the static structure.
      params: one setting's Params, or a stack of them (leading axis
        ignored); only shapes are used.

    Returns:
      dict with ``q_tables``, ``logs`` (per-episode arrays), ``traces``,
      ``state`` (the loop's whole carry), ``output`` (what comes back to
      the host, bounded by the carry less the Q tables unless they are
      returned) and ``device`` (estimated device memory of the run in a
      chunk: :data:`CARRY_COPIES` carries plus outputs and inputs).
    """
    pair = jax.tree.map(lambda x: jax.ShapeDtypeStruct((2,) + np.shape(x)[1:], np.asarray(x).dtype),
                        params)
    cache_key = (spec, str(jax.tree.map(lambda a: (a.shape, str(a.dtype)), pair)))
    if cache_key in _RUN_BYTES:
        return _RUN_BYTES[cache_key]
    J, K = spec.env.n_joints, spec.episodes
    # The learner's tables (per-joint or centralized); a learner with an
    # extra table (lenient temperatures) carries one of the same shape, which
    # never leaves the device.
    q_b = int(np.prod(spec.table_shape)) * 4
    temp_b = q_b if spec.learner.init_extra is not None else 0
    T = len(spec.trace_episodes)
    keys = jax.ShapeDtypeStruct((2,), jax.random.key(0).dtype)
    state = jax.eval_shape(jax.vmap(make_init(spec)), keys, pair)
    # The outputs are fields of the final carry, so the carry bounds them;
    # tracing the whole training loop for their exact shapes would cost
    # about a second per group before any work starts.
    state_b = _tree_bytes(state) // 2
    out_b = state_b - temp_b - (0 if spec.return_q else q_b)
    in_b = _tree_bytes(pair) // 2 + 8
    _RUN_BYTES[cache_key] = {
        "q_tables": q_b,
        "logs": K * (4 + 1 + 4 + 4 + 4),
        "traces": T * ((spec.env.max_steps + 1) * J + 3) * 4,
        "state": state_b,
        "output": out_b,
        "device": CARRY_COPIES * state_b + out_b + in_b,
    }
    return _RUN_BYTES[cache_key]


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


class PlanError(ValueError):
    """A sweep is refused before any work: it does not fit the memory
    budget or would take too long. One line, with the estimate."""


def _auto_chunk_runs(runs: int, per_run: int, device_budget: float, n_dev: int, platform: str,
                     force: bool) -> int:
    cap = CHUNK_RUNS_PER_DEVICE.get(platform, CHUNK_RUNS_PER_DEVICE["default"])
    fit = int(device_budget // max(per_run, 1))
    if fit < 1 and not force:
        raise PlanError(
            f"one run needs about {gib(per_run)} of device memory, more than the budget of "
            f"{gib(device_budget)} per device (sweep.memory_gb / --memory-gb; --force runs anyway)")
    per_dev = max(1, min(cap, fit))
    need_per_dev = -(-runs // n_dev)
    per_dev = min(per_dev, need_per_dev)
    # Spread the runs evenly over the chunks so that the last one is not
    # mostly padding.
    n_chunks = -(-need_per_dev // per_dev)
    per_dev = -(-need_per_dev // n_chunks)
    return max(2, per_dev * n_dev)


def default_device_budget(device, n_devices: int = 1) -> tuple[float, str]:
    """Bytes a chunk may use per device when no budget is given, and what
    they are: 60% of an accelerator's memory; on a CPU a quarter of the free
    host memory, shared among the ``n_devices`` virtual devices."""
    acc = sharding.device_memory_bytes(device)
    if acc:
        return 0.6 * acc, "60% of the accelerator's memory"
    share = "" if n_devices == 1 else f", shared by {n_devices} devices"
    return 0.25 * sharding.host_memory_bytes() / n_devices, f"a quarter of the free host memory{share}"


def gib(b) -> str:
    """A byte count for a message: MiB below 128 MiB, else GiB."""
    return f"{b / 2**30:.3g} GiB" if b >= 2**27 else f"{b / 2**20:.3g} MiB"


def plan(cfgs: list[dict], *, n_devices: int | None = None, chunk_runs: int | None = None,
         memory_gb: float | None = None, max_hours: float | None = None, force: bool = False,
         return_q: bool = False, trace_episodes: tuple | None = None,
         chunk_runs_of: dict | None = None, shard: tuple | None = None,
         progress: Callable[[str], None] | None = None) -> Plan:
    """Plans the chunks of one or more configs.

    Args:
      cfgs: validated configs (one experiment each; names must differ).
      n_devices: devices to shard over (default: all of jax.devices()).
      chunk_runs: runs per chunk; default each config's ``sweep.chunk_runs``
        or, when 0 or absent, the most that fit the memory budget, capped by
        :data:`CHUNK_RUNS_PER_DEVICE` per device.
      memory_gb: device memory a chunk may use, per device; default
        ``sweep.memory_gb`` or a safe fraction of the device (60% of an
        accelerator's memory; on a CPU a quarter of the free host memory,
        shared between the virtual devices).
      max_hours: refuse a sweep whose worst case (every episode to the step
        limit) would take longer at :data:`NOMINAL_RUN_STEPS_PER_S` per
        device; default ``sweep.max_hours`` or 24.
      force: plan anyway (a chunk of one run per device at least).
      return_q: also return the final Q tables.
      trace_episodes: episodes whose joint paths are recorded, for every
        config (those past a config's last episode are dropped); default
        each config's :func:`traces`.
      chunk_runs_of: ``{"<experiment>-<group>": chunk_runs}`` to reproduce
        a stored plan (resume).
      shard: ``(k, n)``: plan only shard k of n of every config's settings
        (:func:`shard_of`).
      progress: called with a line of text while a large sweep is planned
        (after a few seconds, then every few); default silent.

    Raises:
      PlanError: refused, with the estimate.
      config.ConfigError: a setting's values do not validate.
    """
    devices = jax.devices()
    n_dev = n_devices or len(devices)
    platform = devices[0].platform
    host_free = sharding.host_memory_bytes()
    experiments = []
    worst_steps = 0
    host_bytes = 0
    max_chunk_device = 0
    for cfg in cfgs:
        sweep = cfg.get("sweep") or {}
        report = checks.Reporter(progress, f"{cfg['experiment']['name']}: planning")
        overrides, configs = setting_configs(cfg, shard, report)
        if not overrides:
            raise PlanError(f"{cfg['experiment']['name']}: shard {shard[0]}/{shard[1]} holds none of its "
                            f"{grids.count(cfg)} settings; allowed: at most {grids.count(cfg)} shards")
        K = cfg["experiment"]["episodes"]
        tr = traces(cfg) if trace_episodes is None else tuple(t for t in trace_episodes if t < K)
        R = cfg["experiment"]["restarts"]
        by_key: dict[tuple, list[int]] = {}
        # A setting's static key depends only on the static keys it sets.
        static_swept = [k for k in grids.swept_keys(sweep) if C.field_of(k).static]
        key_of: dict = {}
        for i, (ov, c) in enumerate(zip(overrides, configs)):
            which = repr([ov.get(k) for k in static_swept])
            if which not in key_of:
                key_of[which] = C.static_key(c)
            by_key.setdefault(key_of[which], []).append(i)
        mem = memory_gb if memory_gb is not None else sweep.get("memory_gb")
        device_budget = mem * 2**30 if mem is not None else default_device_budget(devices[0], n_dev)[0]
        want = chunk_runs if chunk_runs is not None else sweep.get("chunk_runs", 0)
        groups = []
        for gi, idx in enumerate(by_key.values()):
            spec = C.train_spec(configs[idx[0]], trace_episodes=tr, return_q=return_q)
            params = _stack_params((C.params(configs[i], host=True) for i in idx), len(idx), report)
            cost = run_bytes(spec, params)
            runs = len(idx) * R
            stored = (chunk_runs_of or {}).get(f"{cfg['experiment']['name']}-{gi}")
            if stored:
                cr = stored
            elif want:
                # No more than the group needs (rounded up to whole devices).
                cr = max(2, min(int(want), -(-runs // n_dev) * n_dev))
            else:
                cr = _auto_chunk_runs(runs, cost["device"], device_budget, n_dev, platform, force)
            per_dev = -(-cr // n_dev)
            chunk_device = per_dev * cost["device"]
            if chunk_device > device_budget and not force:
                raise PlanError(
                    f"{cfg['experiment']['name']}: a chunk of {cr} runs needs about {gib(chunk_device)} "
                    f"per device ({gib(cost['device'])} per run: Q tables {gib(cost['q_tables'])}, "
                    f"logs {gib(cost['logs'])}, traces {gib(cost['traces'])}), more than the budget "
                    f"of {gib(device_budget)} (sweep.chunk_runs / sweep.memory_gb; --force runs anyway)")
            max_chunk_device = max(max_chunk_device, chunk_device)
            groups.append(Group(
                experiment=cfg["experiment"]["name"], index=gi, spec=spec, settings=idx, restarts=R,
                chunk_runs=cr, params=params,
                setting_ids=np.asarray([grids.setting_id(overrides[i]) for i in idx], np.uint32)))
            worst_steps += runs * spec.episodes * spec.env.max_steps
            host_bytes += runs * cost["output"]
        experiments.append(ExperimentPlan(
            cfg=cfg, overrides=overrides, configs=configs, groups=groups, trace_episodes=tr,
            return_q=return_q, hash=config_hash(cfg, tr, return_q), shard=shard))
    limit_h = max_hours
    if limit_h is None:
        limit_h = min((c.get("sweep") or {}).get("max_hours", DEFAULT_MAX_HOURS) for c in cfgs)
    worst_h = worst_steps / (NOMINAL_RUN_STEPS_PER_S * n_dev) / 3600
    runs_total = sum(g.runs for e in experiments for g in e.groups)
    if worst_h > limit_h and not force:
        raise PlanError(
            f"{runs_total} runs take at most {worst_steps:.3g} run-steps (every episode to the step "
            f"limit), about {worst_h:.3g} h at a nominal {NOMINAL_RUN_STEPS_PER_S:.0e} run-steps/s per "
            f"device on {n_dev} device(s); the limit is {limit_h:g} h (sweep.max_hours / --max-hours; "
            f"--force runs anyway)")
    # Results stay on the host until the final results.npz is written, and
    # compressing it needs about one more copy.
    if 2 * host_bytes > 0.5 * host_free and not force:
        raise PlanError(
            f"the results of {runs_total} runs take about {gib(host_bytes)} of host memory (twice that "
            f"while results.npz is written), more than half of the {gib(host_free)} free "
            f"(fewer settings or restarts, sweep.trace = false; --force runs anyway)")
    estimate = {"runs": runs_total, "worst_run_steps": int(worst_steps), "worst_hours": worst_h,
                "host_result_bytes": int(host_bytes), "chunk_device_bytes": int(max_chunk_device),
                "n_devices": n_dev, "platform": platform}
    return Plan(experiments=experiments, n_devices=n_dev, estimate=estimate)


# -- executing chunks ----------------------------------------------------------
