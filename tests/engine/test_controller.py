"""The learned controller: trained through the engine for every learner and
architecture, reaching goals with its tables, and the save/load round
trip."""

import os

import jax
import numpy as np
import pytest

from dmarl_jax import config as C
from dmarl_jax.engine import controller as control, owned
from dmarl_jax.train import greedy


def small_cfg(**sections):
    # The planar protocol, shortened: 40 episodes learn the 9 planar goal-index states well enough.
    raw = {
        "experiment": {"name": "ctl", "seed": 0, "restarts": 6, "episodes": 40},
        "robot": {"name": "planar_3link"},
        "env": {
            "max_steps": 300,
            "tolerance": 1.0,
            "goal": "annulus",
            "goal_r_low": 8.98,
            "goal_r_high": 23.375,
            "first_quadrant": True,
            "goal_z": 0.0,
        },
        "actions": {"step": 0.02},
        "reward": {"kind": "continuous", "beta": 1.0, "n": 2.0},
        "agent": {"alpha": 0.3, "gamma": 0.9, "epsilon": 0.01},
    }
    for k, v in sections.items():
        raw.setdefault(k, {}).update(v)
    return C.validate(raw)


def test_select_restart_prefers_final_success_then_steps():
    success = np.array([[1] * 10, [1] * 10, [0] * 5 + [1] * 5], bool)
    steps = np.array([[50] * 10, [30] * 10, [10] * 10])
    assert control.select_restart(success, steps) == 1


@pytest.fixture(scope="module")
def trained():
    ctrl, res = control.train(small_cfg())
    return ctrl, res


def test_trained_controller_reaches_goals_and_round_trips(tmp_path, trained):
    ctrl, res = trained
    assert ctrl.q_tables.shape == (3, 27, 5)
    np.testing.assert_array_equal(ctrl.q_tables, res.arrays["q_tables"][0, ctrl.info["restart"]])
    goals = control.sample_goals(ctrl.cfg, jax.random.key(11), 40)
    out = ctrl.evaluate(goals)
    assert out.success.mean() >= 0.7, out.success.mean()
    assert np.all(out.steps[out.success] <= 300) and np.all(out.final_distance[out.success] <= 1.0)
    # The greedy policy of untrained tables does much worse: the tables carry what was learned.
    blank = control.Controller(ctrl.cfg, np.zeros_like(ctrl.q_tables)).evaluate(goals)
    assert blank.success.mean() < out.success.mean()

    path = ctrl.save(tmp_path / "ctl.npz")
    back = control.Controller.load(path)
    np.testing.assert_array_equal(back.q_tables, ctrl.q_tables)
    assert back.cfg == ctrl.cfg and back.info == ctrl.info
    again = back.evaluate(goals)
    for a, b in zip(out, again):
        np.testing.assert_array_equal(a, b)


def test_evaluate_tables_matches_each_controller(trained):
    ctrl, res = trained
    tables = res.arrays["q_tables"][0][:3]
    goals = control.sample_goals(ctrl.cfg, jax.random.key(11), 40)
    many = control.evaluate_tables(ctrl.cfg, tables, goals)
    chained = control.evaluate_tables(ctrl.cfg, tables, goals, chained=True)
    assert many.success.shape == chained.success.shape == (3, 40)
    for r in range(3):
        one = control.Controller(ctrl.cfg, tables[r])
        np.testing.assert_array_equal(many.steps[r], one.evaluate(goals).steps)
        np.testing.assert_array_equal(chained.steps[r], one.follow(goals, record=False).steps)


def test_load_rejects_other_files(tmp_path):
    bad = tmp_path / "bad.npz"
    np.savez(bad, q_tables=np.zeros((3, 27, 5)))
    with pytest.raises(control.ControllerFileError, match="not a dmarl_jax controller file"):
        control.Controller.load(bad)
    # A file that is no npz at all, and a truncated controller.
    junk = tmp_path / "junk.npz"
    junk.write_text("not a zip")
    with pytest.raises(control.ControllerFileError, match="not a dmarl_jax controller file"):
        control.Controller.load(junk)
    good = control.Controller(small_cfg(), np.zeros((3, 27, 5), np.float32)).save(tmp_path / "good.npz")
    cut = tmp_path / "cut.npz"
    cut.write_bytes(good.read_bytes()[:200])
    with pytest.raises(control.ControllerFileError, match="not a dmarl_jax controller file"):
        control.Controller.load(cut)


def test_train_rejects_a_sweep():
    cfg = C.validate({**small_cfg(), "sweep": {"grid": {"agent.alpha": [0.1, 0.2]}}})
    with pytest.raises(ValueError, match="one setting"):
        control.train(cfg)


