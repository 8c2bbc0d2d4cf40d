"""Observations: the per-agent indices the tabular learners see (the goal
reaching index and the joint-angle bin), and a continuous vector for
function approximators."""

from __future__ import annotations

import jax.numpy as jnp

from dmarl_jax.core.kinematics import wrap_angle
from dmarl_jax.core.robots import Robot

ANGLE_MODES = ("relative", "absolute")
#: ``indices``: [J] int32 per-agent states (the paper's); ``continuous``:
#: :func:`continuous`'s float32 vector.
KINDS = ("indices", "continuous")
N_GOAL_INDICES = 27  # sign of the Cartesian error on x, y, z: 3 x 3 x 3
#: ``pose`` goals: the position's 27 signs times the orientation error's 27.
N_POSE_GOAL_INDICES = N_GOAL_INDICES * N_GOAL_INDICES


def sign_index(err: jnp.ndarray, dead_zone) -> jnp.ndarray:
    """9 c_0 + 3 c_1 + c_2 in [0, 27) of a vector err [3], c_k = 0, 1, 2 for
    err_k below -dead_zone, within [-dead_zone, dead_zone], or above it."""
    c = jnp.where(err > dead_zone, 2, jnp.where(err < -dead_zone, 0, 1)).astype(jnp.int32)
    return c[0] * 9 + c[1] * 3 + c[2]


def n_goal_indices(goal_mode: str) -> int:
    """Goal reaching indices of ``goal_mode``: 27, or 27 x 27 for ``pose``."""
    return N_POSE_GOAL_INDICES if goal_mode == "pose" else N_GOAL_INDICES


def pose_goal_index(pos, goal_pos, rotation, dead_zone, angle_scale) -> jnp.ndarray:
    """The goal reaching index of a ``pose`` goal, in [0, 729): the
    position's :func:`goal_index` times 27 plus the :func:`sign_index` of
    the orientation error's rotation vector [3] (tool frame,
    :func:`dmarl_jax.core.goals.orientation_error`) times
    ``angle_scale``, so one ``dead_zone`` (a length) bands both: a rotation
    component counts as zero within dead_zone / angle_scale rad."""
    return goal_index(pos, goal_pos, dead_zone) * N_GOAL_INDICES + sign_index(angle_scale * rotation, dead_zone)


def goal_index(pos: jnp.ndarray, goal: jnp.ndarray, dead_zone) -> jnp.ndarray:
    """The goal reaching index shared by all agents.

    Each axis k contributes c_k = 0, 1, 2 for goal_k - pos_k below -dead_zone,
    within [-dead_zone, dead_zone], or above dead_zone; the index is
    9 c_x + 3 c_y + c_z in [0, 27). The authors' code uses dead_zone = 0.

    Args:
      pos: [3] end-effector position.
      goal: [3] goal position.
      dead_zone: scalar half-width of the zero band.

    Returns:
      int32 scalar.
    """
    return sign_index(goal - pos, dead_zone)


def joint_features(robot: Robot, q: jnp.ndarray, angle_mode: str) -> jnp.ndarray:
    """The per-agent joint variable that is binned.

    ``relative``: q_i itself (the angle relative to the previous link).
    ``absolute``: for revolute joints the cumulative sum of the revolute
    angles up to joint i, wrapped to [-pi, pi) (the link's orientation in the
    base frame for a planar chain); prismatic joints keep q_i.
    """
    if angle_mode == "relative":
        return jnp.where(robot.prismatic, q, wrap_angle(q))
    if angle_mode == "absolute":
        cum = jnp.cumsum(jnp.where(robot.prismatic, 0.0, q))
        return jnp.where(robot.prismatic, q, wrap_angle(cum))
    raise ValueError(f"angle_mode must be one of {ANGLE_MODES}, got {angle_mode!r}")


def max_bins(n_bins) -> int:
    """The largest bin count of ``n_bins`` (one count for every agent, or a
    tuple with one per agent), at least 1: the bins' stride in a state."""
    return max(max(n_bins) if isinstance(n_bins, tuple) else n_bins, 1)


def joint_bins(robot: Robot, q: jnp.ndarray, n_bins, angle_mode: str) -> jnp.ndarray:
    """[J] int32 bin of each agent's joint feature, n_bins equal bins over
    [-pi, pi) for revolute joints and over [lower, upper] for prismatic ones.

    ``n_bins`` is one count for every agent, or a tuple with one count per
    agent (0 or 1: that agent sees no bin of its joint)."""
    if isinstance(n_bins, tuple):
        if len(n_bins) != q.shape[-1]:
            raise ValueError(f"n_bins has {len(n_bins)} entries for {q.shape[-1]} joints")
        counts = jnp.asarray([max(b, 1) for b in n_bins], jnp.float32)
    elif n_bins <= 1:
        return jnp.zeros(q.shape, jnp.int32)
    else:
        counts = n_bins
    x = joint_features(robot, q, angle_mode)
    lo = jnp.where(robot.prismatic, robot.lower, -jnp.pi)
    hi = jnp.where(robot.prismatic, robot.upper, jnp.pi)
    frac = (x - lo) / jnp.maximum(hi - lo, 1e-12)
    return jnp.clip(jnp.floor(frac * counts), 0, counts - 1).astype(jnp.int32)


