"""Runs a config's settings x restarts as batched compiled programs: plans
memory-sized chunks of the flat (setting x restart) batch, compiles one
program per static shape, runs the chunks sharded over the devices, and
collects per-episode arrays and statistics.

Three properties the rest of the package relies on:

- A run's key is ``fold_in(fold_in(key(seed), setting_id), restart)``
  (:func:`run_keys`) and its numbers depend only on its key and params, so
  they do not depend on the chunk it runs in, the chunk size, the device
  count, or which other settings share the sweep.
- Every chunk of a group has the same shape (the last one is padded with
  copies of a run, dropped afterwards), so a group compiles once.
- Chunks can be computed in any order and stored anywhere (a
  :class:`MemoryStore`, or a results folder's ``chunks/``); assembling them
  gives the same arrays whichever chunks were computed when.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import time
from typing import Callable

import numpy as np
import jax
import jax.numpy as jnp

from dmarl_jax import config as C, grid, metrics, sharding
from dmarl_jax.train import Params, TrainSpec, make_train_batch

#: Joint-path episodes recorded when an experiment traces: the last four
#: (four consecutive goals, as the paper's Figs. 8 and 10).
TRACE_LAST = 4
#: Runs per device in one chunk when memory allows more. On a CPU larger
#: batches stop paying off (bench/sweep_scale.py): the lockstep loop runs
#: as long as its slowest run, so a chunk's cost grows with its size while
#: the vectorisation gain has flattened out. Accelerators want wide batches.
CHUNK_RUNS_PER_DEVICE = {"cpu": 1024, "default": 4096}
# Vector lanes per device (train.make_train_batch(lanes=...)): on a CPU a
# chunk's runs share 64 lanes, a lane that finishes its run starts the next
# one, so fast runs do not leave lanes idle while the slowest finishes (one
# lane per run idled ~40% of the loop's slots; bench/throughput.py).
# Accelerators keep one lane per run.
LANES_PER_DEVICE = {"cpu": 64, "default": None}
#: Run-steps per second per device assumed when bounding a sweep's time
#: before it starts: a conservative figure for one CPU core on the planar
#: arm (bench/sweep_scale.py measures the real one).
NOMINAL_RUN_STEPS_PER_S = 5e5
DEFAULT_MAX_HOURS = 24.0
#: Device memory per run is estimated as this many copies of the loop's
#: carry (the while_loop's input and output buffers and the step's
#: temporaries) plus the outputs and inputs.
CARRY_COPIES = 3


@functools.lru_cache(maxsize=64)
def jitted_train_batch(spec: TrainSpec):
    """One jitted batch program per static spec, reused across calls."""
    return jax.jit(make_train_batch(spec))


_COMPILED: dict = {}
#: Number of XLA compilations of training programs in this process; tests
#: read it to prove that a grid compiles once.
COMPILE_COUNT = 0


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


def stack_params(param_list, restarts: int) -> Params:
    """Stacks S settings' Params and repeats each R times: leaves [S * R, ...]."""
    stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *param_list)
    return jax.tree.map(lambda x: jnp.repeat(x, restarts, axis=0), stacked)


# -- settings and plans --------------------------------------------------------

def setting_configs(cfg: dict) -> tuple[list[dict], list[dict]]:
    """(overrides, configs) of every setting of a config's sweep."""
    overrides = grid.expand(cfg)
    # All of a setting's values at once: a setting may change the robot and
    # its per-joint lists together.
    configs = [C.with_overrides(cfg, ov, source=f"sweep setting {i}") if ov else cfg
               for i, ov in enumerate(overrides)]
    return overrides, configs


def traces(cfg: dict) -> tuple[int, ...]:
    """The episodes whose joint paths an experiment records: the last
    :data:`TRACE_LAST` when ``sweep.trace`` says so, by default only for an
    experiment of one setting (a big sweep's traces would dwarf its logs)."""
    sweep = cfg.get("sweep") or {}
    on = sweep.get("trace", grid.count(cfg) == 1)
    K = cfg["experiment"]["episodes"]
    return tuple(range(max(0, K - TRACE_LAST), K)) if on else ()


