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


def initialize_distributed(**kwargs) -> None:
    """Starts a multi-host run (one process per host) with
    ``jax.distributed.initialize``; afterwards jax.devices() lists every
    host's devices and the mesh spans all of them. Arguments are passed on
    (coordinator_address, num_processes, process_id); on Cloud TPU and under
    SLURM or Open MPI JAX finds them itself."""
    import jax  # noqa: PLC0415

    jax.distributed.initialize(**kwargs)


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
