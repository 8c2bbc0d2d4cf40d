"""The batch axis of a sweep over devices: a one-axis Mesh, inputs placed
with NamedSharding, and the batched training program run per device under
``shard_map``.

Each device runs its own ``while_loop`` over its slice of the batch, so a
device stops as soon as its own runs are done and the loop needs no
cross-device reduction per step; a run's numbers depend only on its key and
params (train.make_train_batch), so they do not depend on how the batch is
split. The same code serves one CPU, virtual CPU devices, a multi-GPU node
and, after :func:`initialize_distributed`, a multi-host TPU slice or GPU
cluster.
"""

from __future__ import annotations

import os
import re

import numpy as np

AXIS = "batch"

_FORCE_FLAG = re.compile(r"--xla_force_host_platform_device_count=(\d+)")


def forced_cpu_devices() -> int | None:
    """The virtual CPU device count forced through XLA_FLAGS, if any."""
    m = _FORCE_FLAG.search(os.environ.get("XLA_FLAGS", ""))
    return int(m.group(1)) if m else None


def configure_cpu_devices(n: int) -> bool:
    """Asks for ``n`` virtual CPU devices, before JAX starts its backends.

    A no-op (returning False) when XLA_FLAGS already forces a count (the
    user's choice wins), when JAX_PLATFORMS names no CPU platform, or when
    the backends have already started (then the count can no longer change).
    Accelerators are unaffected: jax.devices() still lists GPUs or TPUs first.
    """
    import jax  # noqa: PLC0415
    from jax._src import xla_bridge  # noqa: PLC0415  (only to ask "started yet?")

    platforms = os.environ.get("JAX_PLATFORMS", "")
    if forced_cpu_devices() is not None or n < 1:
        return False
    if platforms and "cpu" not in platforms.split(","):
        return False
    started = getattr(xla_bridge, "backends_are_initialized", None)
    if started is None or started():
        return False
    jax.config.update("jax_num_cpu_devices", int(n))
    return True


class DistributedError(ValueError):
    """A multi-process start cannot go ahead (one line: what is missing or
    inconsistent)."""


#: The environment variables a plain-hosts start reads where a flag is not given.
DISTRIBUTED_ENV = {
    "coordinator": "JAX_COORDINATOR_ADDRESS",
    "num_processes": "JAX_NUM_PROCESSES",
    "process_id": "JAX_PROCESS_ID",
}
#: Seconds after which a process that sends no heartbeat is taken as dead and
#: the run stops (jax.distributed.initialize's heartbeat_timeout_seconds),
#: and for which the first connection to the coordinator is retried.
DEFAULT_TIMEOUT_S = 60


def distributed_settings(coordinator=None, num_processes=None, process_id=None, environ=None) -> dict:
    """The arguments of :func:`jax.distributed.initialize`: each of the
    three from its flag, else from its environment variable
    (:data:`DISTRIBUTED_ENV`); none at all leaves them to JAX's own cluster
    detection (SLURM, Open MPI, Cloud TPU).

    Raises:
      DistributedError: some but not all three given, or a value that is
        not ``HOST:PORT`` / an integer / a process id below the count.
    """
    environ = os.environ if environ is None else environ
    given = {"coordinator": coordinator, "num_processes": num_processes, "process_id": process_id}
    got = {k: (v if v is not None else environ.get(DISTRIBUTED_ENV[k])) for k, v in given.items()}
    got = {k: v for k, v in got.items() if v not in (None, "")}
    if not got:
        return {}
    missing = [k for k in DISTRIBUTED_ENV if k not in got]
    if missing:
        names = ", ".join(f"--{k.replace('_', '-')} (or {DISTRIBUTED_ENV[k]})" for k in missing)
        raise DistributedError(
            f"--distributed: {names} missing; give all three of --coordinator HOST:PORT, "
            f"--num-processes N and --process-id I (or their variables), or none to let JAX "
            f"detect the cluster"
        )
    host, _, port = str(got["coordinator"]).rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise DistributedError(f"--distributed: the coordinator must be HOST:PORT, got {got['coordinator']!r}")
    try:
        n, i = int(got["num_processes"]), int(got["process_id"])
    except (TypeError, ValueError):
        raise DistributedError(
            f"--distributed: the process count and id must be integers, got "
            f"{got['num_processes']!r} and {got['process_id']!r}"
        ) from None
    if n < 1 or not 0 <= i < n:
        raise DistributedError(f"--distributed: process id {i} is not one of the {n} processes (0 to {n - 1})")
    return {"coordinator_address": f"{host}:{port}", "num_processes": n, "process_id": i}


