"""Whole training runs of the library against the plain-NumPy reference.

Each case is a tiny config that runs in milliseconds once compiled; the
reference (``tests/numpy_reference.py``) replays the same random words. The
joint trajectory of every episode must match bit for bit: the joints only go
through float32 multiply, add, clip and fmod, which are correctly rounded in
both programs, so equal trajectories mean equal actions. Episode lengths and
successes must match exactly; returns, distances, goals and Q tables to a
float32 tolerance, since XLA's sin/cos differ from NumPy's in the last ulps.

Those ulps could in principle flip a discrete decision (a sign of the goal
error, the tolerance test, an exploration draw, a near-tie of Q values). The
seeds below were chosen with every such decision far from its threshold, and
the reference reports its closest calls (``margins``), so a case that turns
unstable fails with that message rather than as a mismatch.
"""

import jax
import numpy as np
import numpy_reference as ref
import pytest

from dmarl_jax import config, train

# Margins above these are far beyond the float32 rounding of the positions
# (~1e-6 at a reach of 40) and of epsilon or Q (relative ~1e-6).
MIN_MARGINS = {
    "goal_index": 1e-4,
    "tolerance": 1e-4,
    "angle_tolerance": 1e-4,
    "explore": 1e-5,
    "tie": 1e-5,
    "leniency": 1e-5,
}

