"""A sweep over several static groups, end to end through the engine: each
setting's arrays are those of the setting run alone, whichever group and
chunk it ran in; and the runs' keys: every restart of a setting and every
setting draws from its own key."""

import functools

import jax
import numpy as np
from builders import tiny

from dmarl_jax import config as C
from dmarl_jax.config import grids
from dmarl_jax.engine import execute, plan as plan_mod
from dmarl_jax.train import make_train_batch

SEED, R = 3, 4
#: The last episode's joint path is recorded, so traces are compared too.
TRACE = (4,)
#: Chunks of 3 runs over settings of 4 restarts: a chunk holds the end of
#: one setting and the start of the next.
CHUNK_RUNS = 3


def grid_cfg() -> dict:
    """A 2 x 2 grid: alpha is traced; the joint bins are static (they size
    the Q tables), so the sweep has two groups. alpha comes first in the
    grid, so the sweep's order alternates the groups: (0.1, 3), (0.1, 4),
    (0.5, 3), (0.5, 4). Random (``joints``) goals, and a tolerance that
    episodes reach in a few steps, so that runs differ in their steps."""
    return tiny(
        {
            "experiment.restarts": R,
            "experiment.seed": SEED,
            "experiment.episodes": 5,
            "env.tolerance": 6.0,
            "env.max_steps": 40,
        },
        sweep={"grid": {"agent.alpha": [0.1, 0.5], "observation.joint_bins": [3, 4]}},
    )


@functools.cache
def swept() -> execute.ExperimentResult:
    return execute.run_experiment(grid_cfg(), trace_episodes=TRACE, chunk_runs=CHUNK_RUNS)


def setting_keys(sid: int) -> np.ndarray:
    """[R, 2] key data of a setting's restarts, by the engine's documented
    rule fold_in(fold_in(key(seed), setting id), restart), written out here."""
    base = jax.random.key(SEED)
    return np.stack(
        [np.asarray(jax.random.key_data(jax.random.fold_in(jax.random.fold_in(base, sid), r))) for r in range(R)]
    )


def test_the_groups_interleave_in_the_sweep_order():
    cfg = grid_cfg()
    p = plan_mod.plan([cfg], chunk_runs=CHUNK_RUNS)
    assert [g.settings for g in p.groups] == [[0, 2], [1, 3]]
    assert [g.spec.env.n_bins for g in p.groups] == [3, 4]
    assert [g.n_chunks for g in p.groups] == [3, 3]  # 8 runs each, in chunks of 3
    assert swept().overrides == grids.expand(cfg)


def test_each_setting_of_a_two_group_sweep_equals_the_setting_run_alone():
    """Setting i of the sweep against a sweep of that one setting (a
    ``settings`` list of its overrides): the same coordinates give the same
    setting id, so the same keys. Every array the sweep returns (steps,
    success, returns, distances, total steps, traces) is compared bit for
    bit; the four settings' arrays differ from each other, so results of one
    setting assembled in another's place would not match."""
    cfg, res = grid_cfg(), swept()
    S = len(res.overrides)
    assert res.arrays["steps"].shape == (S, R, 5) and res.arrays["trace_q"].shape == (S, R, 1, 41, 3)
    for k in ("steps", "returns", "final_distance", "trace_q"):
        assert len({res.arrays[k][i].tobytes() for i in range(S)}) == S, k
    for i, ov in enumerate(res.overrides):
        alone_cfg = C.set_sweep_value(cfg, "settings", [ov], source="test")
        alone = execute.run_experiment(alone_cfg, trace_episodes=TRACE, chunk_runs=CHUNK_RUNS)
        assert grids.setting_id(alone.overrides[0]) == grids.setting_id(ov)
        assert set(alone.arrays) == set(res.arrays)
        for k, v in res.arrays.items():
            assert alone.arrays[k].shape[:2] == (1, R)
            np.testing.assert_array_equal(v[i], alone.arrays[k][0], err_msg=f"{ov} {k}", strict=True)


def test_a_setting_of_the_second_group_equals_its_runs_from_the_documented_keys():
    """The lower-level pieces, apart from the engine: setting 3 (the second
    group's second setting) is make_train_batch on its config's params with
    keys from the documented rule, and those keys are plan.run_keys'."""
    cfg, res = grid_cfg(), swept()
    i = 3
    ov = res.overrides[i]
    sid = grids.setting_id(ov)
    keys = plan_mod.run_keys(SEED, [sid], R)
    np.testing.assert_array_equal(np.asarray(jax.random.key_data(keys)), setting_keys(sid))
    one = C.with_overrides(cfg, ov, source="test")
    spec = C.train_spec(one, trace_episodes=TRACE)
    out = jax.jit(make_train_batch(spec))(keys, plan_mod.stack_params([C.params(one)], R))
    for k, v in res.arrays.items():
        np.testing.assert_array_equal(v[i], np.asarray(getattr(out, k)), err_msg=k, strict=True)


def test_restarts_and_settings_draw_from_distinct_keys():
    """Every run's key is its own: the key data of all settings x restarts
    are distinct, and so are the runs' start distances (every episode starts
    at the home pose, so its start distance is a function of its goal, drawn
    from the run's key alone: runs sharing a key would share them, across
    settings too, since alpha and the bins do not enter the goals). The
    restarts of a setting, which share its params, also differ in their
    per-episode steps."""
    cfg, res = grid_cfg(), swept()
    ids = [grids.setting_id(ov) for ov in res.overrides]
    assert len(set(ids)) == len(ids)
    p = plan_mod.plan([cfg], chunk_runs=CHUNK_RUNS)
    assert sorted(int(s) for g in p.groups for s in g.setting_ids) == sorted(ids)
    data = np.concatenate([setting_keys(sid) for sid in ids])
    np.testing.assert_array_equal(np.asarray(jax.random.key_data(plan_mod.run_keys(SEED, ids, R))), data)
    assert len({row.tobytes() for row in data}) == len(ids) * R
    start = res.arrays["start_distance"]
    assert len({start[i, r].tobytes() for i in range(len(ids)) for r in range(R)}) == len(ids) * R
    steps = res.arrays["steps"]
    for i in range(len(ids)):
        assert len({steps[i, r].tobytes() for r in range(R)}) > 1, res.overrides[i]
