"""Reproducibility: the same config and seed give bit-identical results in
another process, in batches of any size, in chunks of any size and over
any number of devices.

Each check compares every output (per-episode arrays, final Q tables and
joint traces) with ``assert_array_equal``, not a tolerance.
"""

import functools
import os
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dmarl_jax import config as C
from dmarl_jax.engine import execute
from dmarl_jax.train import make_train, make_train_batch

HERE = Path(__file__).resolve().parent
N_RUNS = 13  # odd, so that chunkings leave remainders (of one, too)
RAW = {
    "experiment": {"name": "repro", "episodes": 4, "restarts": 3, "seed": 11},
    "env": {"max_steps": 25, "tolerance": 3.0},
    "observation": {"joint_bins": 4, "angle": "absolute"},
    "actions": {"step": 0.15},
    "agent": {"epsilon": 0.2},
    "reward": {"kind": "continuous", "beta": 1.0, "n": 2.0},
}
SWEEP = {"grid": {"agent.alpha": [0.1, 0.5], "reward.n": [1.0, 3.0]}}


@functools.cache
def problem():
    cfg = C.validate(RAW)
    spec = C.train_spec(cfg, trace_episodes=(0, 3), return_q=True)
    return spec, C.params(cfg), jax.jit(make_train_batch(spec))


def runs(n=N_RUNS):
    """n distinct runs: keys from one seed, and a different alpha each, so a
    run that read its neighbour's params would show."""
    _, p, _ = problem()
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(5), i))(jnp.arange(n))
    pb = jax.tree.map(lambda x: jnp.broadcast_to(x, (n,) + x.shape), p)
    return keys, pb._replace(agent=pb.agent._replace(alpha=jnp.linspace(0.05, 0.95, n)))


def take(tree, idx):
    return jax.tree.map(lambda x: x[np.asarray(idx)], tree)


def to_np(out) -> dict:
    return {k: np.asarray(v) for k, v in out._asdict().items()}


def assert_identical(a: dict, b: dict):
    assert a.keys() == b.keys()
    for k in a:
        # NaNs compare equal here (traces are NaN after an episode's end).
        np.testing.assert_array_equal(a[k], b[k], err_msg=k, strict=True)


@functools.cache
def reference() -> dict:
    """All N_RUNS runs in one batch, in this process, on one device."""
    _, _, fn = problem()
    return to_np(fn(*runs()))


# -- batch sizes and chunks ---------------------------------------------------------------


@pytest.mark.slow
def test_a_run_is_the_same_alone_and_in_batches_of_1_2_5_13():
    spec, _, fn = problem()
    keys, params = runs()
    ref = reference()
    target = 4
    alone = make_train(spec)  # a batch of one: duplicated inside (train.py)
    one = to_np(jax.jit(alone)(keys[target], take(params, target)))
    assert_identical(one, {k: v[target] for k, v in ref.items()})
    for size, pos in ((2, 1), (5, 0), (13, 9)):
        # The target at another position, among other runs.
        idx = [i for i in range(N_RUNS) if i != target][: size - 1]
        idx.insert(pos, target)
        out = to_np(fn(*take((keys, params), idx)))
        assert_identical({k: v[pos] for k, v in out.items()}, {k: v[target] for k, v in ref.items()})


@pytest.mark.slow
@pytest.mark.parametrize("chunks", [[5, 5, 2, 1], [2, 2, 2, 2, 2, 2, 1]], ids=str)
def test_chunked_runs_equal_one_batch(chunks):
    _, _, fn = problem()
    keys, params = runs()
    parts, start = [], 0
    for size in chunks:
        parts.append(to_np(fn(*take((keys, params), range(start, start + size)))))
        start += size
    joined = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    assert_identical(joined, reference())


# -- the runner: chunks, processes and devices ----------------------------------------------

SWEPT = {**RAW, "sweep": SWEEP}  # 4 settings x 3 restarts = 12 runs
RUNNER_KW = dict(trace_episodes=(0, 3), return_q=True)
# (devices, runs per chunk): 1 run per device (which XLA would compile as
# scalar code if the per-device program did not duplicate it, as train.py
# does), and 3 per device.
DEVICE_PLANS = ((4, 4), (2, 6))


def run_swept(**plan_kwargs) -> dict:
    return execute.run_experiment(C.validate(SWEPT), **RUNNER_KW, **plan_kwargs).arrays


@functools.cache
def runner_reference() -> dict:
    return run_swept()


@pytest.mark.slow
def test_runner_chunk_size_changes_no_number():
    # 12 runs in chunks of 5: 5, 5 and a remainder of 2.
    assert_identical(run_swept(chunk_runs=5), runner_reference())


def worker(out_path: str, n_devices: int):
    """Runs in a child process and saves one npz: the runner's results with
    one device, or with each of :data:`DEVICE_PLANS`."""
    assert len(jax.devices()) == n_devices
    saved = {}
    if n_devices == 1:
        saved.update({f"one.{k}": v for k, v in run_swept().items()})
    else:
        for n_dev, chunk in DEVICE_PLANS:
            out = run_swept(n_devices=n_dev, chunk_runs=chunk)
            saved.update({f"{n_dev}.{chunk}.{k}": v for k, v in out.items()})
    np.savez(out_path, **saved)


def run_worker(tmp_path, n_devices: int) -> dict:
    out = tmp_path / f"worker{n_devices}.npz"
    # Another hash seed too: nothing may depend on the order of a set.
    env = dict(os.environ, JAX_PLATFORMS="cpu", PYTHONHASHSEED="12345")
    if n_devices > 1:
        env["XLA_FLAGS"] = f"{env.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={n_devices}"
    code = (
        f"import sys; sys.path.insert(0, {str(HERE)!r}); import test_reproducibility as t; "
        f"t.worker({str(out)!r}, {n_devices})"
    )
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    with np.load(out) as z:
        return {k: z[k] for k in z.files}


def group(saved: dict, prefix: str) -> dict:
    return {k[len(prefix) + 1 :]: v for k, v in saved.items() if k.startswith(prefix + ".")}


@pytest.mark.slow
def test_another_process_gives_the_same_numbers(tmp_path):
    saved = run_worker(tmp_path, 1)
    assert_identical(group(saved, "one"), runner_reference())


@pytest.mark.slow
def test_any_device_count_gives_the_same_numbers(tmp_path):
    saved = run_worker(tmp_path, 4)
    for n_dev, chunk in DEVICE_PLANS:
        assert_identical(group(saved, f"{n_dev}.{chunk}"), runner_reference())
