"""What a sweep would cost, known before it runs: a run's device and host
bytes (from shapes only), the device memory a chunk may use, the chunk
size that fits it, and the limits a plan must pass (a chunk's memory, the
worst-case time, the results' host memory), each refused with a
:class:`PlanError` that gives the estimate.
"""

from __future__ import annotations

import math

import jax
import numpy as np

from dmarl_jax.config import grids
from dmarl_jax.engine import sharding
from dmarl_jax.train.run import make_init
from dmarl_jax.train.spec import Params, TrainSpec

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


class PlanError(ValueError):
    """A sweep is refused before any work: it does not fit the memory
    budget or would take too long. One line, with the estimate."""


def gib(b) -> str:
    """A byte count for a message: MiB below 128 MiB, else GiB."""
    return f"{b / 2**30:.3g} GiB" if b >= 2**27 else f"{b / 2**20:.3g} MiB"


# -- a run's bytes ---------------------------------------------------------------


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
    pair = jax.tree.map(lambda x: jax.ShapeDtypeStruct((2,) + np.shape(x)[1:], np.asarray(x).dtype), params)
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


# -- the device budget and chunk sizes -----------------------------------------------


def default_device_budget(device, n_devices: int = 1) -> tuple[float, str]:
    """Bytes a chunk may use per device when no budget is given, and what
    they are: 60% of an accelerator's memory; on a CPU a quarter of the free
    host memory, shared among the ``n_devices`` virtual devices."""
    acc = sharding.device_memory_bytes(device)
    if acc:
        return 0.6 * acc, "60% of the accelerator's memory"
    share = "" if n_devices == 1 else f", shared by {n_devices} devices"
    return 0.25 * sharding.host_memory_bytes() / n_devices, f"a quarter of the free host memory{share}"


def device_budget(memory_gb: float | None, device, n_devices: int) -> float:
    """Bytes a chunk may use per device: ``memory_gb`` GiB, or by default
    :func:`default_device_budget`'s."""
    return memory_gb * 2**30 if memory_gb is not None else default_device_budget(device, n_devices)[0]


