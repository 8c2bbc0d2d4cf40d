"""Executes a plan: compiles each group's chunk program once, runs the
chunks sharded over the devices (skipping those a store already holds),
stores each chunk as it finishes, and assembles each experiment's
[settings, restarts, ...] arrays. Chunks can be computed in any order and
stored anywhere (a :class:`MemoryStore`, or a results folder's
``chunks/``); assembling them gives the same arrays whichever chunks were
computed when.
"""

from __future__ import annotations

import dataclasses
import hashlib
import sys
import time
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np

from dmarl_jax.engine import sharding
from dmarl_jax.engine.budget import run_bytes
from dmarl_jax.engine.plan import ExperimentPlan, Group, Plan, _key_data, plan
from dmarl_jax.train.lanes import make_train_batch
from dmarl_jax.train.spec import TrainSpec

_COMPILED: dict = {}
#: Number of XLA compilations of training programs in this process; tests
#: read it to prove that a grid compiles once.
COMPILE_COUNT = 0

#: The layers whose code decides a run's numbers: a resumed sweep refuses
#: chunks computed by other code (:func:`code_fingerprint`).
NUMERIC_PACKAGES = ("core", "agents", "train", "config", "engine")


def code_fingerprint() -> str:
    """sha256 of the sources of every module of :data:`NUMERIC_PACKAGES`
    and the versions of jax, jaxlib and numpy: a resumed sweep whose code
    changed would mix chunks of two programs."""
    import jaxlib  # noqa: PLC0415

    h = hashlib.sha256(f"{jax.__version__} {jaxlib.__version__} {np.__version__}".encode())
    root = Path(__file__).resolve().parents[1]  # the dmarl_jax package folder
    for package in NUMERIC_PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes())
    return h.hexdigest()[:16]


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
    TrainResult [B, ...], sharded over ``mesh`` on the batch axis (each
    device's lanes as :func:`dmarl_jax.train.lanes.auto_lanes` picks them
    for its share of the chunk)."""
    batch = make_train_batch(spec)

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
    params_aval = jax.tree.map(
        lambda x: jax.ShapeDtypeStruct((exec_runs,) + x.shape[1:], x.dtype, sharding=sh), group.params
    )
    cache_key = (
        "sharded",
        group.spec,
        exec_runs,
        tuple(d.id for d in mesh.devices.flat),
        str(jax.tree.map(lambda a: (a.shape, str(a.dtype)), params_aval)),
    )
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
    return {k: v[: stop - start] for k, v in host.items()}, seconds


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
      cache: statistics computed from the arrays, memoised by whoever
        computes them (:func:`dmarl_jax.report.tables.summaries`).
    """

    cfg: dict
    overrides: list
    arrays: dict
    compile_s: float
    run_s: float
    run_steps: int
    cache: dict = dataclasses.field(default_factory=dict, repr=False, compare=False)


def _missing(p: Plan, store, plan_id: str) -> list[tuple]:
    """(experiment, group, chunk) of every chunk ``store`` lacks. On several
    hosts process 0's view is broadcast, so that every process runs the same
    sequence of sharded calls."""
    every = [(e, g, c) for e in p.experiments for g in e.groups for c in range(g.n_chunks)]
    missing = np.asarray(
        [
            store.load(g.chunk_name(c), plan_id, g.chunk_bounds(c)[1] - g.chunk_bounds(c)[0]) is None
            for e, g, c in every
        ],
        bool,
    )
    if jax.process_count() > 1:
        from jax.experimental import multihost_utils  # noqa: PLC0415

        missing = np.asarray(multihost_utils.broadcast_one_to_all(missing), bool)
    return [t for t, m in zip(every, missing) if m]


def progress_bar(total: int):
    """A bar on stderr for ``total`` chunks (tqdm): the command line's
    ``progress`` for :func:`execute`."""
    from tqdm import tqdm  # noqa: PLC0415

    return tqdm(total=total, unit="chunk", desc="sweep", file=sys.stderr, dynamic_ncols=True, smoothing=0.1)


