"""The lockstep lane batcher: a run in any batch, on any lane count, gives
the numbers of the run alone, bit for bit, for every learner,
architecture and option."""

import jax
import numpy as np
import pytest
from builders import assert_same, batch, build, tiny

from dmarl_jax.train import make_train, make_train_batch


@pytest.mark.slow
def test_run_in_batch_of_64_equals_run_alone_bitwise():
    spec, p = build(tiny({"experiment.episodes": 5}), return_q=True, trace_episodes=(0, 3))
    # Settings vary inside the batch too: a different alpha per run.
    keys, pb = batch(p, 64, alphas=np.linspace(0.05, 0.9, 64))
    out = jax.jit(make_train_batch(spec))(keys, pb)
    assert len(set(np.asarray(out.total_steps).tolist())) > 1  # runs end at different steps
    train = jax.jit(make_train(spec))
    for i in (0, 17, 63):
        assert_same(train(keys[i], jax.tree.map(lambda x: x[i], pb)), jax.tree.map(lambda x: x[i], out))
    # jax.vmap of the one-run function agrees with the lockstep batch.
    assert_same(
        jax.jit(jax.vmap(make_train(spec)))(keys[:8], jax.tree.map(lambda x: x[:8], pb)),
        jax.tree.map(lambda x: x[:8], out),
    )


@pytest.mark.parametrize("lanes", [2, 5])
def test_fewer_lanes_than_runs_gives_the_same_runs_bitwise(lanes):
    """A lane that finishes its run starts the next waiting one; every run's
    numbers stay those of the one-lane-per-run program."""
    spec, p = build(tiny(), return_q=True, trace_episodes=(0, 2))
    keys, pb = batch(p, 11, seed=5, alphas=np.linspace(0.05, 0.9, 11))
    ref = jax.jit(make_train_batch(spec))(keys, pb)
    assert len(set(np.asarray(ref.total_steps).tolist())) > 1
    assert_same(jax.jit(make_train_batch(spec, lanes=lanes))(keys, pb), ref)


OPTIONS = [
    {"agent.learner": "q_learning"},
    {"agent.learner": "expected_sarsa"},
    {"agent.learner": "hysteretic"},
    {"agent.learner": "hysteretic_q"},
    {"agent.learner": "lenient"},
    {"agent.tie_break": "first", "agent.bootstrap_terminal": True},
    {"reward.shaping": True},
    {"reward.kind": "discrete", "reward.shaping": True},
    {"agent.architecture": "centralized"},
    {
        "agent.architecture": "centralized",
        "agent.learner": "lenient",
        "reward.shaping": True,
        "agent.tie_break": "first",
    },
    {"robot.name": "scara", "agent.architecture": "centralized", "observation.joint_bins": 0, "reward.kind": "authors"},
    {"env.kinematics": "rotated"},
    {
        "env.kinematics": "rotated",
        "robot.name": "scara",
        "observation.joint_bins": 0,
        "reward.kind": "authors",
        "env.start": "continue",
    },
]


@pytest.mark.slow
@pytest.mark.parametrize("over", OPTIONS, ids=lambda o: ",".join(f"{k.split('.')[1]}={v}" for k, v in o.items()))
def test_option_runs_and_each_run_is_the_same_in_a_batch_and_on_fewer_lanes(over):
    cfg = tiny({"experiment.episodes": 3, "env.max_steps": 20, "observation.joint_bins": 2, **over})
    spec, p = build(cfg, return_q=True)
    keys, pb = batch(p, 5, seed=3)
    out = jax.jit(make_train_batch(spec))(keys, pb)
    assert out.q_tables.shape == (5,) + spec.table_shape
    assert np.isfinite(np.asarray(out.q_tables)).all() and np.isfinite(np.asarray(out.returns)).all()
    assert_same(jax.jit(make_train(spec))(keys[1], p), jax.tree.map(lambda x: x[1], out))
    assert_same(jax.jit(make_train_batch(spec, lanes=2))(keys, pb), out)


def test_auto_lanes_policy():
    """One lane per run on accelerators and for small CPU batches; the
    measured CPU widths otherwise (docs/performance.md)."""
    from dmarl_jax.train import lanes as L

    assert L.auto_lanes(10_000, "gpu", 1) is None and L.auto_lanes(10**6, "tpu", 8) is None
    assert L.auto_lanes(L.CPU_LANES, "cpu", 1) is None
    assert L.auto_lanes(1000, "cpu", 1) == L.CPU_LANES == 64
    assert L.auto_lanes(L.CPU_WIDE_MIN_RUNS, "cpu", 1) == L.CPU_WIDE_LANES
    assert L.auto_lanes(L.CPU_WIDE_MIN_RUNS, "cpu", 2) == L.CPU_LANES  # each device's share is smaller


def test_default_lanes_give_the_one_lane_per_run_numbers():
    """The default (``lanes="auto"``) picks fewer lanes than runs for a CPU
    batch above CPU_LANES, and changes no number."""
    from dmarl_jax.train import lanes as L

    spec, p = build(tiny({"experiment.episodes": 2}))
    n = L.CPU_LANES + 6
    keys, pb = batch(p, n, seed=3)
    if jax.default_backend() == "cpu":
        assert L.auto_lanes(n, "cpu", jax.device_count()) == L.CPU_LANES
    assert_same(jax.jit(make_train_batch(spec))(keys, pb), jax.jit(make_train_batch(spec, lanes=None))(keys, pb))