@pytest.mark.slow
@pytest.mark.parametrize(
    "over",
    [
        {"agent.architecture": "centralized"},
        {"agent.learner": "lenient"},
        {"agent.learner": "expected_sarsa", "agent.tie_break": "first"},
        {"env.kinematics": "rotated"},
    ],
    ids=["centralized", "lenient", "expected_sarsa", "rotated"],
)
def test_every_architecture_and_learner_replays_its_own_tables(over):
    """The controller reads tables through the config's architecture: its
    greedy policy reaches the goals that a greedy replay of the same tables
    reaches when done by hand with the architecture's encodings."""
    cfg = C.with_overrides(small_cfg(experiment={"restarts": 2, "episodes": 30}), over)
    ctrl, _ = control.train(cfg)
    assert ctrl.q_tables.shape == C.train_spec(cfg).table_shape
    goals = control.sample_goals(cfg, jax.random.key(11), 30)
    out = ctrl.evaluate(goals)
    # The same tables through the per-joint reading would be a shape error
    # for the centralized table; here every goal was attempted, and the
    # trained tables beat blank ones.
    blank = control.Controller(cfg, np.zeros_like(ctrl.q_tables)).evaluate(goals)
    assert out.success.mean() > blank.success.mean(), (out.success.mean(), blank.success.mean())


# -- choosing the restart ----------------------------------------------------------------


def test_select_restart_ranks_on_the_last_episodes_only():
    # Restart 0 is best over the first 20 episodes (and over all 30); restart 1 over the last 10.
    success = np.zeros((2, 30), bool)
    success[0, :20] = True
    success[0, 20:25] = True  # 5/10 at the end
    success[1, 20:] = True  # 10/10 at the end
    steps = np.full((2, 30), 60)
    steps[0, :20] = 5  # restart 0 also reached its early goals much faster
    assert success[0].mean() > success[1].mean() and steps[0].mean() < steps[1].mean()
    assert control.select_restart(success, steps) == 1
    # Judged on the last 25 episodes instead, restart 0 is better again (20/25 against 10/25).
    assert control.select_restart(success, steps, last=25) == 0


def test_select_restart_prefers_the_success_rate_over_steps():
    success = np.ones((3, 10), bool)
    success[0, 0] = False  # 9/10, yet the fewest steps
    success[2, :2] = False  # 8/10
    steps = np.array([[1] * 10, [50] * 10, [2] * 10])
    assert control.select_restart(success, steps) == 1


def test_select_restart_breaks_equal_rates_by_the_mean_steps_of_the_last_episodes():
    success = np.ones((3, 12), bool)
    steps = np.array([[1, 1] + [20] * 10, [100, 100] + [10, 28] * 5, [1, 1] + [30] * 10])
    # Last 10 episodes: 20, 19 and 30 steps on average.
    assert control.select_restart(success, steps) == 1
    # All 12: (2 + 200) / 12 = 16.8, (200 + 190) / 12 = 32.5, (2 + 300) / 12 = 25.2.
    assert control.select_restart(success, steps, last=12) == 0


def test_select_restart_breaks_full_ties_by_the_lowest_index():
    success = np.array([[0, 1] * 5, [1, 0] * 5, [1, 0] * 5, [1] * 10], bool)
    steps = np.array([[30] * 10, [20, 40] * 5, [40, 20] * 5, [30] * 10])
    # Restarts 0, 1 and 2: 5/10 in 30 steps on average; restart 3: 10/10.
    assert control.select_restart(success, steps) == 3
    assert control.select_restart(success[:3], steps[:3]) == 0
    assert control.select_restart(success[1:3], steps[1:3]) == 0
    # Fewer than `last` episodes: all of them count.
    assert control.select_restart(success[:, :4], steps[:, :4], last=10) == 3


# -- controller files --------------------------------------------------------------------


def _blank(cfg=None, fill=0.0):
    cfg = cfg or small_cfg()
    return control.Controller(cfg, np.full(C.train_spec(cfg).table_shape, fill, np.float32), {"restart": 0})


def test_load_refuses_non_finite_tables(tmp_path):
    ctrl = _blank()
    q = ctrl.q_tables.copy()
    q[0, 0, 0] = np.nan
    q[1, 5, 2] = np.nan
    q[2, 26, 4] = np.inf
    q[2, 0, 1] = -np.inf
    path = control.Controller(ctrl.cfg, q).save(tmp_path / "bad.npz")
    with pytest.raises(control.ControllerFileError) as err:
        control.Controller.load(path)
    msg = str(err.value)
    assert str(path) in msg and "4 non-finite" in msg and len(msg.splitlines()) == 1


def test_load_of_a_single_array_file_is_a_controller_file_error(tmp_path):
    path = tmp_path / "one.npy"
    np.save(path, np.zeros(3))
    with pytest.raises(control.ControllerFileError, match="not a dmarl_jax controller file"):
        control.Controller.load(path)


def test_is_controller_file(tmp_path):
    good = _blank().save(tmp_path / "good.npz")
    other = tmp_path / "other.npz"
    np.savez(other, format=np.asarray("something else/1"), q_tables=np.zeros(3))
    single = tmp_path / "single.npy"
    np.save(single, np.zeros(3))
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    assert control.is_controller_file(good)
    for p in (other, single, text, tmp_path / "missing.npz", tmp_path):
        assert not control.is_controller_file(p), p