CASES = {
    # Paper arm, link-orientation bins, eq. (4)/(5), decaying epsilon and
    # alpha; steps of up to 0.6 rad so joints wrap within an episode.
    "planar_absolute_bins_continuous": (
        {
            "experiment": {"episodes": 6},
            "env": {"max_steps": 30, "tolerance": 2.0},
            "observation": {"joint_bins": 4, "angle": "absolute"},
            "actions": {"step": 0.3},
            "agent": {"epsilon": 0.2, "epsilon_decay": 0.9, "epsilon_min": 0.05, "alpha_decay": 0.95, "gamma": 0.95},
        },
        (0, 2),
        ("explored", "informed_greedy", "limited"),
    ),
    # SCARA with the authors' reward (elbow penalty, elbow >= 0 to succeed),
    # first-quadrant annulus goals, a prismatic joint binned over its range.
    "scara_authors_annulus": (
        {
            "experiment": {"episodes": 6},
            "robot": {"name": "scara"},
            "env": {"max_steps": 30, "tolerance": 4.0, "goal": "annulus", "first_quadrant": True},
            "reward": {"kind": "authors", "goal_beta": 1e8, "epsilon": 0.5},
            "observation": {"joint_bins": 2, "angle": "relative"},
            "actions": {"step": [0.1, 0.1, 0.1, 0.5]},
            "agent": {"epsilon": 0.1, "epsilon_decay": 0.99},
        },
        (2, 4, 5),
        ("explored", "informed_greedy", "elbow_blocked", "limited"),
    ),
    # Clipped 4-link chain, discrete reward, Q-learning, episodes continuing
    # from the last pose, a dead zone in the reaching index.
    "chain_discrete_q_learning_continue": (
        {
            "experiment": {"episodes": 8},
            "robot": {"name": "planar_chain", "n_links": 4, "joints": "clipped"},
            "env": {"max_steps": 25, "tolerance": 2.5, "start": "continue"},
            "reward": {"kind": "discrete", "step_value": -0.1},
            "observation": {"joint_bins": 3, "angle": "relative", "dead_zone": 0.5},
            "actions": {"step": 0.2, "increments": [-1.0, 0.0, 1.0]},
            "agent": {"learner": "q_learning", "epsilon": 0.3, "epsilon_decay": 0.8, "alpha": 0.5, "gamma": 0.9},
        },
        (0, 2),
        ("explored", "informed_greedy", "limited"),
    ),
    # Goal index only, hysteretic rates, split goal/step betas, eq. (5) epsilon,
    # a goal box and an optimistic q_init.
    "planar_hysteretic_goal_box": (
        {
            "experiment": {"episodes": 6},
            "env": {
                "max_steps": 30,
                "tolerance": 2.0,
                "goal_q_low": [-1.0, -1.0, -1.0],
                "goal_q_high": [1.0, 1.0, 1.0],
            },
            "reward": {"beta": 0.01, "epsilon": 1.0, "goal_beta": 10.0},
            "actions": {"step": 0.3},
            "agent": {"learner": "hysteretic", "alpha": 0.4, "alpha_neg": 0.05, "epsilon": 0.1, "q_init": 1.0},
        },
        (0, 2),
        ("explored", "informed_greedy", "limited"),
    ),
    # Expected SARSA with the first-action tie-break (MATLAB's max).
    "planar_expected_sarsa_first_ties": (
        {
            "experiment": {"episodes": 6},
            "env": {"max_steps": 30, "tolerance": 2.0},
            "observation": {"joint_bins": 2, "angle": "absolute"},
            "actions": {"step": 0.3},
            "agent": {
                "learner": "expected_sarsa",
                "tie_break": "first",
                "epsilon": 0.2,
                "epsilon_decay": 0.9,
                "gamma": 0.9,
            },
        },
        (0, 1),
        ("explored", "informed_greedy", "tie_to_first"),
    ),
    # Hysteretic Q-learning: the max target, alpha_neg for negative errors.
    "planar_hysteretic_q": (
        {
            "experiment": {"episodes": 6},
            "env": {"max_steps": 30, "tolerance": 2.0},
            "observation": {"joint_bins": 2, "angle": "relative"},
            "actions": {"step": 0.3},
            "agent": {"learner": "hysteretic_q", "alpha": 0.4, "alpha_neg": 0.05, "epsilon": 0.15, "gamma": 0.9},
        },
        (0, 1),
        ("explored", "informed_greedy", "negative_rate"),
    ),
    # Lenient learner with partial leniency (k T from 1 down), cooling fast.
    "planar_lenient_partial": (
        {
            "experiment": {"episodes": 6},
            "env": {"max_steps": 30, "tolerance": 2.0},
            "observation": {"joint_bins": 2, "angle": "absolute"},
            "actions": {"step": 0.3},
            "agent": {
                "learner": "lenient",
                "lenient_t0": 0.5,
                "lenient_k": 2.0,
                "lenient_decay": 0.8,
                "epsilon": 0.15,
                "gamma": 0.9,
                "q_init": 1.0,
            },
        },
        (0, 1),
        ("explored", "informed_greedy", "forgiven", "applied_negative"),
    ),
    # One centralized table over the product state and the joint action.
    "planar_centralized_sarsa": (
        {
            "experiment": {"episodes": 6},
            "env": {"max_steps": 30, "tolerance": 2.0},
            "observation": {"joint_bins": 2, "angle": "absolute"},
            "actions": {"step": 0.3, "increments": [-1.0, 0.0, 1.0]},
            "agent": {"architecture": "centralized", "epsilon": 0.3, "gamma": 0.9},
        },
        (0, 1),
        ("explored", "informed_greedy"),
    ),
    # The SCARA centralized, the authors' reward and bootstrap at the goal,
    # shaping with gamma_s unlike gamma, Q-learning.
    "scara_centralized_authors_bootstrap_shaping": (
        {
            "experiment": {"episodes": 6},
            "robot": {"name": "scara"},
            "env": {"max_steps": 40, "tolerance": 6.0, "goal": "annulus", "first_quadrant": True},
            "reward": {
                "kind": "authors",
                "goal_beta": 100.0,
                "shaping": True,
                "shaping_beta": 0.5,
                "shaping_gamma": 0.7,
            },
            "actions": {"step": [0.1, 0.1, 0.1, 0.5], "increments": [-1.0, 0.0, 1.0]},
            "agent": {
                "architecture": "centralized",
                "learner": "q_learning",
                "bootstrap_terminal": True,
                "epsilon": 0.2,
            },
        },
        (1, 2),
        ("explored", "goal_bootstrap", "shaped"),
    ),
    # A two-link clipped chain, discrete reward with shaping (Q values then
    # carry sin/cos rounding), first-action ties, episodes continuing.
    "chain_discrete_shaping_first": (
        {
            "experiment": {"episodes": 8},
            "robot": {"name": "planar_chain", "n_links": 2, "joints": "clipped"},
            "env": {"max_steps": 25, "tolerance": 2.5, "start": "continue"},
            "reward": {"kind": "discrete", "step_value": -0.1, "shaping": True, "shaping_n": 2.0, "shaping_beta": 0.01},
            "observation": {"joint_bins": 3, "angle": "relative"},
            "actions": {"step": 0.2, "increments": [-1.0, 0.0, 1.0]},
            "agent": {"tie_break": "first", "epsilon": 0.3, "epsilon_decay": 0.8, "alpha": 0.5, "gamma": 0.9},
        },
        (0, 1),
        ("explored", "informed_greedy", "tie_to_first", "shaped", "limited"),
    ),
    # The PUMA 560 in 3D: a standard DH table with twists, clipped limits,
    # goals from a joint box, bins on the shoulder and the elbow only.
    "puma_bins_shoulder_elbow": (
        {
            "experiment": {"episodes": 6},
            "robot": {"name": "puma560"},
            "env": {
                "max_steps": 30,
                "tolerance": 0.15,
                "goal": "joints",
                "goal_q_low": [-0.8, -0.8, -0.8, 0.0, 0.0, 0.0],
                "goal_q_high": [0.8, 0.8, 0.8, 0.0, 0.0, 0.0],
            },
            "observation": {"joint_bins": [0, 3, 3, 0, 0, 0], "angle": "relative"},
            "actions": {"step": 0.05},
            "agent": {"epsilon": 0.2, "gamma": 0.9},
        },
        (0, 1),
        ("explored", "informed_greedy"),
    ),
    # A dh table of an RRP arm with twists and a prismatic joint, wrapping
    # revolute joints.
    "dh_rrp_continuous": (
        {
            "experiment": {"episodes": 6},
            "robot": {
                "name": "dh",
                "joint_types": "RRP",
                "a": [1.0, 0.8, 0.0],
                "alpha": [0.5, -0.7, 0.0],
                "d": [0.3, 0.0, 0.1],
                "theta": [0.0, 0.4, 0.0],
                "lower": [-3.0, -3.0, 0.0],
                "upper": [3.0, 3.0, 0.6],
                "home": [0.0, 0.0, 0.3],
                "joints": "continuous",
            },
            "env": {"max_steps": 30, "tolerance": 0.25, "goal": "joints"},
            "observation": {"joint_bins": 2, "angle": "absolute"},
            "actions": {"step": 0.15},
            "agent": {"epsilon": 0.2, "gamma": 0.9},
        },
        (0, 1),
        ("explored", "informed_greedy", "limited"),
    ),
    # Pose goals on the PUMA 560 with a tool point: 27 x 27 reaching indices
    # (the rotation vector's signs in the tool frame), success within both
    # tolerances, the continuous reward and the shaping of the combined
    # distance; the reference's kinematics and rotations in float64.
    "puma_tool_pose_goals": (
        {
            "experiment": {"episodes": 6},
            "robot": {"name": "puma560", "tool": [0.0, 0.02, 0.1]},
            "env": {
                "max_steps": 40,
                "tolerance": 0.1,
                "angle_tolerance": 0.5,
                "angle_scale": 0.2,
                "goal": "pose",
                "goal_q_low": [-0.3, -0.3, -0.3, -0.4, -0.4, -0.4],
                "goal_q_high": [0.3, 0.3, 0.3, 0.4, 0.4, 0.4],
            },
            "observation": {"joint_bins": [0, 2, 2, 0, 0, 2], "dead_zone": 0.01},
            "reward": {"shaping": True},
            "actions": {"step": 0.04},
            "agent": {"learner": "q_learning", "epsilon": 0.2, "gamma": 0.5},
        },
        (11, 21),
        ("explored", "informed_greedy", "shaped"),
    ),
}