def chunk_runs(
    runs: int,
    per_run: int,
    budget_bytes: float,
    n_dev: int,
    platform: str,
    want: int | None = None,
    stored: int | None = None,
    force: bool = False,
) -> int:
    """Runs per chunk of a group of ``runs`` runs of ``per_run`` device
    bytes each: a stored plan's ``stored``; else ``want`` (no more than the
    group needs, rounded up to whole devices); else, when ``want`` is 0 or
    None, the most that fit ``budget_bytes`` per device, capped by
    :data:`CHUNK_RUNS_PER_DEVICE` and spread evenly over the chunks.

    Raises:
      PlanError: not one run fits the budget (unless ``force``).
    """
    if stored:
        return stored
    if want:
        return max(2, min(int(want), -(-runs // n_dev) * n_dev))
    cap = CHUNK_RUNS_PER_DEVICE.get(platform, CHUNK_RUNS_PER_DEVICE["default"])
    fit = int(budget_bytes // max(per_run, 1))
    if fit < 1 and not force:
        raise PlanError(
            f"one run needs about {gib(per_run)} of device memory, more than the budget of "
            f"{gib(budget_bytes)} per device (sweep.memory_gb / --memory-gb; --force runs anyway)"
        )
    per_dev = max(1, min(cap, fit))
    need_per_dev = -(-runs // n_dev)
    per_dev = min(per_dev, need_per_dev)
    # Spread the runs evenly over the chunks so that the last one is not
    # mostly padding.
    n_chunks = -(-need_per_dev // per_dev)
    per_dev = -(-need_per_dev // n_chunks)
    return max(2, per_dev * n_dev)


# -- the limits ---------------------------------------------------------------------


def check_chunk(name: str, chunk_runs: int, cost: dict, budget_bytes: float, n_dev: int, force: bool = False) -> int:
    """Device bytes a chunk of ``chunk_runs`` runs of ``cost``
    (:func:`run_bytes`) needs per device.

    Raises:
      PlanError: more than ``budget_bytes`` (unless ``force``).
    """
    chunk_device = -(-chunk_runs // n_dev) * cost["device"]
    if chunk_device > budget_bytes and not force:
        raise PlanError(
            f"{name}: a chunk of {chunk_runs} runs needs about {gib(chunk_device)} "
            f"per device ({gib(cost['device'])} per run: Q tables {gib(cost['q_tables'])}, "
            f"logs {gib(cost['logs'])}, traces {gib(cost['traces'])}), more than the budget "
            f"of {gib(budget_bytes)} (sweep.chunk_runs / sweep.memory_gb; --force runs anyway)"
        )
    return chunk_device


def check_time(runs: int, worst_steps: int, n_dev: int, limit_h: float, force: bool = False) -> float:
    """The worst-case hours of ``runs`` runs that take at most
    ``worst_steps`` run-steps together, at :data:`NOMINAL_RUN_STEPS_PER_S`
    per device.

    Raises:
      PlanError: longer than ``limit_h`` (unless ``force``).
    """
    worst_h = worst_steps / (NOMINAL_RUN_STEPS_PER_S * n_dev) / 3600
    if worst_h > limit_h and not force:
        raise PlanError(
            f"{runs} runs take at most {worst_steps:.3g} run-steps (every episode to the step "
            f"limit), about {worst_h:.3g} h at a nominal {NOMINAL_RUN_STEPS_PER_S:.0e} run-steps/s per "
            f"device on {n_dev} device(s); the limit is {limit_h:g} h (sweep.max_hours / --max-hours; "
            f"--force runs anyway)"
        )
    return worst_h


def worst_run_steps(cfg: dict, shard: tuple | None = None) -> tuple[int, int]:
    """(runs, worst-case run-steps) of a config's sweep, or of shard ``(k,
    n)`` of it (every n-th setting from the k-th), from the sweep's values
    alone, before any setting's config is built: of the keys a run's steps
    depend on, only ``env.max_steps`` can vary between settings
    ([experiment] keys are never swept)."""
    R, K = cfg["experiment"]["restarts"], cfg["experiment"]["episodes"]
    n = grids.count(cfg)
    index = np.arange(n) if shard is None else np.arange(shard[0], n, shard[1])
    sweep = cfg.get("sweep") or {}
    key, T = "env.max_steps", cfg["env"]["max_steps"]
    if sweep.get("mode") == "grid" and key in sweep["grid"]:
        keys, axes = list(sweep["grid"]), list(sweep["grid"].values())
        j = keys.index(key)  # grids.expand's order: the last key varies fastest
        stride = math.prod(len(v) for v in axes[j + 1 :])
        steps = int(np.asarray(axes[j], np.int64)[(index // stride) % len(axes[j])].sum())
    elif sweep.get("mode") == "settings":
        steps = int(np.asarray([s.get(key, T) for s in sweep["settings"]], np.int64)[index].sum())
    else:
        steps = len(index) * T
    return len(index) * R, R * K * steps


def check_host(runs: int, host_bytes: int, host_free: float, force: bool = False) -> None:
    """Refuses results of ``host_bytes`` that would not fit the host.

    Results stay on the host until the final results.npz is written, and
    compressing it needs about one more copy.

    Raises:
      PlanError: twice ``host_bytes`` is more than half of ``host_free``
        (unless ``force``).
    """
    if 2 * host_bytes > 0.5 * host_free and not force:
        raise PlanError(
            f"the results of {runs} runs take about {gib(host_bytes)} of host memory (twice that "
            f"while results.npz is written), more than half of the {gib(host_free)} free "
            f"(fewer settings or restarts, sweep.trace = false; --force runs anyway)"
        )