def observe(robot: Robot, q, pos, goal, dead_zone, n_bins, angle_mode: str) -> jnp.ndarray:
    """[J] int32 state index of each agent: goal_index * max_bins + bin_i.

    With n_bins <= 1 every agent sees the goal index only (the authors' code);
    otherwise also its own joint bin (the paper's text). A tuple gives each
    agent its own count.
    """
    return states(robot, q, goal_index(pos, goal, dead_zone), n_bins, angle_mode)


def states(robot: Robot, q, g, n_bins, angle_mode: str) -> jnp.ndarray:
    """[J] int32 state index of each agent from the goal reaching index g:
    g * max_bins + bin_i (:func:`observe`)."""
    return g * max_bins(n_bins) + joint_bins(robot, q, n_bins, angle_mode)


def n_states(n_bins, n_goal: int = N_GOAL_INDICES) -> int:
    """Number of states of one agent's table (the largest agent's), with
    ``n_goal`` goal reaching indices (:func:`n_goal_indices`)."""
    return n_goal * max_bins(n_bins)


def reach_scale(robot: Robot) -> jnp.ndarray:
    """The traced twin of :func:`dmarl_jax.core.robots.reach_bound`: the sum
    of every link's |a| and |d| plus each prismatic joint's largest travel,
    plus the tool's length, at least 1e-6 (positions are divided by it)."""
    travel = jnp.maximum(jnp.abs(robot.lower), jnp.abs(robot.upper))
    reach = jnp.sum(jnp.abs(robot.a) + jnp.abs(robot.d)) + jnp.sum(jnp.where(robot.prismatic, travel, 0.0))
    if robot.tool is not None:
        reach = reach + jnp.sqrt(jnp.sum(jnp.square(robot.tool)))
    return jnp.maximum(reach, 1e-6)


#: Entries the ``continuous`` observation adds towards ``pose`` goals: the
#: goal frame's x and y axes in the tool frame (:func:`pose_continuous`).
N_ORIENTATION_FEATURES = 6


def n_features(n_joints: int, goal_mode: str = "joints") -> int:
    """Length of the continuous vector: 2 per joint and 3 x 3
    (:func:`continuous`), and 6 more towards ``pose`` goals
    (:func:`pose_continuous`)."""
    return 2 * n_joints + 9 + (N_ORIENTATION_FEATURES if goal_mode == "pose" else 0)


def continuous(robot: Robot, q, pos, goal) -> jnp.ndarray:
    """The observation for function approximators, float32 [2 J + 9].

    Per joint two entries: cos q_i and sin q_i for a revolute joint; for a
    prismatic one its travel mapped to [-1, 1] over its limits, and 0.
    Then the tool position, the goal position and goal - tool, each [3] and
    divided by the robot's reach (:func:`reach_scale`), clipped to [-1, 1]
    (the difference to [-2, 2]), so every entry lies in the space's bounds
    (:func:`continuous_bounds`) whatever the goal distribution.
    """
    span = jnp.maximum(robot.upper - robot.lower, 1e-12)
    travel = 2.0 * (q - robot.lower) / span - 1.0
    first = jnp.where(robot.prismatic, jnp.clip(travel, -1.0, 1.0), jnp.cos(q))
    second = jnp.where(robot.prismatic, 0.0, jnp.sin(q))
    joints = jnp.stack([first, second], axis=-1).reshape(*q.shape[:-1], -1)
    scale = reach_scale(robot)
    tool, target = jnp.clip(pos / scale, -1.0, 1.0), jnp.clip(goal / scale, -1.0, 1.0)
    return jnp.concatenate([joints, tool, target, target - tool], axis=-1).astype(jnp.float32)


def orientation_features(r_e: jnp.ndarray) -> jnp.ndarray:
    """[6] the first two columns of R_e = R_tool^T R_goal (the goal frame's
    x axis, then its y axis, in the tool frame), clipped to [-1, 1].

    Two columns fix the rotation (the third is their cross product) and
    are continuous in it everywhere, where a rotation vector's axis flips
    at an angle of pi; all six are (1, 0, 0, 0, 1, 0) at the goal's
    orientation."""
    return jnp.clip(jnp.concatenate([r_e[:, 0], r_e[:, 1]]), -1.0, 1.0)


def pose_continuous(robot: Robot, q, pos, goal_pos, r_e) -> jnp.ndarray:
    """The observation for function approximators towards a ``pose`` goal,
    float32 [2 J + 15]: :func:`continuous`'s [2 J + 9] of the goal's
    position ``goal_pos`` [3], then the :func:`orientation_features` [6] of
    R_e [3, 3] (:func:`dmarl_jax.core.goals.relative_rotation`)."""
    return jnp.concatenate([continuous(robot, q, pos, goal_pos), orientation_features(r_e).astype(jnp.float32)])


def continuous_bounds(n_joints: int, goal_mode: str = "joints") -> tuple[jnp.ndarray, jnp.ndarray]:
    """(low, high), float32 [:func:`n_features`] each, of :func:`continuous`
    (or :func:`pose_continuous` where ``goal_mode`` is ``pose``): 1, but 2
    for goal - tool."""
    ones = jnp.ones(N_ORIENTATION_FEATURES if goal_mode == "pose" else 0)
    high = jnp.concatenate([jnp.ones(2 * n_joints + 6), jnp.full(3, 2.0), ones]).astype(jnp.float32)
    return -high, high