# The rotated kinematics (env.kinematics = "rotated") against the same exact
# reference: every decision the same, positions within the tolerances below
# (wrapping, clipped and prismatic joints, continued episodes).
for _name in (
    "planar_absolute_bins_continuous",
    "scara_authors_annulus",
    "chain_discrete_q_learning_continue",
    "puma_tool_pose_goals",
):
    _raw, _seeds, _required = CASES[_name]
    CASES[f"{_name}_rotated"] = ({**_raw, "env": {**_raw["env"], "kinematics": "rotated"}}, _seeds, _required)


def _library(cfg, seeds, trace_episodes):
    """[(key, TrainResult as NumPy)] of one compiled run per seed."""
    spec = config.train_spec(cfg, trace_episodes=trace_episodes, return_q=True)
    run = jax.jit(train.make_train(spec))
    params = config.params(cfg)
    return [(key, jax.tree.map(np.asarray, run(key, params))) for key in (jax.random.key(s) for s in seeds)]


def _assert_stable(r: ref.ReferenceResult, label: str):
    """No discrete decision of the run lies within rounding of its threshold."""
    close = {k: v for k, v in r.margins.items() if v < MIN_MARGINS[k]}
    assert not close, f"{label}: a decision lies within rounding of its threshold {close}; pick another seed"


