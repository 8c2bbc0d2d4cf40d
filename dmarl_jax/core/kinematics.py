"""Forward kinematics of DH chains and joint-limit handling."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from jax.typing import ArrayLike

from dmarl_jax.core.robots import Robot


def _over_leading_axes(fn, robot: Robot, q: ArrayLike) -> jnp.ndarray:
    """Applies ``fn(robot, q[J])`` to q [..., J] by flattening and vmapping, so
    per-joint robot fields [J] never broadcast implicitly against a batch."""
    q = jnp.asarray(q, jnp.float32)
    lead = q.shape[:-1]
    flat = q.reshape((-1, q.shape[-1]))
    out = jax.vmap(fn, in_axes=(None, 0))(robot, flat)
    return out.reshape(lead + out.shape[1:])


def _joint_values(robot: Robot, q: jnp.ndarray):
    """Per-joint (theta_i, d_i) after adding the joint variables q [J]."""
    theta = robot.theta + jnp.where(robot.prismatic, 0.0, q)
    d = robot.d + jnp.where(robot.prismatic, q, 0.0)
    return theta, d


def dh_transform(theta, d, a, alpha) -> jnp.ndarray:
    r"""One standard DH link transform, broadcast over leading axes.

    .. math:: A = R_z(\theta) T_z(d) T_x(a) R_x(\alpha)

    Returns:
      [..., 4, 4] homogeneous transform T_{i-1,i}.
    """
    ct, st = jnp.cos(theta), jnp.sin(theta)
    ca, sa = jnp.cos(alpha), jnp.sin(alpha)
    shape = jnp.broadcast_shapes(jnp.shape(theta), jnp.shape(d), jnp.shape(a), jnp.shape(alpha))
    ct, st, ca, sa, d, a = (jnp.broadcast_to(x, shape) for x in (ct, st, ca, sa, d, a))
    zero, one = jnp.zeros(shape, ct.dtype), jnp.ones(shape, ct.dtype)
    rows = [
        [ct, -st * ca, st * sa, a * ct],
        [st, ct * ca, -ct * sa, a * st],
        [zero, sa, ca, d],
        [zero, zero, zero, one],
    ]
    return jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)


def tool_transform(tool: jnp.ndarray) -> jnp.ndarray:
    """[4, 4] the translation by ``tool`` [3] (the tool frame in the last
    link's frame: same axes, origin at the tool point)."""
    return jnp.eye(4, dtype=jnp.float32).at[:3, 3].set(jnp.asarray(tool, jnp.float32))


def _link_transforms_single(robot: Robot, q: jnp.ndarray) -> jnp.ndarray:
    theta, d = _joint_values(robot, q)
    A = dh_transform(theta, d, robot.a, robot.alpha)  # [J, 4, 4]
    frames = [A[0]]
    for i in range(1, robot.n_joints):
        frames.append(frames[-1] @ A[i])
    if robot.tool is not None:
        frames.append(frames[-1] @ tool_transform(robot.tool))
    return jnp.stack(frames, axis=0)


def link_transforms(robot: Robot, q: jnp.ndarray) -> jnp.ndarray:
    """All frames T_0_i for i = 1..J, and the tool frame where the robot
    has a tool.

    Args:
      robot: the chain.
      q: [..., J] joint variables.

    Returns:
      [..., J, 4, 4], entry i the transform of frame i+1 in the base frame;
      with a tool [..., J + 1, 4, 4], the last entry the tool frame
      T_0_J T_tool (:func:`tool_transform`).
    """
    return _over_leading_axes(_link_transforms_single, robot, q)


def forward_kinematics(robot: Robot, q: jnp.ndarray) -> jnp.ndarray:
    r"""End-effector transform T_0_J = A_1 A_2 ... A_J (standard DH), times
    the tool's translation T_tool where the robot has a tool.

    Args:
      robot: the chain (fields [J]).
      q: [..., J] joint variables (rad for revolute joints).

    Returns:
      [..., 4, 4] transform of the tool frame (the last frame without a
      tool) in the base frame.
    """
    return _over_leading_axes(lambda r, x: _link_transforms_single(r, x)[-1], robot, q)


def end_effector_position(robot: Robot, q: ArrayLike) -> jnp.ndarray:
    """[..., 3] end-effector position; see :func:`position_single`."""
    return _over_leading_axes(position_single, robot, q)


def position_single(robot: Robot, q: jnp.ndarray) -> jnp.ndarray:
    """Position column of :func:`forward_kinematics`, computed without the
    unused last row and with a 3x3 rotation chain (the training hot path).

    Args:
      robot: the chain.
      q: [J] joint variables of one configuration.

    Returns:
      [3] end-effector (tool point) position in the base frame.
    """
    theta, d = _joint_values(robot, q)
    return position_from_trig(robot, jnp.cos(theta), jnp.sin(theta), d)


Rows = tuple[tuple[Any, ...], ...]


def _chain(robot: Robot, ct, st, d, rotation: bool) -> tuple[Rows, tuple[Any, ...]]:
    """(R, p) of the last frame as nested tuples: p its origin [3]; R its
    rotation [3][3] where ``rotation`` is set, otherwise that of frame J - 1
    (all the origin needs)."""
    ca, sa = jnp.cos(robot.alpha), jnp.sin(robot.alpha)

    def link(i: int) -> tuple[Rows, tuple[Any, ...]]:
        c, s = ct[..., i], st[..., i]
        # Columns of R_i = Rz(theta) Rx(alpha) and its offset p_i.
        Ri = ((c, -s * ca[i], s * sa[i]), (s, c * ca[i], -c * sa[i]), (0.0, sa[i], ca[i]))
        pi = (robot.a[i] * c, robot.a[i] * s, d[..., i])
        return Ri, pi

    R, p = link(0)
    for i in range(1, robot.n_joints):
        Ri, pi = link(i)
        p = tuple(p[r] + R[r][0] * pi[0] + R[r][1] * pi[1] + R[r][2] * pi[2] for r in range(3))
        if i + 1 < robot.n_joints or rotation:
            R = tuple(
                tuple(R[r][0] * Ri[0][k] + R[r][1] * Ri[1][k] + R[r][2] * Ri[2][k] for k in range(3)) for r in range(3)
            )
    return R, p


def _tool_point(R: Rows, p: tuple[Any, ...], tool: jnp.ndarray) -> tuple[Any, ...]:
    """p + R tool, row by row."""
    return tuple(p[r] + R[r][0] * tool[0] + R[r][1] * tool[1] + R[r][2] * tool[2] for r in range(3))


def position_from_trig(robot: Robot, ct: jnp.ndarray, st: jnp.ndarray, d: jnp.ndarray) -> jnp.ndarray:
    """:func:`position_single` from each joint's cos and sin of theta_i [J]
    and its d_i [J] (:func:`joint_trig` gives the pair of a pose; the
    ``rotated`` kinematics carry it from step to step)."""
    R, p = _chain(robot, ct, st, d, rotation=robot.tool is not None)
    if robot.tool is not None:
        p = _tool_point(R, p, robot.tool)
    return jnp.stack([jnp.asarray(x, jnp.float32) for x in p])


def pose_from_trig(robot: Robot, ct: jnp.ndarray, st: jnp.ndarray, d: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """(R [3, 3], p [3]) of the tool frame (the last frame without a tool)
    in the base frame, from the joints' (cos, sin) of theta_i and d_i [J]:
    the rotation and position of :func:`forward_kinematics`, the position
    equal to :func:`position_from_trig`'s."""
    R, p = _chain(robot, ct, st, d, rotation=True)
    if robot.tool is not None:
        p = _tool_point(R, p, robot.tool)
    ref = jnp.asarray(p[0], jnp.float32)
    rot = jnp.stack(
        [jnp.stack([jnp.broadcast_to(jnp.asarray(x, jnp.float32), ref.shape) for x in row], -1) for row in R], -2
    )
    return rot, jnp.stack([jnp.asarray(x, jnp.float32) for x in p])


def pose_single(robot: Robot, q: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """(R [3, 3], p [3]) of the tool frame of one configuration q [J]
    (:func:`pose_from_trig`)."""
    theta, d = _joint_values(robot, q)
    return pose_from_trig(robot, jnp.cos(theta), jnp.sin(theta), d)


def joint_trig(robot: Robot, q: jnp.ndarray) -> jnp.ndarray:
    """[J, 2] (cos theta_i, sin theta_i) of pose q [J] (a prismatic joint's
    theta_i is its constant offset)."""
    theta, _ = _joint_values(robot, q)
    return jnp.stack([jnp.cos(theta), jnp.sin(theta)], axis=-1)


def rotate(trig: jnp.ndarray, by: jnp.ndarray) -> jnp.ndarray:
    """[..., 2] (cos, sin) of the sum of two angles from the (cos, sin) of
    each: four products and two sums, no transcendental."""
    c, s = trig[..., 0], trig[..., 1]
    cb, sb = by[..., 0], by[..., 1]
    c, s = c * cb - s * sb, s * cb + c * sb
    # One Newton step towards unit length, (3 - |x|^2) / 2, so that rounding
    # does not grow or shrink the pair step after step.
    k = 1.5 - 0.5 * (c * c + s * s)
    return jnp.stack([c * k, s * k], axis=-1)


def wrap_angle(x: jnp.ndarray) -> jnp.ndarray:
    """Maps angles into [-pi, pi)."""
    return jnp.mod(x + jnp.pi, 2 * jnp.pi) - jnp.pi


def apply_joint_limits(robot: Robot, q: jnp.ndarray) -> jnp.ndarray:
    """Wraps continuous revolute joints into [-pi, pi); clips all others to
    [lower, upper]."""
    return jnp.where(robot.wrap, wrap_angle(q), jnp.clip(q, robot.lower, robot.upper))
