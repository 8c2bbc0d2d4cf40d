"""Annulus goals out of the robot's reach are refused before any work, in
one line naming the goal keys and the reach; goals of a joint
configuration (reachable by construction) never are; every shipped config
still validates."""

from pathlib import Path

import numpy as np
import pytest
from builders import smoke

from dmarl_jax import config as C
from dmarl_jax.config.reach import goal_gap, max_reach, reach_geometry
from dmarl_jax.core import kinematics

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = sorted((ROOT / "configs").glob("*.toml")) + sorted((ROOT / "dmarl_jax" / "configs").glob("*.toml"))
# The paper's planar arm: links 8.625 + 8.625 + 6.125 = 23.375 long.
PLANAR_REACH = 23.375
# The SCARA: two horizontal links of 20, a vertical stroke of d4_max = 2.
SCARA_RADIAL, SCARA_STROKE = 40.0, 2.0


def annulus(robot="planar_3link", **env):
    return {"robot": {"name": robot}, "env": {"goal": "annulus", "goal_r_low": 10.0, **env}}


def refusal(raw, source="g.toml") -> str:
    with pytest.raises(C.ConfigError) as err:
        C.validate(raw, source)
    msg = str(err.value)
    assert msg.startswith(f"{source}: ") and "\n" not in msg and len(msg) < 400
    return msg


def test_an_annulus_beyond_the_planar_arm_is_refused_with_its_reach():
    msg = refusal(annulus(goal_r_high=30.0))
    assert "annulus goals out of reach: at env.goal_r_high = 30 a goal lies 6.625" in msg  # 30 - 23.375
    assert f"{PLANAR_REACH:g} from its base axis" in msg and "env.tolerance = 1" in msg
    assert f"allowed: env.goal_r_high <= {PLANAR_REACH + 1:g}" in msg
    # The paper's annulus ends at the reach: accepted, and so is one tolerance beyond.
    C.validate(annulus(goal_r_high=PLANAR_REACH))
    C.validate(annulus(goal_r_high=PLANAR_REACH + 1.0))


def test_the_tolerance_decides_near_the_reach():
    assert "a goal lies 0.625" in refusal(annulus(goal_r_high=24.0, tolerance=0.5))
    C.validate(annulus(goal_r_high=24.0, tolerance=0.7))


def test_a_scara_goal_radius_beyond_40_is_refused():
    msg = refusal(annulus("scara", goal_r_low=20.0, goal_r_high=41.5))
    assert f"{SCARA_RADIAL:g} from its base axis" in msg and "a goal lies 1.5" in msg
    assert f"allowed: env.goal_r_high <= {SCARA_RADIAL + 1:g}" in msg
    C.validate(annulus("scara", goal_r_low=20.0, goal_r_high=41.0))  # 1 beyond: within the tolerance
    # Its 3-D reach bound (42, the stroke included) would have let 41.5 pass.
    assert max_reach(C.validate({"robot": {"name": "scara"}})) == SCARA_RADIAL + SCARA_STROKE


def test_a_goal_height_out_of_the_stroke_is_refused():
    msg = refusal(annulus("scara", goal_r_low=20.0, goal_r_high=38.0, goal_z=10.0))
    assert "env.goal_z = 10" in msg and f"{SCARA_STROKE:g} from its base plane" in msg
    assert f"allowed: |env.goal_z| <= {SCARA_STROKE + 1:g}" in msg
    C.validate(annulus("scara", goal_r_low=20.0, goal_r_high=38.0, goal_z=-2.0))
    msg = refusal(annulus(goal_r_high=20.0, goal_z=1.5))  # the planar arm has no height at all
    assert "env.goal_z = 1.5" in msg and "0 from its base plane" in msg


def test_joint_goals_are_never_refused_for_reach():
    # The annulus keys (defaults 20 to 38, beyond the planar arm) are unused.
    cfg = C.validate({"env": {"goal": "joints", "goal_r_high": 38.0, "goal_z": 10.0}})
    assert goal_gap(cfg) is None


def test_sweeps_and_sets_name_the_setting_out_of_reach():
    msg = refusal({**annulus(goal_r_high=20.0), "sweep": {"grid": {"env.goal_r_high": [20.0, 30.0]}}})
    assert "sweep setting 1 (env.goal_r_high=30.0): annulus goals out of reach" in msg
    # Shorter links shrink the reach under the annulus's 23.375.
    msg = refusal(
        {
            **annulus(goal_r_high=PLANAR_REACH),
            "sweep": {"grid": {"robot.lengths": [[8.625, 8.625, 6.125], [5.0, 5.0, 5.0]]}},
        }
    )
    assert "sweep setting 1 (robot.lengths=[5.0, 5.0, 5.0])" in msg and "at most 15 from its base" in msg
    with pytest.raises(C.ConfigError, match=r"^--set env.goal_r_high: annulus goals out of reach"):
        C.apply_sets(smoke(), C.parse_sets(["env.goal_r_high=30"]))


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_shipped_config_validates(path):
    cfg = C.load(path)
    gaps = goal_gap(cfg)
    assert gaps is None or gaps[0] == 0.0  # every shipped annulus lies within reach


@pytest.mark.parametrize(
    "robot",
    [
        {"name": "planar_3link"},
        {"name": "planar_chain", "n_links": 5, "lengths": [3.0, 1.0, 4.0, 1.0, 5.0]},
        {"name": "scara", "d4_max": 3.5},
        {"name": "puma560"},
        {
            "name": "dh",
            "joint_types": "RPR",
            "a": [1.0, 0.5, 2.0],
            "alpha": [0.3, -1.2, 0.0],
            "d": [0.2, 0.0, -0.7],
            "theta": [0.0, 0.4, 0.0],
            "lower": [-3.0, -1.5, -3.0],
            "upper": [3.0, 2.0, 3.0],
        },
    ],
)
def test_the_reach_bounds_hold_for_every_pose(robot):
    """Forward kinematics of random poses within the limits never passes
    reach_geometry's bounds (distance from the base, from its z axis,
    |height|)."""
    cfg = C.validate({"robot": robot})
    reach, radial, height = reach_geometry(cfg)
    r = C.make_robot(cfg)
    lo, hi = np.asarray(r.lower), np.asarray(r.upper)
    q = lo + np.random.default_rng(0).uniform(size=(4096, len(lo))) * (hi - lo)
    q = np.concatenate([q, np.broadcast_to(lo, (1, len(lo))), np.broadcast_to(hi, (1, len(lo)))])
    p = np.asarray(kinematics.end_effector_position(r, q), np.float64)
    slack = 1e-5 * reach
    assert np.linalg.norm(p, axis=-1).max() <= reach + slack
    assert np.hypot(p[:, 0], p[:, 1]).max() <= radial + slack
    assert np.abs(p[:, 2]).max() <= height + slack
