"""The goal modes: how a goal is drawn, what it holds, and how far the tool
is from it.

- ``joints``: the tool position of a uniform joint configuration within the
  box [goal_q_low, goal_q_high] (reachable by construction); a goal [3].
- ``annulus``: a uniform radius and angle at a fixed height (the authors'
  SCARA code); a goal [3].
- ``pose``: the tool pose (position and rotation) of a uniform joint
  configuration of that box; a goal [12], the position then the rotation
  matrix row by row. The tool must match both: the position within
  ``tolerance`` and the rotation within ``angle_tolerance``
  (:func:`pose_error`).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from dmarl_jax.core.kinematics import pose_single, position_single
from dmarl_jax.core.robots import Robot

GOAL_MODES = ("joints", "annulus", "pose")
#: Entries of a goal: a position [3], or a pose's position and rotation [3 + 9].
POSITION_SIZE, POSE_SIZE = 3, 12


def goal_size(goal_mode: str) -> int:
    """Entries of one goal of ``goal_mode``."""
    return POSE_SIZE if goal_mode == "pose" else POSITION_SIZE


def n_goal_uniforms(goal_mode: str, n_joints: int) -> int:
    """Uniform draws one goal needs: one per joint for the joint-box modes,
    a radius and an angle for ``annulus``."""
    return 2 if goal_mode == "annulus" else n_joints


def box_configuration(u: jnp.ndarray, low: jnp.ndarray, high: jnp.ndarray) -> jnp.ndarray:
    """[J] the joint configuration of uniforms u [J] in the box [low, high]."""
    return low + u * (high - low)


def sample(goal_mode: str, first_quadrant: bool, u: jnp.ndarray, params) -> jnp.ndarray:
    """One goal ([:func:`goal_size`]) from :func:`n_goal_uniforms` uniforms
    in [0, 1) under the task's params (an
    :class:`~dmarl_jax.core.env.EnvParams`)."""
    if goal_mode in ("joints", "pose"):
        q = box_configuration(u, params.goal_q_low, params.goal_q_high)
        return position_single(params.robot, q) if goal_mode == "joints" else pose_goal(params.robot, q)
    r = params.goal_r_low + u[0] * (params.goal_r_high - params.goal_r_low)
    phi = params.goal_phi_low + u[1] * (params.goal_phi_high - params.goal_phi_low)
    x, y = r * jnp.cos(phi), r * jnp.sin(phi)
    if first_quadrant:
        x, y = jnp.abs(x), jnp.abs(y)
    return jnp.stack([x, y, params.goal_z])


def pose_goal(robot: Robot, q: jnp.ndarray) -> jnp.ndarray:
    """[12] the ``pose`` goal of configuration q [J]: its tool position,
    then its tool rotation row by row."""
    rot, pos = pose_single(robot, q)
    return jnp.concatenate([pos, rot.reshape(9)])


def goal_position(goal: jnp.ndarray) -> jnp.ndarray:
    """[3] the position of a goal of any mode."""
    return goal[:POSITION_SIZE]


def goal_rotation(goal: jnp.ndarray) -> jnp.ndarray:
    """[3, 3] the rotation of a ``pose`` goal [12]."""
    return goal[POSITION_SIZE:POSE_SIZE].reshape(3, 3)


def relative_rotation(rot_tool: jnp.ndarray, rot_goal: jnp.ndarray) -> jnp.ndarray:
    """[3, 3] R_e = R_tool^T R_goal: the goal frame in the tool frame (its
    columns are the goal's axes in tool coordinates)."""
    return rot_tool.T @ rot_goal


def orientation_error(rot_tool: jnp.ndarray, rot_goal: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    r"""The rotation that turns the tool frame into the goal frame, in the
    tool frame.

    With :math:`R_e = R_{tool}^T R_{goal}`, its angle
    :math:`\theta = \operatorname{atan2}(|v|, (\operatorname{tr} R_e - 1)/2)`,
    :math:`v = \tfrac12 (R_{e,32} - R_{e,23}, R_{e,13} - R_{e,31},
    R_{e,21} - R_{e,12})` (:math:`|v| = \sin\theta`), equals
    :math:`\arccos((\operatorname{tr}(R_{tool}^T R_{goal}) - 1)/2)` and
    stays accurate near 0 and pi, where arccos loses digits. The vector is
    in the tool frame (the base frame's is :math:`R_{tool}` times it): there
    the wrist's axes have components that depend on the wrist alone (joint
    6 turns about the tool's z), which makes its signs the more telling
    state for the wrist agents.

    Returns:
      (angle in [0, pi], rotation vector [3] = angle times the unit axis,
      tool frame; 0 where the angle is 0, and at exactly pi, where the sign
      of the axis is undefined).
    """
    re = relative_rotation(rot_tool, rot_goal)
    v = 0.5 * jnp.stack([re[2, 1] - re[1, 2], re[0, 2] - re[2, 0], re[1, 0] - re[0, 1]])
    s = jnp.sqrt(jnp.sum(jnp.square(v)))
    c = 0.5 * (re[0, 0] + re[1, 1] + re[2, 2] - 1.0)
    angle = jnp.arctan2(s, c)
    return angle, v * jnp.where(s > 1e-12, angle / jnp.maximum(s, 1e-12), 1.0)


class PoseError(NamedTuple):
    """How far a tool pose is from a ``pose`` goal.

    position: |goal - tool| (the same units as the robot); angle: the
    rotation angle between the frames (rad); rotation: its rotation vector
    [3] (:func:`orientation_error`); distance: the combined
    sqrt(position^2 + (angle_scale angle)^2) that the reward reads.
    """

    position: jnp.ndarray
    angle: jnp.ndarray
    rotation: jnp.ndarray
    distance: jnp.ndarray


def pose_error(goal: jnp.ndarray, rot_tool: jnp.ndarray, pos_tool: jnp.ndarray, angle_scale) -> PoseError:
    """The :class:`PoseError` of a tool pose (R [3, 3], p [3]) from a
    ``pose`` goal [12]."""
    d_pos = jnp.sqrt(jnp.sum(jnp.square(goal_position(goal) - pos_tool)))
    angle, rotation = orientation_error(rot_tool, goal_rotation(goal))
    combined = jnp.sqrt(jnp.square(d_pos) + jnp.square(angle_scale * angle))
    return PoseError(position=d_pos, angle=angle, rotation=rotation, distance=combined)
