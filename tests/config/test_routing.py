"""Every config key reaches its own fields of the TrainSpec and Params,
and no other: one row per key of the schema (and of [sweep]), written out
by hand, says what changing that key alone must change; every other leaf
stays bit-identical. A key missing from the table fails the test, except
a key that a reward kind or a learner declares in its own module: without
a row, it must reach the traced field of its own name and nothing else
(:func:`declared_rows`)."""

import dataclasses

import jax
import numpy as np
import pytest

from dmarl_jax import config as C
from dmarl_jax.agents import params as agent_params
from dmarl_jax.config import grids
from dmarl_jax.config.schema import SCHEMA
from dmarl_jax.core import rewards

_TASK = {
    "experiment": {"episodes": 4, "restarts": 2},
    "env": {"max_steps": 25, "tolerance": 3.0, "goal_r_low": 10.0, "goal_r_high": 20.0, "goal_z": 0.0},
    "observation": {"joint_bins": 4, "angle": "absolute"},
    "actions": {"step": 0.15},
    "agent": {"epsilon": 0.2},
}
#: The configs the rows change; goal_z is a number, so that no robot key
#: reaches it through the home pose.
BASES = {
    "planar": {**_TASK, "robot": {"name": "planar_3link"}},
    "chain": {**_TASK, "robot": {"name": "planar_chain", "n_links": 3}},
    "scara": {**_TASK, "robot": {"name": "scara"}},
    "dh": {
        **_TASK,
        "robot": {
            "name": "dh",
            "joint_types": "RRR",
            "a": [1.0, 1.0, 1.0],
            "alpha": [0.0, 0.0, 0.0],
            "d": [0.0, 0.0, 0.0],
            "theta": [0.0, 0.0, 0.0],
        },
    },
}

ROBOT = tuple(
    f"params.env.robot.{f}" for f in ("theta", "d", "a", "alpha", "prismatic", "lower", "upper", "wrap", "home")
)
#: A robot with another number of joints: every per-joint array.
JOINTS = {"spec.env.n_joints", *ROBOT, "params.env.step_size", "params.env.goal_q_low", "params.env.goal_q_high"}
R = "params.env.reward."
NOTHING: set = set()  # read by the engine or the report, not by a run

