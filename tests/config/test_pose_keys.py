"""The tool and pose-goal keys: robot.tool, env.goal = "pose",
env.angle_tolerance and env.angle_scale reach the run, and every misuse is
refused in one line naming the key."""

import jax
import numpy as np
import pytest

from dmarl_jax import config as C, sweep
from dmarl_jax.core import robots
from dmarl_jax.core.kinematics import end_effector_position
from dmarl_jax.engine import store

PUMA = {"robot": {"name": "puma560"}}
POSE = {"robot": {"name": "puma560", "tool": [0.0, 0.0, 0.1]}, "env": {"goal": "pose", "tolerance": 0.02}}


def _refused(raw, *pieces):
    with pytest.raises(C.ConfigError) as err:
        C.validate(raw, "api")
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith("api: "), msg
    for p in pieces:
        assert p in msg, msg
    return msg


def test_the_keys_reach_the_robot_the_spec_and_the_params():
    cfg = C.validate({**POSE, "env": {**POSE["env"], "angle_tolerance": 0.3, "angle_scale": 0.05}})
    spec, p = C.train_spec(cfg), C.params(cfg)
    assert spec.env.goal_mode == "pose" and spec.env.goal_size == 12
    assert spec.table_shape == (6, 729, 5)
    np.testing.assert_array_equal(np.asarray(p.env.robot.tool), np.float32([0.0, 0.0, 0.1]))
    assert float(p.env.angle_tolerance) == pytest.approx(0.3) and float(p.env.angle_scale) == pytest.approx(0.05)
    home = np.asarray(end_effector_position(C.make_robot(cfg), np.zeros(6, np.float32)))
    np.testing.assert_allclose(home, [0.4521, -0.15005, 1.2036], atol=1e-5)
    # Without the key: no tool, and the robot of robots.puma560().
    plain = C.make_robot(C.validate(PUMA))
    assert plain.tool is None
    for a, b in zip(jax.tree.leaves(plain), jax.tree.leaves(robots.puma560())):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_a_dh_robot_takes_a_tool_and_pose_goals():
    raw = {
        "robot": {
            "name": "dh",
            "joint_types": "RRR",
            "a": [1.0, 1.0, 0.0],
            "alpha": [0.5, -0.5, 0.0],
            "d": [0.0, 0.0, 0.0],
            "theta": [0.0, 0.0, 0.0],
            "tool": [0.0, 0.0, 0.5],
        },
        "env": {"goal": "pose"},
    }
    cfg = C.validate(raw)
    assert C.train_spec(cfg).env.n_states == 729


@pytest.mark.parametrize("tool", [[0.0, 0.1], [0.0, 0.0, 0.1, 0.0], [0.1]])
def test_a_tool_must_have_three_entries(tool):
    _refused({"robot": {"name": "puma560", "tool": tool}}, "robot.tool", "three")


@pytest.mark.parametrize("name", ["planar_3link", "planar_chain", "scara"])
def test_a_tool_applies_to_puma560_and_dh_only(name):
    _refused({"robot": {"name": name, "tool": [0.0, 0.0, 0.1]}}, "robot.tool", "puma560", "dh", repr(name))


@pytest.mark.parametrize("name", ["planar_3link", "scara"])
def test_pose_goals_need_a_robot_with_a_3d_orientation(name):
    _refused({"robot": {"name": name}, "env": {"goal": "pose"}}, "env.goal", "pose", "puma560", "dh", repr(name))


@pytest.mark.parametrize(
    "key, value", [("angle_tolerance", -0.1), ("angle_tolerance", 3.5), ("angle_scale", 0.0), ("angle_scale", -1.0)]
)
def test_angle_keys_are_bounded(key, value):
    _refused({**POSE, "env": {**POSE["env"], key: value}}, f"env.{key}")


def test_the_continuous_observation_takes_pose_goals():
    cfg = C.validate({**POSE, "observation": {"kind": "continuous"}})
    assert C.env_spec(cfg).observation == "continuous" and C.env_spec(cfg).goal_mode == "pose"


def test_the_table_size_guard_counts_the_729_goal_indices():
    """Centralized with 3 bins on every joint: 729 x 3^6 x 5^6 entries; with
    the position's 27 goal indices it would be 27 times fewer."""
    _refused(
        {**POSE, "agent": {"architecture": "centralized"}, "observation": {"joint_bins": 3}},
        "agent.architecture",
        f"{729 * 3**6:,} states x {5**6:,} actions",
        "GiB",
    )
    # Goal index only: 729 x 5^6 entries fit.
    cfg = C.validate({**POSE, "agent": {"architecture": "centralized"}})
    assert C.table_entries(cfg) == 729 * 5**6
    assert C.table_entries(C.validate(POSE)) == 6 * 729 * 5


def _flat(cfg: dict) -> dict:
    return {f"{s}.{k}": v for s, sec in cfg.items() if isinstance(sec, dict) for k, v in sec.items()}


def test_the_tuned_pose_protocol_keeps_the_pose_task():
    base, tuned = _flat(C.load("puma560_pose")), _flat(C.load("puma560_pose_tuned"))
    task = [k for k in base if k.split(".")[0] in ("robot", "env")]
    task += ["experiment.episodes", "actions.increments", "metrics.definition", "reward.kind"]
    assert {k: (base[k], tuned[k]) for k in task if base[k] != tuned[k]} == {}
    assert base["env.goal"] == "pose" and base["robot.tool"] == [0.0, 0.0, 0.1]


@pytest.mark.parametrize("name", ["puma560_pose", "puma560_pose_tuned"])
def test_the_pose_configs_run_through_the_sweep_cli(name, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    sets = ["experiment.restarts=2", "experiment.episodes=2", "env.max_steps=30"]
    argv = ["--config", name, *[x for s in sets for x in ("--set", s)], "--out", "out", "--quiet"]
    assert sweep.main(argv) == 0
    loaded = store.load(tmp_path / "out")
    assert loaded["arrays"][f"{name}.steps"].shape[1:] == (2, 2)
