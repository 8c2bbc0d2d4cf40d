"""Executing a plan: one compile per static group, and numbers that do not
depend on the chunk size or on the other settings of the sweep."""

import json

import chex
import numpy as np
from builders import assert_same, smoke

from dmarl_jax import config as C
from dmarl_jax.engine import execute, plan as plan_mod

SMOKE = str(C.shipped_path("smoke.toml"))


def test_a_grid_compiles_once_per_static_shape(monkeypatch):
    # A step limit no other test uses: a fresh program, compiled here.
    cfg = C.set_value(smoke(), "env.max_steps", 37)
    original = execute.make_train_batch
    chex.clear_trace_counter()
    monkeypatch.setattr(
        execute, "make_train_batch", lambda spec, **kw: chex.assert_max_traces(original(spec, **kw), n=1)
    )
    before = execute.COMPILE_COUNT
    small = execute.run_experiment(cfg, chunk_runs=4)  # 4 settings x 4 restarts: 4 chunks
    assert execute.COMPILE_COUNT == before + 1
    big = C.set_sweep_value(
        cfg, "grid", {"agent.alpha": [0.1, 0.2, 0.5, 0.9], "reward.n": [1.0, 2.0, 3.0]}, source="test"
    )
    res = execute.run_experiment(big, chunk_runs=4)  # 12 settings, same shapes: no new compile
    assert execute.COMPILE_COUNT == before + 1
    assert res.arrays["steps"].shape == (12, 4, 5)
    # The traced values do reach the runs: settings differ.
    assert len({res.arrays["returns"][i].tobytes() for i in range(12)}) == 12
    np.testing.assert_array_equal(small.arrays["steps"][0], res.arrays["steps"][0])
    # A swept static key makes one program per value.
    two = C.set_sweep_value(cfg, "grid", {"env.max_steps": [37, 38], "agent.alpha": [0.1, 0.5]}, source="test")
    p = plan_mod.plan([two], chunk_runs=4)
    assert [len(g.settings) for g in p.groups] == [2, 2]


def test_chunk_size_does_not_change_numbers():
    cfg = C.set_value(smoke(), "experiment.restarts", 5)  # 20 runs
    a = execute.run_experiment(cfg, chunk_runs=16)  # two chunks, the second padded with 12 copies
    b = execute.run_experiment(cfg, chunk_runs=4)
    assert_same(a.arrays, b.arrays)


def test_adding_settings_or_restarts_leaves_existing_results_unchanged():
    base = smoke()
    wider = smoke(grid={"agent.alpha": [0.1, 0.3, 0.5], "reward.n": [1.0, 2.0]})
    wider = C.set_value(wider, "experiment.restarts", 6)
    a = execute.run_experiment(base, chunk_runs=4)
    b = execute.run_experiment(wider, chunk_runs=4)
    where = {json.dumps(sorted(ov.items())): i for i, ov in enumerate(b.overrides)}
    for i, ov in enumerate(a.overrides):
        j = where[json.dumps(sorted(ov.items()))]
        for k, v in a.arrays.items():
            np.testing.assert_array_equal(v[i], b.arrays[k][j][:4], err_msg=f"{ov} {k}")