#: key -> (new value, the spec/params paths it must change, base).
ROWS = {
    "experiment.name": ("other", NOTHING, "planar"),
    "experiment.seed": (7, NOTHING, "planar"),
    "experiment.restarts": (3, NOTHING, "planar"),
    "experiment.episodes": (5, {"spec.episodes"}, "planar"),
    "robot.name": ("puma560", JOINTS, "planar"),
    "robot.n_links": (4, JOINTS, "chain"),
    "robot.lengths": ([8.0, 8.0, 6.0], {"params.env.robot.a"}, "planar"),
    "robot.joints": ("clipped", {"params.env.robot.wrap"}, "planar"),
    "robot.d4_max": (3.0, {"params.env.robot.upper", "params.env.robot.home", "params.env.goal_q_high"}, "scara"),
    "robot.joint_types": (
        "RRP",
        {
            "params.env.robot.prismatic",
            "params.env.robot.lower",
            "params.env.robot.upper",
            "params.env.robot.wrap",
            "params.env.goal_q_low",
            "params.env.goal_q_high",
        },
        "dh",
    ),
    "robot.a": ([1.0, 2.0, 1.0], {"params.env.robot.a"}, "dh"),
    "robot.alpha": ([0.0, 0.0, 0.5], {"params.env.robot.alpha"}, "dh"),
    "robot.d": ([0.0, 0.0, 0.5], {"params.env.robot.d"}, "dh"),
    "robot.theta": ([0.0, 0.0, 0.5], {"params.env.robot.theta"}, "dh"),
    "robot.lower": ([-1.0, -1.0, -1.0], {"params.env.robot.lower", "params.env.goal_q_low"}, "dh"),
    "robot.upper": ([1.0, 1.0, 1.0], {"params.env.robot.upper", "params.env.goal_q_high"}, "dh"),
    "robot.home": ([0.5, 0.0, 0.0], {"params.env.robot.home"}, "dh"),
    "robot.tool": ([0.0, 0.0, 0.5], {"params.env.robot.tool"}, "dh"),
    "env.max_steps": (30, {"spec.env.max_steps"}, "planar"),
    "env.tolerance": (2.0, {"params.env.tolerance"}, "planar"),
    "env.start": ("continue", {"spec.env.start"}, "planar"),
    "env.goal": ("annulus", {"spec.env.goal_mode"}, "planar"),
    "env.kinematics": ("rotated", {"spec.env.kinematics"}, "planar"),
    "env.goal_q_low": ([-1.0, -1.0, -1.0], {"params.env.goal_q_low"}, "planar"),
    "env.goal_q_high": ([1.0, 1.0, 1.0], {"params.env.goal_q_high"}, "planar"),
    "env.goal_r_low": (12.0, {"params.env.goal_r_low"}, "planar"),
    "env.goal_r_high": (22.0, {"params.env.goal_r_high"}, "planar"),
    "env.goal_phi_low": (-1.0, {"params.env.goal_phi_low"}, "planar"),
    "env.goal_phi_high": (1.0, {"params.env.goal_phi_high"}, "planar"),
    "env.first_quadrant": (True, {"spec.env.first_quadrant"}, "planar"),
    "env.goal_z": (1.5, {"params.env.goal_z"}, "planar"),
    "env.angle_tolerance": (0.3, {"params.env.angle_tolerance"}, "planar"),
    "env.angle_scale": (0.2, {"params.env.angle_scale"}, "planar"),
    "observation.kind": ("continuous", {"spec.env.observation"}, "planar"),
    "observation.joint_bins": (3, {"spec.env.n_bins"}, "planar"),
    "observation.angle": ("relative", {"spec.env.angle_mode"}, "planar"),
    "observation.dead_zone": (0.1, {"params.env.dead_zone"}, "planar"),
    "actions.increments": ([-1.0, 0.0, 1.0], {"spec.env.n_actions", "params.env.increments"}, "planar"),
    "actions.step": (0.1, {"params.env.step_size"}, "planar"),
    "actions.space": ("discrete", {"spec.env.action_space"}, "planar"),
    "reward.kind": ("discrete", {"spec.env.reward_kind"}, "planar"),
    # beta and n are the goal's and the step's unless split.
    "reward.beta": (2.0, {R + "goal_beta", R + "step_beta"}, "planar"),
    "reward.n": (3.0, {R + "goal_n", R + "step_n"}, "planar"),
    "reward.epsilon": (0.5, {R + "step_eps"}, "planar"),
    "reward.goal_beta": (2.0, {R + "goal_beta"}, "planar"),
    "reward.goal_n": (3.0, {R + "goal_n"}, "planar"),
    "reward.step_beta": (2.0, {R + "step_beta"}, "planar"),
    "reward.step_n": (3.0, {R + "step_n"}, "planar"),
    "reward.elbow_joint": (2, {"spec.env.elbow_joint"}, "planar"),
    "reward.elbow_offset": (5.0, {R + "elbow_offset"}, "planar"),
    "reward.elbow_gain": (0.2, {R + "elbow_gain"}, "planar"),
    "reward.goal_value": (2.0, {R + "goal_value"}, "planar"),
    "reward.step_value": (-0.5, {R + "step_value"}, "planar"),
    "reward.fail_value": (-2.0, {R + "fail_value"}, "planar"),
    "reward.shaping": (True, {"spec.shaping"}, "planar"),
    "reward.shaping_beta": (2.0, {R + "shaping_beta"}, "planar"),
    "reward.shaping_n": (2.0, {R + "shaping_n"}, "planar"),
    "reward.shaping_gamma": (0.5, {R + "shaping_gamma"}, "planar"),
    "agent.learner": ("q_learning", {"spec.learner"}, "planar"),
    "agent.architecture": ("centralized", {"spec.architecture"}, "planar"),
    "agent.tie_break": ("first", {"spec.tie_break"}, "planar"),
    "agent.bootstrap_terminal": (True, {"spec.bootstrap_terminal"}, "planar"),
    "agent.alpha": (0.5, {"params.agent.alpha"}, "planar"),
    "agent.alpha_decay": (0.9, {"params.agent.alpha_decay"}, "planar"),
    "agent.alpha_min": (0.1, {"params.agent.alpha_min"}, "planar"),
    "agent.alpha_neg": (0.1, {"params.agent.alpha_neg"}, "planar"),
    # gamma is also the shaping's gamma_s unless that is set.
    "agent.gamma": (0.9, {"params.agent.gamma", R + "shaping_gamma"}, "planar"),
    "agent.epsilon": (0.3, {"params.agent.epsilon"}, "planar"),
    "agent.epsilon_decay": (0.9, {"params.agent.epsilon_decay"}, "planar"),
    "agent.epsilon_min": (0.05, {"params.agent.epsilon_min"}, "planar"),
    "agent.q_init": (1.0, {"params.agent.q_init"}, "planar"),
    "agent.lenient_k": (1.0, {"params.agent.lenient_k"}, "planar"),
    "agent.lenient_decay": (0.9, {"params.agent.lenient_decay"}, "planar"),
    "agent.lenient_t0": (2.0, {"params.agent.lenient_t0"}, "planar"),
    "metrics.definition": ("first_streak", NOTHING, "planar"),
    # [sweep]: the settings and the engine's options; a run's spec and
    # params come from the sections (each setting's from its own config).
    "sweep.grid": ({"grid": {"agent.alpha": [0.1, 0.2]}}, NOTHING, "planar"),
    "sweep.settings": ({"settings": [{"agent.alpha": 0.1}]}, NOTHING, "planar"),
    "sweep.random": ({"random": {"agent.alpha": [0.1, 0.2]}}, NOTHING, "planar"),
    "sweep.samples": ({"random": {"agent.alpha": [0.1, 0.2]}, "samples": 3}, NOTHING, "planar"),
    "sweep.sample_seed": ({"random": {"agent.alpha": [0.1, 0.2]}, "sample_seed": 5}, NOTHING, "planar"),
    "sweep.trace": ({"trace": True}, NOTHING, "planar"),
    "sweep.chunk_runs": ({"chunk_runs": 64}, NOTHING, "planar"),
    "sweep.memory_gb": ({"memory_gb": 1.5}, NOTHING, "planar"),
    "sweep.max_hours": ({"max_hours": 2.0}, NOTHING, "planar"),
    "sweep.plot_axes": (
        {"grid": {"agent.alpha": [0.1, 0.2], "agent.gamma": [0.9, 1.0]}, "plot_axes": ["agent.gamma", "agent.alpha"]},
        NOTHING,
        "planar",
    ),
}


