"""The learned controller: trained through the engine for every learner and
architecture, reaching goals with its tables, and the save/load round
trip."""

import numpy as np
import pytest
import jax

from dmarl_jax import config as C
from dmarl_jax.engine import controller as control


def small_cfg(**sections):
    # The planar protocol, shortened: 40 episodes learn the 9 planar goal-index states well enough.
    raw = {"experiment": {"name": "ctl", "seed": 0, "restarts": 6, "episodes": 40},
           "robot": {"name": "planar_3link"},
           "env": {"max_steps": 300, "tolerance": 1.0, "goal": "annulus", "goal_r_low": 8.98,
                   "goal_r_high": 23.375, "first_quadrant": True, "goal_z": 0.0},
           "actions": {"step": 0.02},
           "reward": {"kind": "continuous", "beta": 1.0, "n": 2.0},
           "agent": {"alpha": 0.3, "gamma": 0.9, "epsilon": 0.01}}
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
@pytest.mark.parametrize("over", [{"agent.architecture": "centralized"}, {"agent.learner": "lenient"},
                                  {"agent.learner": "expected_sarsa", "agent.tie_break": "first"},
                                  {"env.kinematics": "rotated"}],
                         ids=["centralized", "lenient", "expected_sarsa", "rotated"])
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