def config_hash(cfg: dict, trace_episodes=(), return_q=False) -> str:
    """sha256 of everything that fixes an experiment's numbers: the config
    with every value explicit, minus the engine options that change none
    (grid.ENGINE_KEYS), and what is recorded."""
    c = dict(cfg)
    if "sweep" in c:
        c["sweep"] = {k: v for k, v in c["sweep"].items() if k not in grid.ENGINE_KEYS}
    text = C.dumps(c) + json.dumps({"trace": list(trace_episodes), "return_q": bool(return_q)})
    return hashlib.sha256(text.encode()).hexdigest()


#: Modules whose code decides a run's numbers or its statistics.
NUMERIC_MODULES = ("agents", "config", "env", "grid", "kinematics", "metrics", "observations", "random",
                   "rewards", "robots", "runner", "schedules", "sharding", "train")


def code_fingerprint() -> str:
    """sha256 of the sources of :data:`NUMERIC_MODULES` and the versions of
    jax, jaxlib and numpy: a resumed sweep whose code changed would mix
    chunks of two programs."""
    import importlib.util  # noqa: PLC0415

    import jaxlib  # noqa: PLC0415

    h = hashlib.sha256(f"{jax.__version__} {jaxlib.__version__} {np.__version__}".encode())
    for name in NUMERIC_MODULES:
        spec = importlib.util.find_spec(f"dmarl_jax.{name}")
        if spec is not None and spec.origin:
            with open(spec.origin, "rb") as f:
                h.update(name.encode() + b"\0" + f.read())
    return h.hexdigest()[:16]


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
    from dmarl_jax.train import make_init  # noqa: PLC0415

    pair = jax.tree.map(lambda x: jax.ShapeDtypeStruct((2,) + np.shape(x)[1:], np.asarray(x).dtype),
                        params)
    cache_key = (spec, str(jax.tree.map(lambda a: (a.shape, str(a.dtype)), pair)))
    if cache_key in _RUN_BYTES:
        return _RUN_BYTES[cache_key]
    J, K = spec.env.n_joints, spec.episodes
    # The learner's tables (per-joint or centralized); lenient runs carry a
    # temperature table of the same shape, which never leaves the device.
    q_b = int(np.prod(spec.table_shape)) * 4
    temp_b = q_b if spec.learner == "lenient" else 0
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
    """One config's settings, their groups, and what is recorded."""

    cfg: dict
    overrides: list
    configs: list
    groups: list[Group]
    trace_episodes: tuple
    return_q: bool
    hash: str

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
            f"one run needs about {_gib(per_run)} of device memory, more than the budget of "
            f"{_gib(device_budget)} per device (sweep.memory_gb / --memory-gb; --force runs anyway)")
    per_dev = max(1, min(cap, fit))
    need_per_dev = -(-runs // n_dev)
    per_dev = min(per_dev, need_per_dev)
    # Spread the runs evenly over the chunks so that the last one is not
    # mostly padding.
    n_chunks = -(-need_per_dev // per_dev)
    per_dev = -(-need_per_dev // n_chunks)
    return max(2, per_dev * n_dev)


def _gib(b) -> str:
    return f"{b / 2**30:.3g} GiB" if b >= 2**27 else f"{b / 2**20:.3g} MiB"


def plan(cfgs: list[dict], *, n_devices: int | None = None, chunk_runs: int | None = None,
         memory_gb: float | None = None, max_hours: float | None = None, force: bool = False,
         return_q: bool = False, trace_episodes: tuple | None = None,
         chunk_runs_of: dict | None = None) -> Plan:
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
        overrides, configs = setting_configs(cfg)
        K = cfg["experiment"]["episodes"]
        tr = traces(cfg) if trace_episodes is None else tuple(t for t in trace_episodes if t < K)
        R = cfg["experiment"]["restarts"]
        by_key: dict[tuple, list[int]] = {}
        for i, c in enumerate(configs):
            by_key.setdefault(C.static_key(c), []).append(i)
        mem = memory_gb if memory_gb is not None else sweep.get("memory_gb")
        if mem is not None:
            device_budget = mem * 2**30
        else:
            acc = sharding.device_memory_bytes(devices[0])
            device_budget = 0.6 * acc if acc else 0.25 * host_free / n_dev
        want = chunk_runs if chunk_runs is not None else sweep.get("chunk_runs", 0)
        groups = []
        for gi, idx in enumerate(by_key.values()):
            spec = C.train_spec(configs[idx[0]], trace_episodes=tr, return_q=return_q)
            plist = [jax.tree.map(np.asarray, C.params(configs[i])) for i in idx]
            params = jax.tree.map(lambda *xs: np.stack(xs), *plist)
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
                    f"{cfg['experiment']['name']}: a chunk of {cr} runs needs about {_gib(chunk_device)} "
                    f"per device ({_gib(cost['device'])} per run: Q tables {_gib(cost['q_tables'])}, "
                    f"logs {_gib(cost['logs'])}, traces {_gib(cost['traces'])}), more than the budget "
                    f"of {_gib(device_budget)} (sweep.chunk_runs / sweep.memory_gb; --force runs anyway)")
            max_chunk_device = max(max_chunk_device, chunk_device)
            groups.append(Group(
                experiment=cfg["experiment"]["name"], index=gi, spec=spec, settings=idx, restarts=R,
                chunk_runs=cr, params=params,
                setting_ids=np.asarray([grid.setting_id(overrides[i]) for i in idx], np.uint32)))
            worst_steps += runs * spec.episodes * spec.env.max_steps
            host_bytes += runs * cost["output"]
        experiments.append(ExperimentPlan(
            cfg=cfg, overrides=overrides, configs=configs, groups=groups, trace_episodes=tr,
            return_q=return_q, hash=config_hash(cfg, tr, return_q)))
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
            f"the results of {runs_total} runs take about {_gib(host_bytes)} of host memory (twice that "
            f"while results.npz is written), more than half of the {_gib(host_free)} free "
            f"(fewer settings or restarts, sweep.trace = false; --force runs anyway)")
    estimate = {"runs": runs_total, "worst_run_steps": int(worst_steps), "worst_hours": worst_h,
                "host_result_bytes": int(host_bytes), "chunk_device_bytes": int(max_chunk_device),
                "n_devices": n_dev, "platform": platform}
    return Plan(experiments=experiments, n_devices=n_dev, estimate=estimate)


# -- executing chunks ----------------------------------------------------------

class MemoryStore:
    """Chunk results kept in a dict (no folder)."""

    def __init__(self):
        self._d: dict = {}

    def load(self, name: str, plan_id: str, runs: int):
        return self._d.get(name)

    def save(self, name: str, plan_id: str, arrays: dict):
        self._d[name] = arrays


def _program(spec: TrainSpec, mesh):
    """The jitted chunk program: raw key data and params [B, ...] ->
    TrainResult [B, ...], sharded over ``mesh`` on the batch axis."""
    platform = mesh.devices.flat[0].platform
    batch = make_train_batch(spec, lanes=LANES_PER_DEVICE.get(platform, LANES_PER_DEVICE["default"]))

    def program(key_data, params):
        return batch(jax.random.wrap_key_data(key_data), params)

    return jax.jit(sharding.shard_batch_fn(program, mesh))


def compile_group(group: Group, mesh, exec_runs: int):
    """(executable, compile seconds) of a group's chunk program for a padded
    chunk of ``exec_runs`` runs; cached, so a grid of any size compiles once
    per static shape, device set and chunk size."""
    global COMPILE_COUNT
    from jax.sharding import NamedSharding, PartitionSpec as P  # noqa: PLC0415

    sh = NamedSharding(mesh, P(sharding.AXIS))
    kd = jax.random.key_data(jax.random.key(0))
    key_aval = jax.ShapeDtypeStruct((exec_runs,) + kd.shape, kd.dtype, sharding=sh)
    params_aval = jax.tree.map(lambda x: jax.ShapeDtypeStruct((exec_runs,) + x.shape[1:], x.dtype,
                                                              sharding=sh), group.params)
    cache_key = ("sharded", group.spec, exec_runs, tuple(d.id for d in mesh.devices.flat),
                 str(jax.tree.map(lambda a: (a.shape, str(a.dtype)), params_aval)))
    if cache_key in _COMPILED:
        return _COMPILED[cache_key], 0.0
    t0 = time.perf_counter()
    exe = _program(group.spec, mesh).lower(key_aval, params_aval).compile()
    COMPILE_COUNT += 1
    _COMPILED[cache_key] = exe
    return exe, time.perf_counter() - t0


def _compiled_bytes(exe, runs: int) -> float | None:
    """Device bytes per run of a compiled chunk, from XLA's own memory
    analysis (temporaries, arguments, outputs), where the backend gives one."""
    try:
        ma = exe.memory_analysis()
        total = ma.temp_size_in_bytes + ma.argument_size_in_bytes + ma.output_size_in_bytes
    except Exception:  # noqa: BLE001 - not every backend implements it
        return None
    return total / runs


def _exec_runs(group: Group, n_dev: int) -> int:
    """A chunk's size on the devices: chunk_runs rounded up to a multiple of
    the device count."""
    return -(-group.chunk_runs // n_dev) * n_dev


def run_chunk(group: Group, c: int, exe, mesh, base_key) -> tuple[dict, float]:
    """Runs chunk ``c`` of ``group``; returns (name -> numpy [runs, ...], seconds)."""
    start, stop = group.chunk_bounds(c)
    B = _exec_runs(group, mesh.size)
    flat = np.arange(start, stop)
    flat = np.concatenate([flat, np.full(B - flat.size, flat[-1])])  # pad with copies
    s_local = flat // group.restarts
    rid = (flat % group.restarts).astype(np.uint32)
    key_data = np.asarray(_key_data(base_key, group.setting_ids[s_local], rid))
    params = jax.tree.map(lambda x: x[s_local], group.params)
    t0 = time.perf_counter()
    out = exe(*sharding.put_batch((key_data, params), mesh))
    host = sharding.to_host(out._asdict())
    seconds = time.perf_counter() - t0
    return {k: v[:stop - start] for k, v in host.items()}, seconds


@dataclasses.dataclass
class ExperimentResult:
    """Results of one config: S settings x R restarts x K episodes.

    Attributes:
      cfg: the validated config.
      overrides: S dicts of the swept values of each setting.
      arrays: name -> [S, R, ...] numpy arrays (steps, success, returns,
        final_distance, start_distance, total_steps, trace_q, trace_goal,
        and q_tables when requested).
      compile_s, run_s: seconds spent compiling and running (run_s sums the
        chunks, including those of earlier sessions of a resumed sweep).
      run_steps: total environment steps over all runs.
    """

    cfg: dict
    overrides: list
    arrays: dict
    compile_s: float
    run_s: float
    run_steps: int
    _stats: dict = dataclasses.field(default_factory=dict, repr=False, compare=False)

    def summary(self, definition: str | None = None) -> list[dict]:
        """One statistics dict (metrics.summarize) per setting (memoised)."""
        definition = definition or self.cfg["metrics"]["definition"]
        if definition not in self._stats:
            self._stats[definition] = [
                metrics.summarize(self.arrays["success"][i], self.arrays["steps"][i], definition)
                for i in range(len(self.overrides))]
        return self._stats[definition]


def _missing(p: Plan, store, plan_id: str) -> list[tuple]:
    """(experiment, group, chunk) of every chunk ``store`` lacks. On several
    hosts process 0's view is broadcast, so that every process runs the same
    sequence of sharded calls."""
    every = [(e, g, c) for e in p.experiments for g in e.groups for c in range(g.n_chunks)]
    missing = np.asarray([store.load(g.chunk_name(c), plan_id, g.chunk_bounds(c)[1] - g.chunk_bounds(c)[0])
                          is None for e, g, c in every], bool)
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils  # noqa: PLC0415

        missing = np.asarray(multihost_utils.broadcast_one_to_all(missing), bool)
    return [t for t, m in zip(every, missing) if m]


def execute(p: Plan, store=None, progress: Callable | None = None, log: Callable = lambda *a: None,
            writer: bool = True):
    """Computes every chunk of ``p`` that ``store`` lacks, then assembles.

    Args:
      p: the plan.
      store: where chunks are kept (default: a new :class:`MemoryStore`).
      progress: ``progress(total) -> bar`` with ``update(n)`` and ``close()``
        (e.g. a tqdm factory); None for no bar.
      log: a print-like function for status lines.
      writer: this process saves chunks and assembles (process 0 of a
        multi-host run); the others only take part in the sharded calls.

    Returns:
      (list of :class:`ExperimentResult` (empty unless ``writer``), info
      dict with ``compile_s``, ``run_s``, ``chunks_run`` of this call).
    """
    store = store if store is not None else MemoryStore()
    mesh = sharding.batch_mesh(p.n_devices)
    plan_id = p.id
    todo = _missing(p, store, plan_id)
    compile_s: dict = {}
    memory: dict = {}
    exes = {}
    # Compile before the first chunk runs, so that the progress bar's ETA
    # measures running only.
    pending = {id(g): g for _, g, _ in todo}
    for g, group in pending.items():
        log(f"[{group.experiment}] compiling group {group.index} ({len(group.settings)} setting(s), "
            f"{group.n_chunks} chunk(s) of {group.chunk_runs} runs on {mesh.size} device(s))")
        B = _exec_runs(group, mesh.size)
        exe, s = compile_group(group, mesh, B)
        exes[g] = exe
        compile_s[group.experiment] = compile_s.get(group.experiment, 0.0) + s
        memory[f"{group.experiment}-{group.index}"] = {
            "estimated_bytes_per_run": run_bytes(group.spec, group.params)["device"],
            "compiled_bytes_per_run": _compiled_bytes(exe, B)}
    bar = progress(len(todo)) if progress and todo else None
    run_s = 0.0
    runs_done = 0
    base_keys = {}
    try:
        for e, g, c in todo:
            if e.name not in base_keys:
                base_keys[e.name] = jax.random.key(e.cfg["experiment"]["seed"])
            arrays, s = run_chunk(g, c, exes[id(g)], mesh, base_keys[e.name])
            arrays["_run_s"] = np.float64(s)
            if writer:
                store.save(g.chunk_name(c), plan_id, arrays)
            run_s += s
            runs_done += arrays["steps"].shape[0]
            if bar is not None:
                bar.update(1)
                if hasattr(bar, "set_postfix_str"):
                    bar.set_postfix_str(f"{runs_done / max(run_s, 1e-9):.0f} runs/s", refresh=False)
    finally:
        if bar is not None:
            bar.close()
    info = {"compile_s": sum(compile_s.values()), "run_s": run_s, "chunks_run": len(todo),
            "chunks": p.n_chunks, "memory": memory}
    if not writer:
        return [], info
    return [assemble(e, store, plan_id, compile_s.get(e.name, 0.0)) for e in p.experiments], info


def assemble(e: ExperimentPlan, store, plan_id: str, compile_s: float = 0.0) -> ExperimentResult:
    """An experiment's [S, R, ...] arrays from its stored chunks."""
    S, R = len(e.configs), e.cfg["experiment"]["restarts"]
    per_setting: list[dict | None] = [None] * S
    run_s = 0.0
    for g in e.groups:
        parts = []
        for c in range(g.n_chunks):
            a, b = g.chunk_bounds(c)
            chunk = store.load(g.chunk_name(c), plan_id, b - a)
            if chunk is None:
                raise RuntimeError(f"chunk {g.chunk_name(c)} is missing")
            run_s += float(chunk.get("_run_s", 0.0))
            parts.append(chunk)
        keys = [k for k in parts[0] if not k.startswith("_")]
        flat = {k: np.concatenate([p[k] for p in parts]) for k in keys}
        for j, i in enumerate(g.settings):
            per_setting[i] = {k: v[j * R:(j + 1) * R] for k, v in flat.items()}
    arrays = {}
    for k in per_setting[0]:
        # Groups of other static shapes (e.g. other bins) may have other
        # trailing shapes; only arrays of one shape stack across settings.
        shapes = {v[k].shape for v in per_setting}
        if len(shapes) == 1:
            arrays[k] = np.stack([v[k] for v in per_setting])
    if not e.return_q:
        arrays.pop("q_tables", None)
    if not e.trace_episodes:
        arrays.pop("trace_q", None)
        arrays.pop("trace_goal", None)
    run_steps = int(arrays["total_steps"].sum())
    return ExperimentResult(cfg=e.cfg, overrides=e.overrides, arrays=arrays, compile_s=compile_s,
                            run_s=run_s, run_steps=run_steps)


def run_experiment(cfg: dict, trace_episodes=None, return_q: bool = False, **plan_kwargs) -> ExperimentResult:
    """Runs every setting of ``cfg`` with its restarts, in memory.

    Settings that share their static structure run as one compiled program
    (one compile per group); results come back in the settings' order.

    Args:
      cfg: a validated config.
      trace_episodes: episodes whose joint paths are recorded; default
        :func:`traces`.
      return_q: also return the final Q tables.
      plan_kwargs: passed to :func:`plan` (n_devices, chunk_runs, ...).
    """
    p = plan([cfg], return_q=return_q, trace_episodes=trace_episodes, **plan_kwargs)
    results, _ = execute(p)
    return results[0]
