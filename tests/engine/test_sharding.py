"""Devices: the forced virtual CPU count, the batch mesh, and sharded
inputs that come back as they went in."""

import jax
import numpy as np
import pytest

from dmarl_jax.engine import sharding


def test_forced_cpu_devices_reads_xla_flags(monkeypatch):
    monkeypatch.setenv("XLA_FLAGS", "--foo --xla_force_host_platform_device_count=6")
    assert sharding.forced_cpu_devices() == 6
    monkeypatch.setenv("XLA_FLAGS", "--foo")
    assert sharding.forced_cpu_devices() is None
    # The backends of this process have started: the count cannot change any more.
    jax.devices()
    monkeypatch.delenv("XLA_FLAGS")
    assert sharding.configure_cpu_devices(2) is False


def test_mesh_and_round_trip_on_this_process_devices():
    n = len(jax.devices())
    mesh = sharding.batch_mesh()
    assert mesh.size == n and mesh.axis_names == (sharding.AXIS,)
    with pytest.raises(ValueError, match="n_devices"):
        sharding.batch_mesh(n + 1)
    tree = {"a": np.arange(4 * n, dtype=np.int32).reshape(2 * n, 2), "b": np.ones(2 * n, np.float32)}
    placed = sharding.put_batch(tree, mesh)
    back = sharding.to_host(placed)
    for k in tree:
        np.testing.assert_array_equal(back[k], tree[k])
    fn = jax.jit(sharding.shard_batch_fn(lambda x: x * 2, mesh))
    np.testing.assert_array_equal(np.asarray(fn(placed["b"])), 2 * tree["b"])
    assert sharding.device_memory_bytes(jax.devices()[0]) is None  # a CPU reports none
    assert sharding.host_memory_bytes() > 2**20


def test_distributed_settings_from_flags_or_environment():
    env = {"JAX_COORDINATOR_ADDRESS": "10.0.0.1:9999", "JAX_NUM_PROCESSES": "4", "JAX_PROCESS_ID": "3"}
    assert sharding.distributed_settings(environ=env) == {
        "coordinator_address": "10.0.0.1:9999",
        "num_processes": 4,
        "process_id": 3,
    }
    # A flag wins over its variable.
    assert sharding.distributed_settings(process_id=1, environ=env)["process_id"] == 1
    assert sharding.distributed_settings(environ={}) == {}  # JAX detects the cluster
    with pytest.raises(sharding.DistributedError, match="--process-id"):
        sharding.distributed_settings(coordinator="h:1", num_processes=2, environ={})
    with pytest.raises(sharding.DistributedError, match="must be integers"):
        sharding.distributed_settings(environ={**env, "JAX_NUM_PROCESSES": "four"})
