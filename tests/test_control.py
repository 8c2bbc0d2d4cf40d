"""The learned controller: greedy actions, reaching goals with trained
tables, save/load round trip, and the CLI as a user runs it."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import jax
import jax.numpy as jnp

from dmarl_jax import config as C, control

ROOT = Path(__file__).resolve().parents[1]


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


def test_greedy_actions_first_max_and_random_ties():
    q = jnp.asarray([[[0.0, 3.0, 3.0, 1.0]], [[-1.0, -1.0, -1.0, -1.0]]], jnp.float32)  # [J=2, S=1, A=4]
    obs = jnp.zeros(2, jnp.int32)
    assert control.greedy_actions(q, obs).tolist() == [1, 0]  # first of the maxima
    words = jax.random.bits(jax.random.key(0), (256, 2), jnp.uint32)
    picks = np.asarray(jax.vmap(lambda w: control.greedy_actions(q, obs, "random", w))(words))
    assert set(picks[:, 0].tolist()) == {1, 2}  # only maximal actions, both of them
    assert set(picks[:, 1].tolist()) == {0, 1, 2, 3}
    with pytest.raises(ValueError, match="tie_break"):
        control.greedy_actions(q, obs, "last")


def test_select_restart_prefers_final_success_then_steps():
    success = np.array([[1] * 10, [1] * 10, [0] * 5 + [1] * 5], bool)
    steps = np.array([[50] * 10, [30] * 10, [10] * 10])
    assert control.select_restart(success, steps) == 1


def test_goal_within_tolerance_takes_no_step():
    cfg = small_cfg()
    ctrl = control.Controller(cfg, np.zeros((3, 27, 5), np.float32))
    home = ctrl.params.robot.home
    from dmarl_jax.kinematics import position_single

    goal = np.asarray(position_single(ctrl.params.robot, home))[None] + np.float32([[0.5, 0, 0]])
    out = control.evaluate(ctrl, goal)
    assert out.steps.tolist() == [0] and out.success.tolist() == [True]


@pytest.fixture(scope="module")
def trained():
    ctrl, res = control.train(small_cfg())
    return ctrl, res


def test_trained_controller_reaches_goals_and_round_trips(tmp_path, trained):
    ctrl, res = trained
    assert ctrl.q_tables.shape == (3, 27, 5)
    np.testing.assert_array_equal(ctrl.q_tables, res.arrays["q_tables"][0, ctrl.info["restart"]])
    goals = control.sample_goals(ctrl.spec, ctrl.params, jax.random.key(11), 40)
    out = control.evaluate(ctrl, goals)
    assert out.success.mean() >= 0.7, out.success.mean()
    assert np.all(out.steps[out.success] <= 300) and np.all(out.final_distance[out.success] <= 1.0)
    # The greedy policy of untrained tables does much worse: the tables carry what was learned.
    blank = control.evaluate(control.Controller(ctrl.cfg, np.zeros_like(ctrl.q_tables)), goals)
    assert blank.success.mean() < out.success.mean()

    path = ctrl.save(tmp_path / "ctl.npz")
    back = control.Controller.load(path)
    np.testing.assert_array_equal(back.q_tables, ctrl.q_tables)
    assert back.cfg == ctrl.cfg and back.info == ctrl.info
    again = control.evaluate(back, goals)
    for a, b in zip(out, again):
        np.testing.assert_array_equal(a, b)


def test_evaluate_tables_matches_each_controller(trained):
    ctrl, res = trained
    tables = res.arrays["q_tables"][0][:3]
    goals = control.sample_goals(ctrl.spec, ctrl.params, jax.random.key(11), 40)
    many = control.evaluate_tables(ctrl.cfg, tables, goals)
    chained = control.evaluate_tables(ctrl.cfg, tables, goals, chained=True)
    assert many.success.shape == chained.success.shape == (3, 40)
    for r in range(3):
        one = control.Controller(ctrl.cfg, tables[r])
        np.testing.assert_array_equal(many.steps[r], control.evaluate(one, goals).steps)
        np.testing.assert_array_equal(chained.steps[r], control.follow(one, goals, record=False).steps)


def test_follow_chains_goals_and_records_paths(trained):
    ctrl, _ = trained
    goals = control.sample_goals(ctrl.spec, ctrl.params, jax.random.key(5), 3)
    run = control.follow(ctrl, goals, record=True)
    assert run.path.shape == (3, 301, 3)
    for i in range(3):
        n = int(run.steps[i])
        assert not np.isnan(run.path[i, : n + 1]).any() and np.isnan(run.path[i, n + 1:]).all()
        np.testing.assert_array_equal(run.path[i, n], run.q_final[i])
        if i:  # each episode starts where the last one ended
            np.testing.assert_array_equal(run.path[i, 0], run.q_final[i - 1])


def test_load_rejects_other_files(tmp_path):
    bad = tmp_path / "bad.npz"
    np.savez(bad, q_tables=np.zeros((3, 27, 5)))
    with pytest.raises(ValueError, match="not a dmarl_jax controller"):
        control.Controller.load(bad)


def test_train_rejects_a_sweep():
    cfg = C.validate({**small_cfg(), "sweep": {"grid": {"agent.alpha": [0.1, 0.2]}}})
    with pytest.raises(ValueError, match="one setting"):
        control.train(cfg)


def run_cli(*args):
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    return subprocess.run([sys.executable, "-m", "dmarl_jax.control", *args], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=300)


def report_lines(text):
    return [line for line in text.splitlines() if line.startswith(("each goal", "goals in a row"))]


def test_cli_trains_saves_animates_and_loads(tmp_path, capsys, trained):
    cfg_path = tmp_path / "ctl.toml"
    cfg_path.write_text(C.dumps(small_cfg()))
    saved, gif = tmp_path / "ctl.npz", tmp_path / "arm.gif"
    p = run_cli("--config", str(cfg_path), "--set", "experiment.restarts=1", "--goals", "40",
                "--save", str(saved), "--gif", str(gif), "--gif-goals", "1", "--gif-frames", "4")
    assert p.returncode == 0, p.stderr
    assert "kept restart" in p.stdout and saved.is_file()
    lines = report_lines(p.stdout)
    assert len(lines) == 2 and all("/40)" in line for line in lines)
    assert gif.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    # Loading what the CLI saved, here in-process: the same goals (same --seed), the same report.
    assert control.main(["--load", str(saved), "--goals", "40"]) == 0
    assert report_lines(capsys.readouterr().out) == lines


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert control.main(["--load", str(tmp_path / "missing.npz")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and len(err.strip().splitlines()) == 1
    bad = tmp_path / "bad.toml"
    bad.write_text("[agent]\nalpah = 0.3\n")
    assert control.main(["--config", str(bad)]) == 2
    assert "did you mean 'alpha'" in capsys.readouterr().err