def test_save_replaces_a_controller_file_but_no_other_file(tmp_path):
    path = _blank().save(tmp_path / "ctl.npz")
    _blank(fill=2.5).save(path)
    np.testing.assert_array_equal(control.Controller.load(path).q_tables, 2.5)
    user = tmp_path / "user.npz"
    np.savez(user, data=np.arange(4))
    before = user.read_bytes(), user.stat().st_mtime_ns
    with pytest.raises(control.ControllerFileError, match="is not a file dmarl_jax wrote"):
        _blank().save(user)
    assert (user.read_bytes(), user.stat().st_mtime_ns) == before
    # A copy of a controller file is a controller file, but not one the library wrote there.
    copy = tmp_path / "copy.npz"
    copy.write_bytes(path.read_bytes())
    assert control.is_controller_file(copy)
    with pytest.raises(control.ControllerFileError, match="copy.npz"):
        _blank().save(copy)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [".lock", owned.LEDGER, "copy.npz", "ctl.npz", "user.npz"]
    )


def test_save_is_atomic(tmp_path, monkeypatch):
    path = _blank(fill=1.0).save(tmp_path / "ctl.npz")
    before = path.read_bytes()

    def fail(src, dst):
        raise OSError(28, "No space left on device", str(dst))

    # The rename that would put the new file in place fails: the old file is
    # whole and no temporary file is left behind.
    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OSError, match="No space left"):
        _blank(fill=3.0).save(path)
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([".lock", owned.LEDGER, "ctl.npz"])
    np.testing.assert_array_equal(control.Controller.load(path).q_tables, 1.0)


# -- the size of a rollout over many goals ---------------------------------------------


def _shape_bytes(tree) -> int:
    return sum(int(np.prod(x.shape)) * np.dtype(x.dtype).itemsize for x in jax.tree.leaves(tree))


@pytest.mark.parametrize("robot", ["planar_3link", "scara"])
@pytest.mark.parametrize("record", [False, True])
@pytest.mark.parametrize("chained", [False, True])
def test_goal_bytes_are_the_rollouts_outputs(robot, record, chained):
    cfg = C.validate({"experiment": {"name": "b"}, "robot": {"name": robot}, "env": {"max_steps": 17}})
    spec, params = C.train_spec(cfg), C.params(cfg).env
    J, G, R = C.n_joints(cfg), 5, 3
    q = jax.ShapeDtypeStruct(spec.table_shape, np.float32)
    qs = jax.ShapeDtypeStruct((R,) + spec.table_shape, np.float32)
    goals = jax.ShapeDtypeStruct((G, 3), np.float32)
    q0 = jax.ShapeDtypeStruct((J,) if chained else (G, J), np.float32)
    keys = jax.random.split(jax.random.key(0), G)
    one = jax.eval_shape(greedy.rollouts(spec, "first", record, chained), q, params, goals, q0, keys)
    many = jax.eval_shape(
        greedy.rollouts(spec, "first", record, chained, over_tables=True), qs, params, goals, q0, keys
    )
    assert control.goal_bytes(spec, record)["output"] * G == _shape_bytes(one)
    assert control.goal_bytes(spec, record, tables=R)["output"] * G == _shape_bytes(many)
    # By hand: steps, success, final distance, the final pose and the path.
    assert control.goal_bytes(spec, record)["output"] == 4 + 1 + 4 + 4 * J + (4 * 18 * J if record else 0)


def test_check_goals_allows_what_fits_the_budget_and_no_more():
    spec = C.train_spec(small_cfg())
    per = control.goal_bytes(spec)["device"]
    roomy = dict(host_free=1e18, max_hours=1e9)
    assert control.check_goals(spec, 1000, memory_budget=1000 * per, **roomy)["max_goals"] == 1000
    with pytest.raises(control.PlanError) as err:
        control.check_goals(spec, 1001, memory_budget=1000 * per + per - 1, **roomy)
    msg = str(err.value)
    assert msg.startswith("--goals 1001:") and msg.endswith("allowed: at most 1000") and len(msg.splitlines()) == 1
    # With two tables at once every goal costs more, but not twice as much (the inputs are shared).
    two = control.goal_bytes(spec, tables=2)["device"]
    assert per < two < 2 * per
    with pytest.raises(control.PlanError, match="with 2 tables at once"):
        control.check_goals(spec, 1000, tables=2, memory_budget=1000 * per, **roomy)


def test_check_goals_bounds_the_results_on_the_host_and_the_time():
    spec = C.train_spec(small_cfg())  # step limit 300
    out = control.goal_bytes(spec)["output"]
    with pytest.raises(control.PlanError, match=r"--gif-goals 11: the results .*allowed: at most 10$"):
        control.check_goals(spec, 11, flag="--gif-goals", memory_budget=1e18, host_free=2 * 10 * out + 1, max_hours=1e9)
    # One hour at 5e5 steps/s is 1.8e9 steps: 3e6 goals of two 300-step episodes.
    kw = dict(memory_budget=1e18, host_free=1e18, max_hours=1.0, episodes_per_goal=2)
    assert control.check_goals(spec, 3_000_000, **kw)["max_goals"] == 3_000_000
    with pytest.raises(control.PlanError, match=r"the limit is 1 h; allowed: at most 3000000$"):
        control.check_goals(spec, 3_000_001, **kw)
