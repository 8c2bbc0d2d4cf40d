"""The structure of a config: the experiment's name, the robot's table and
the per-joint lists against the robot. These checks read no traced
scalar (:data:`~dmarl_jax.config.checks.COLUMN_KEYS`)."""

from __future__ import annotations

import re

import numpy as np

from dmarl_jax.config import build
from dmarl_jax.config.schema import ConfigError, short
from dmarl_jax.core import rewards, robots, spaces

# Experiment names become file names in the results folder.
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")


def check_structure(cfg: dict, source: str):
    """The experiment's name, the robot's table and the per-joint lists
    against the robot."""
    r, e = cfg["robot"], cfg["env"]
    name = cfg["experiment"]["name"]
    if not _NAME.fullmatch(name):
        raise ConfigError(
            f"{source}: experiment.name {name!r} becomes a file name; allowed: 1 to 100 "
            f"letters, digits, '.', '_' or '-', starting with a letter or digit"
        )
    J = build.n_joints(cfg)
    check_dh(r, J, source)
    check_pose(cfg, source)
    for key in ("goal_q_low", "goal_q_high"):
        v = e[key]
        if isinstance(v, list) and len(v) != J:
            raise ConfigError(f"{source}: env.{key} has {len(v)} entries; the robot has {J} joints")
    if e["goal_q_low"] is not None and e["goal_q_high"] is not None:
        lo, hi = np.broadcast_to(e["goal_q_low"], (J,)), np.broadcast_to(e["goal_q_high"], (J,))
        if np.any(lo > hi):
            raise ConfigError(
                f"{source}: env.goal_q_low ({e['goal_q_low']}) exceeds env.goal_q_high ({e['goal_q_high']})"
            )
    bins = cfg["observation"]["joint_bins"]
    if isinstance(bins, list) and len(bins) != J:
        raise ConfigError(
            f"{source}: observation.joint_bins has {len(bins)} entries; the robot has {J} joints "
            f"(one count for every agent, or one per joint)"
        )
    if cfg["actions"]["space"] == "discrete":
        problem = spaces.discrete_size_problem(len(np.atleast_1d(cfg["actions"]["increments"])), J)
        if problem:
            raise ConfigError(f"{source}: actions.space {problem}")
    increments = cfg["actions"]["increments"]
    if not any(increments if isinstance(increments, list) else [increments]):
        raise ConfigError(
            f"{source}: actions.increments are all 0: no action moves a joint, so no goal away from "
            f"the start is ever reached; allowed: at least one nonzero increment"
        )
    step = cfg["actions"]["step"]
    if isinstance(step, list) and len(step) != J:
        raise ConfigError(f"{source}: actions.step has {len(step)} entries; the robot has {J} joints")
    if r["lengths"] is not None and not isinstance(r["lengths"], list):
        raise ConfigError(f"{source}: robot.lengths must be a list of {J} link lengths, got {short(r['lengths'])}")
    if isinstance(r["lengths"], list):
        if r["name"] not in ("planar_3link", "planar_chain"):
            raise ConfigError(f"{source}: robot.lengths applies to planar robots only, robot.name is {r['name']!r}")
        if len(r["lengths"]) != J:
            raise ConfigError(f"{source}: robot.lengths has {len(r['lengths'])} entries; the robot has {J} links")
        if any(x <= 0 for x in r["lengths"]):
            raise ConfigError(f"{source}: robot.lengths must be positive, got {r['lengths']}")
    if rewards.get(cfg["reward"]["kind"]).elbow and cfg["reward"]["elbow_joint"] >= J:
        raise ConfigError(
            f"{source}: reward.elbow_joint is {cfg['reward']['elbow_joint']}; allowed: 0 to {J - 1} for this robot"
        )


#: The robots a tool point and pose goals apply to: those whose last frame
#: a user places (the planar arms and the SCARA orient their tool about one
#: axis only).
TOOL_ROBOTS = ("puma560", "dh")


def check_pose(cfg: dict, source: str):
    """``robot.tool`` (three numbers, on a puma560 or dh robot) and
    ``env.goal = "pose"`` (on those robots, with the ``indices``
    observation)."""
    r, e = cfg["robot"], cfg["env"]
    tool = r["tool"]
    if tool is not None:
        if r["name"] not in TOOL_ROBOTS:
            raise ConfigError(
                f"{source}: robot.tool applies to robot.name 'puma560' or 'dh' (a tool point in the last "
                f"link's frame), robot.name is {r['name']!r}"
            )
        if not isinstance(tool, list) or len(tool) != 3:
            raise ConfigError(
                f"{source}: robot.tool must be three numbers (x, y, z in the last link's frame), got {short(tool)}"
            )
    if e["goal"] == "pose":
        if r["name"] not in TOOL_ROBOTS:
            raise ConfigError(
                f"{source}: env.goal 'pose' needs a robot with a 3D orientation: robot.name 'puma560' or 'dh', "
                f"robot.name is {r['name']!r}"
            )


def check_dh(r: dict, J: int, source: str):
    """A ``dh`` robot's table: joint types, one row value per joint, limits
    in order, home within them; the table's keys refused for other robots."""
    keys = ("joint_types",) + build.DH_ROWS + build.DH_OPTIONAL
    if r["name"] != "dh":
        given = [k for k in keys if r[k] is not None]
        if given:
            raise ConfigError(
                f'{source}: robot.{given[0]} applies to robot.name = "dh" only, robot.name is {r["name"]!r}'
            )
        return
    types = r["joint_types"]
    if not types or any(c not in robots.JOINT_TYPES for c in types):
        raise ConfigError(
            f"{source}: robot.joint_types must be a string of at least one R (revolute) or P "
            f"(prismatic) per joint, got {short(types)}"
        )
    for k in build.DH_ROWS:
        if r[k] is None:
            raise ConfigError(
                f"{source}: robot.{k} is missing; a dh robot needs robot.a, robot.alpha, robot.d and "
                f"robot.theta, one number per joint ({J}: {types})"
            )
    for k in build.DH_ROWS + build.DH_OPTIONAL:
        if isinstance(r[k], list) and len(r[k]) != J:
            raise ConfigError(
                f"{source}: robot.{k} has {len(r[k])} entries; robot.joint_types {types!r} has {J} joints"
            )
    # The limits as robots.dh fills them in.
    default_lo, default_hi = robots.default_limits(types)
    lo = np.broadcast_to(np.asarray(default_lo if r["lower"] is None else r["lower"], float), (J,))
    hi = np.broadcast_to(np.asarray(default_hi if r["upper"] is None else r["upper"], float), (J,))
    if np.any(lo > hi):
        raise ConfigError(
            f"{source}: robot.lower {lo.tolist()} exceeds robot.upper {hi.tolist()} at joint {int(np.argmax(lo > hi))}"
        )
    if r["home"] is not None:
        home = np.broadcast_to(np.asarray(r["home"], np.float64), (J,))
        bad = (home < lo - 1e-12) | (home > hi + 1e-12)
        if np.any(bad):
            raise ConfigError(
                f"{source}: robot.home {home.tolist()} lies outside the limits at joint "
                f"{int(np.argmax(bad))} ([{lo[np.argmax(bad)]:g}, {hi[np.argmax(bad)]:g}])"
            )