def initialize_distributed(settings: dict, timeout_s: int = DEFAULT_TIMEOUT_S) -> None:
    """Starts a multi-process run with ``jax.distributed.initialize`` (its
    arguments from :func:`distributed_settings`; empty: JAX detects the
    cluster); afterwards jax.devices() lists every process's devices and
    the mesh spans them all. CPU collectives go through gloo, so that
    cross-process gathers work on CPU backends. A process that stops
    sending heartbeats for ``timeout_s`` seconds is taken as dead, and the
    others stop with an error instead of waiting for it.

    Raises:
      DistributedError: the coordinator cannot be reached or JAX cannot
        detect a cluster (one line).
    """
    import jax  # noqa: PLC0415

    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    try:
        jax.distributed.initialize(
            **settings, initialization_timeout=int(timeout_s), heartbeat_timeout_seconds=int(timeout_s)
        )
    except (RuntimeError, ValueError) as err:
        text = " ".join(str(err).split())[:300]
        raise DistributedError(f"--distributed: jax.distributed.initialize failed: {text}") from None


def agree(ok: bool) -> bool:
    """Whether every process of a multi-process run is ready (True in a
    single process): each contributes ``ok``, all learn the result, so that
    no process starts the sharded calls while another has stopped."""
    import jax  # noqa: PLC0415

    if jax.process_count() == 1:
        return ok
    from jax.experimental import multihost_utils  # noqa: PLC0415

    return bool(np.all(multihost_utils.process_allgather(np.int32(ok))))


def batch_mesh(n_devices: int | None = None):
    """A one-axis Mesh named ``batch`` over the first ``n_devices`` of
    jax.devices() (all by default)."""
    import jax  # noqa: PLC0415
    from jax.sharding import Mesh  # noqa: PLC0415

    devices = jax.devices()
    if n_devices is not None:
        if not 1 <= n_devices <= len(devices):
            raise ValueError(f"n_devices must be in [1, {len(devices)}], got {n_devices}")
        devices = devices[:n_devices]
    return Mesh(np.asarray(devices), (AXIS,))


def shard_batch_fn(fn, mesh):
    """``fn(*args)`` whose inputs and outputs have a leading batch axis, run
    per device on that axis's slices.

    ``check_vma=False``: the training loop's carry starts from values that
    JAX's type system sees as replicated and becomes device-varying inside
    the loop; the program is per-device by construction, so the check has
    nothing to protect here.
    """
    import jax  # noqa: PLC0415
    from jax.sharding import PartitionSpec as P  # noqa: PLC0415

    if mesh.size == 1:
        return fn
    return jax.shard_map(fn, mesh=mesh, in_specs=P(AXIS), out_specs=P(AXIS), check_vma=False)


def put_batch(tree, mesh):
    """Host arrays with a leading batch axis -> global jax Arrays sharded
    over ``mesh`` on that axis.

    Built with ``jax.make_array_from_callback`` so that, on several hosts,
    each process supplies only its own devices' slices (every process holds
    the same host arrays: the chunk's runs are derived from the plan).
    """
    import jax  # noqa: PLC0415
    from jax.sharding import NamedSharding, PartitionSpec as P  # noqa: PLC0415

    sharding = NamedSharding(mesh, P(AXIS))

    def put(x):
        x = np.asarray(x)
        return jax.make_array_from_callback(x.shape, sharding, lambda idx: x[idx])

    return jax.tree.map(put, tree)


def to_host(tree):
    """Global jax Arrays -> numpy arrays (gathered from every host when the
    run spans several processes)."""
    import jax  # noqa: PLC0415

    if jax.process_count() > 1:
        from jax.experimental import multihost_utils  # noqa: PLC0415

        return jax.tree.map(np.asarray, multihost_utils.process_allgather(tree, tiled=True))
    return jax.tree.map(np.asarray, tree)


def device_memory_bytes(device) -> int | None:
    """The memory of an accelerator, from its allocator's statistics (None
    on a CPU or where the backend does not report it)."""
    if device.platform == "cpu":
        return None
    try:
        stats = device.memory_stats() or {}
    except Exception:  # noqa: BLE001 - backends without statistics raise various errors
        return None
    limit = stats.get("bytes_limit")
    return int(limit) if limit else None


def host_memory_bytes() -> int:
    """Memory this process may use: MemAvailable from /proc/meminfo where
    there is one (it discounts what other processes hold), else the
    physical memory."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 8 * 2**30