def _another_value(field):
    """A valid value of a float field other than its default."""
    d = field.default
    for v in (d * 0.5, d * 2.0, d + 1.0, d - 1.0, 0.5):
        if v != d and (field.check is None or field.check(v)):
            return v
    raise AssertionError(f"no other value for {field}")


def declared_rows() -> dict:
    """Rows of the keys the reward kinds and the learners declare and ROWS
    leaves out: each reaches the traced field of its own name."""
    out = {}
    declared = [("reward", key, rewards.RewardParams, R) for key in rewards.PARAMS]
    declared += [("agent", key, agent_params.AgentParams, "params.agent.") for key in agent_params.PARAMS]
    for section, key, fields, prefix in declared:
        dotted = f"{section}.{key}"
        if dotted not in ROWS:
            assert key in fields._fields, f"{dotted} has no row and no traced field of its name"
            out[dotted] = (_another_value(SCHEMA[section][key]), {prefix + key}, "planar")
    return out


ROWS.update(declared_rows())


def leaves(cfg) -> dict:
    """Every field of the config's TrainSpec and every leaf of its Params,
    by path (the env spec of a continuous observation or a discrete joint
    action, which train_spec refuses, from env_spec)."""
    tabular = {
        **cfg,
        "observation": {**cfg["observation"], "kind": "indices"},
        "actions": {**cfg["actions"], "space": "multidiscrete"},
    }
    spec, params = dataclasses.replace(C.train_spec(tabular), env=C.env_spec(cfg)), C.params(cfg)
    out = {}
    for f in dataclasses.fields(spec):
        value = getattr(spec, f.name)
        if f.name == "env":
            out.update({f"spec.env.{g.name}": getattr(value, g.name) for g in dataclasses.fields(value)})
        else:
            out[f"spec.{f.name}"] = value
    for path, leaf in jax.tree_util.tree_leaves_with_path(params, is_leaf=lambda x: x is None):  # None: no tool
        out["params" + jax.tree_util.keystr(path)] = np.asarray(leaf)
    return out


def same(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
    return type(a) is type(b) and a == b


def with_change(base: dict, dotted: str, value) -> dict:
    raw = {s: dict(v) for s, v in base.items()}
    section, key = dotted.split(".")
    if section == "sweep":
        raw["sweep"] = value
    else:
        raw.setdefault(section, {})[key] = value
    return raw


def test_the_table_has_one_row_per_key():
    keys = {f"{s}.{k}" for s, fields in SCHEMA.items() for k in fields} | {f"sweep.{k}" for k in grids.SWEEP_KEYS}
    assert set(ROWS) - keys == set(), "rows of keys that do not exist"
    assert keys - set(ROWS) == set(), "keys without a row: add one saying what the key reaches"


@pytest.fixture(scope="module")
def base_leaves():
    return {name: leaves(C.validate(raw)) for name, raw in BASES.items()}


@pytest.mark.parametrize("dotted", list(ROWS))
def test_each_key_reaches_its_own_fields_only(dotted, base_leaves):
    value, expected, base = ROWS[dotted]
    section, key = dotted.split(".")
    if section != "sweep":
        assert C.validate(BASES[base])[section][key] != value, "the row must change the key"
    before = base_leaves[base]
    after = leaves(C.validate(with_change(BASES[base], dotted, value)))
    assert set(after) == set(before)
    changed = {p for p in before if not same(before[p], after[p])}
    assert changed == expected, f"{dotted}: changed {sorted(changed)}, expected {sorted(expected)}"