def _actions_from_path(path: np.ndarray, cfg: dict) -> np.ndarray:
    """[T, J] actions the library took, read off its joint path [T + 1, J]
    (the increment each joint moved by); -1 where a wrap or a clip to a
    limit hides which action it was."""
    robot = ref.robot_from_config(cfg)
    inc = np.atleast_1d(np.asarray(cfg["actions"]["increments"], np.float64))
    step = np.broadcast_to(np.asarray(cfg["actions"]["step"], np.float64), (robot.n_joints,))
    moved = np.diff(path.astype(np.float64), axis=0) / step
    k = np.argmin(np.abs(moved[..., None] - inc), axis=-1)
    after = path[1:]
    at_limit = ~robot.wrap & ((after <= robot.lower) | (after >= robot.upper))
    hidden = (np.abs(moved - inc[k]) > 1e-3) | at_limit
    return np.where(hidden, -1, k)


def _assert_same_run(out: train.TrainResult, r: ref.ReferenceResult, cfg: dict, label: str):
    np.testing.assert_array_equal(out.steps, r.steps, err_msg=label)
    np.testing.assert_array_equal(out.success, r.success, err_msg=label)
    assert int(out.total_steps) == r.total_steps, label
    visible = 0
    for e, traj in enumerate(r.trajectories):
        path = out.trace_q[e, : len(traj)]
        np.testing.assert_array_equal(path, traj, err_msg=f"{label} episode {e}")
        assert np.all(np.isnan(out.trace_q[e, len(traj) :])), f"{label} episode {e}"
        acts = _actions_from_path(path, cfg)
        seen = acts >= 0
        np.testing.assert_array_equal(acts[seen], r.actions[e][seen], err_msg=f"{label} episode {e}")
        visible += seen.mean() / len(r.trajectories)
    # Limits hide some actions (SCARA's d4 starts at its upper limit), but
    # most of the sequence is compared directly.
    assert visible > 0.6, (label, visible)
    np.testing.assert_allclose(out.trace_goal, r.goals, rtol=0, atol=1e-4, err_msg=label)
    np.testing.assert_allclose(out.returns, r.returns, rtol=1e-4, atol=1e-4, err_msg=label)
    np.testing.assert_allclose(out.final_distance, r.final_distance, rtol=1e-4, atol=1e-4, err_msg=label)
    np.testing.assert_allclose(out.start_distance, r.start_distance, rtol=1e-4, atol=1e-4, err_msg=label)
    scale = max(float(np.max(np.abs(r.q_tables))), 1.0)
    np.testing.assert_allclose(out.q_tables, r.q_tables, rtol=1e-4, atol=1e-5 * scale, err_msg=label)


@pytest.mark.parametrize("case", list(CASES))
def test_training_run_matches_numpy_reference(case):
    """Every episode of the library's run is the reference's, step by step."""
    raw, seeds, required = CASES[case]
    cfg = config.validate(raw, case)
    K = cfg["experiment"]["episodes"]
    successes = truncations = 0
    events = dict.fromkeys(required, 0)
    for key, out in _library(cfg, seeds, tuple(range(K))):
        r = ref.run_reference(cfg, np.asarray(jax.random.key_data(key)))
        label = f"{case} key {jax.random.key_data(key)}"
        _assert_stable(r, label)
        _assert_same_run(out, r, cfg, label)
        successes += int(r.success.sum())
        truncations += int((~r.success).sum())
        for name in events:
            events[name] += r.events[name]
    # Both episode endings (no bootstrap vs bootstrap) and the branches the
    # case is about must be exercised, or it could pass vacuously.
    assert successes > 0 and truncations > 0, (case, successes, truncations)
    assert all(events.values()), (case, events)
