"""Where the end effector can be, from the config's robot alone, and the
check that ``annulus`` goals lie within that reach.

The bounds take one config, or one whose traced scalars
(:data:`~dmarl_jax.config.checks.COLUMN_KEYS`) are float64 arrays, one
entry per setting of a sweep: NumPy arithmetic either way, so both give
the same numbers.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from dmarl_jax.config import build
from dmarl_jax.config.schema import ConfigError
from dmarl_jax.core import robots


def scalar_or_array(x):
    """A NumPy result as a scalar for one config, as an array for columns."""
    return np.asarray(x)[()]


def _robot_key(cfg: dict) -> tuple:
    return tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in cfg["robot"].items())


@functools.lru_cache(maxsize=1024)
def _robot_of_key(key: tuple) -> robots.Robot:
    """The robot of a robot section (``_robot_key``), with numpy fields."""
    section = {k: list(v) if isinstance(v, tuple) else v for k, v in key}
    fields = (None if x is None else np.asarray(x) for x in build.make_robot({"robot": section}))
    return robots.Robot(*fields)  # type: ignore[arg-type]  # numpy fields: checks read, never trace, them


def robot_of(cfg: dict) -> robots.Robot:
    """The config's robot (numpy fields; made once per robot section)."""
    return _robot_of_key(_robot_key(cfg))


@functools.lru_cache(maxsize=1024)
def _geometry_of(key: tuple) -> tuple[float, float, float]:
    robot = _robot_of_key(key)

    def f64(x):
        return np.asarray(x, np.float64)

    travel = np.where(robot.prismatic, np.maximum(np.abs(f64(robot.lower)), np.abs(f64(robot.upper))), 0.0)
    # Each twist alpha_i tilts the joint axes by at most (pi / 2) |sin alpha_i|
    # from the base's z axis, whatever the sign (alpha = pi flips it). The
    # float32 of 0 or pi (|sin| below 1e-7) is taken as exact: on 64 joints
    # at most, that leaks less than goal_gap's slack of 1e-5 of the reach.
    sin = np.abs(np.sin(f64(robot.alpha)))
    tilt = math.pi / 2 * float(np.sum(np.where(sin < 1e-7, 0.0, sin)))
    horizontal, height = float(np.sum(np.abs(f64(robot.a)))), float(np.sum(np.abs(f64(robot.d))) + np.sum(travel))
    return robots.reach_bound(robot), horizontal + tilt * height, height + tilt * horizontal


def reach_geometry(cfg: dict) -> tuple[float, float, float]:
    """Bounds on where the end effector can be, relative to the base frame:
    (distance from the base, distance from the base's z axis, |height|).

    The first is :func:`dmarl_jax.core.robots.reach_bound`. The others
    split it: the link lengths |a_i| lie along the joints' x axes, the
    offsets |d_i| and prismatic travels along their z axes, and twists
    alpha_i tilt those by at most (pi / 2) sum |sin alpha_i| from the
    base's z axis. For a chain whose axes are all parallel (planar arms,
    the SCARA) they are the sum of |a_i| and the sum of |d_i| and travels.
    """
    return _geometry_of(_robot_key(cfg))


def max_reach(cfg: dict) -> float:
    """An upper bound on the end effector's distance from the base
    (:func:`dmarl_jax.core.robots.reach_bound`)."""
    return reach_geometry(cfg)[0]


def goal_gap(cfg: dict):
    """(gap, allowed) of ``annulus`` goals, None for ``joints`` and ``pose``
    goals (the forward kinematics of a joint configuration: reachable by
    construction).

    gap: a lower bound on the distance from the farthest goal (radius
    env.goal_r_high, height env.goal_z) to anything the end effector can
    reach (:func:`reach_geometry`); allowed: env.tolerance, plus a slack
    of 1e-5 of the distances for float32 rounding. A gap beyond it is a
    goal never reached.
    """
    e = cfg["env"]
    if e["goal"] != "annulus":
        return None
    reach, radial, height = reach_geometry(cfg)
    r = e["goal_r_high"]
    # A goal at the home pose's height is reachable in height.
    z = 0.0 if isinstance(e["goal_z"], str) else np.abs(e["goal_z"])
    from_base = np.sqrt(r * r + z * z) - reach
    out_r = np.maximum(r - radial, 0.0)
    out_z = 0.0 if isinstance(e["goal_z"], str) else np.maximum(z - height, 0.0)
    gap = np.maximum(np.maximum(from_base, np.sqrt(out_r * out_r + out_z * out_z)), 0.0)
    allowed = e["tolerance"] + 1e-5 * (r + z + reach)
    return scalar_or_array(gap), scalar_or_array(allowed)


def check_goal_reach(cfg: dict, source: str = "config"):
    """Refuses ``annulus`` goals that lie out of the robot's reach: a run
    would never reach them (and never converge).

    Raises:
      ConfigError: naming the goal keys, the reach and the largest
        env.goal_r_high within it.
    """
    gaps = goal_gap(cfg)
    if gaps is None or gaps[0] <= gaps[1]:
        return
    e = cfg["env"]
    reach, radial, height = reach_geometry(cfg)
    tol, r = e["tolerance"], e["goal_r_high"]
    z = None if isinstance(e["goal_z"], str) else abs(e["goal_z"])
    where = f"env.goal_r_high = {r:g}" + ("" if z is None else f", env.goal_z = {e['goal_z']:g}")
    # The largest radius within reach at this height, if any.
    zz = 0.0 if z is None else z
    out_z = 0.0 if z is None else max(zz - height, 0.0)
    if reach + tol > zz and tol > out_z:
        r_max = min(math.sqrt((reach + tol) ** 2 - zz * zz), radial + math.sqrt(tol * tol - out_z * out_z))
        allowed = f"env.goal_r_high <= {r_max:.6g}"
    else:
        allowed = f"|env.goal_z| <= {min(reach, height) + tol:.6g}"
    raise ConfigError(
        f"{source}: annulus goals out of reach: at {where} a goal lies {gaps[0]:.4g} from "
        f"anything the robot reaches (at most {reach:.6g} from its base, {radial:.6g} from its "
        f"base axis and {height:.6g} from its base plane), more than env.tolerance = {tol:g}; "
        f"allowed: {allowed}"
    )