def execute(
    p: Plan,
    store=None,
    progress: Callable | None = None,
    log: Callable = lambda *a: None,
    writer: bool = True,
    stop: Callable[[], bool] = lambda: False,
):
    """Computes every chunk of ``p`` that ``store`` lacks, then assembles.

    Args:
      p: the plan.
      store: where chunks are kept (default: a new :class:`MemoryStore`).
      progress: ``progress(total) -> bar`` with ``update(n)`` and ``close()``
        (e.g. a tqdm factory); None for no bar.
      log: a print-like function for status lines.
      writer: this process saves chunks and assembles (process 0 of a
        multi-host run); the others only take part in the sharded calls.
      stop: asked before each chunk; True raises KeyboardInterrupt (an
        interrupt that a library swallowed, say in a callback, still stops).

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
        log(
            f"[{group.experiment}] compiling group {group.index} ({len(group.settings)} setting(s), "
            f"{group.n_chunks} chunk(s) of {group.chunk_runs} runs on {mesh.size} device(s))"
        )
        B = _exec_runs(group, mesh.size)
        exe, s = compile_group(group, mesh, B)
        exes[g] = exe
        compile_s[group.experiment] = compile_s.get(group.experiment, 0.0) + s
        memory[f"{group.experiment}-{group.index}"] = {
            "estimated_bytes_per_run": run_bytes(group.spec, group.params)["device"],
            "compiled_bytes_per_run": _compiled_bytes(exe, B),
        }
    bar = progress(len(todo)) if progress and todo else None
    run_s = 0.0
    runs_done = 0
    base_keys = {}
    try:
        for e, g, c in todo:
            if stop():
                raise KeyboardInterrupt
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
    info = {
        "compile_s": sum(compile_s.values()),
        "run_s": run_s,
        "chunks_run": len(todo),
        "chunks": p.n_chunks,
        "memory": memory,
    }
    if not writer:
        return [], info
    return [assemble(e, store, plan_id, compile_s.get(e.name, 0.0)) for e in p.experiments], info


def assemble(e: ExperimentPlan, store, plan_id: str, compile_s: float = 0.0) -> ExperimentResult:
    """An experiment's [S, R, ...] arrays from its stored chunks."""
    S, R = len(e.configs), e.cfg["experiment"]["restarts"]
    per_setting: dict[int, dict] = {}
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
            per_setting[i] = {k: v[j * R : (j + 1) * R] for k, v in flat.items()}
    rows = [per_setting[i] for i in range(S)]  # every setting is in one group
    arrays = {}
    for k in rows[0]:
        # Groups of other static shapes (e.g. other bins) may have other
        # trailing shapes; only arrays of one shape stack across settings.
        shapes = {v[k].shape for v in rows}
        if len(shapes) == 1:
            arrays[k] = np.stack([v[k] for v in rows])
    if not e.return_q:
        arrays.pop("q_tables", None)
    if not e.trace_episodes:
        arrays.pop("trace_q", None)
        arrays.pop("trace_goal", None)
    run_steps = int(arrays["total_steps"].sum())
    return ExperimentResult(
        cfg=e.cfg, overrides=e.overrides, arrays=arrays, compile_s=compile_s, run_s=run_s, run_steps=run_steps
    )


def run_experiment(cfg: dict, trace_episodes=None, return_q: bool = False, **plan_kwargs) -> ExperimentResult:
    """Runs every setting of ``cfg`` with its restarts, in memory.

    Settings that share their static structure run as one compiled program
    (one compile per group); results come back in the settings' order.

    Args:
      cfg: a validated config.
      trace_episodes: episodes whose joint paths are recorded; default
        :func:`~dmarl_jax.engine.settings.traces`.
      return_q: also return the final Q tables.
      plan_kwargs: passed to :func:`plan` (n_devices, chunk_runs, ...).
    """
    p = plan([cfg], return_q=return_q, trace_episodes=trace_episodes, **plan_kwargs)
    results, _ = execute(p)
    return results[0]
