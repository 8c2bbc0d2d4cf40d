"""Robots as Denavit-Hartenberg tables: a pytree of per-joint arrays."""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

PLANAR_3LINK_LENGTHS = (8.625, 8.625, 6.125)  # paper Table 1
SCARA_LINK_LENGTHS = (20.0, 20.0)  # paper Table 2


class Robot(NamedTuple):
    """A serial chain in standard DH convention.

    Every field is an array of shape ``[n_joints]`` so that link lengths,
    limits and home poses can be traced (swept) like any other parameter.
    The joint variable ``q_i`` adds to ``theta_i`` for a revolute joint and to
    ``d_i`` for a prismatic one.

    Attributes:
      theta: [J] constant theta offset (rad).
      d: [J] constant offset along z_{i-1}.
      a: [J] link length along x_i.
      alpha: [J] link twist about x_i (rad).
      prismatic: [J] bool, True for a prismatic joint.
      lower: [J] lower joint limit (rad or length).
      upper: [J] upper joint limit.
      wrap: [J] bool, True for a continuous revolute joint whose value wraps
        into [-pi, pi) instead of being clipped to [lower, upper].
      home: [J] the home pose an episode starts from.
      tool: [3] the tool point's translation in the last link's frame, or
        None (no tool: the last frame's origin is the end effector). None
        is an empty pytree node, so ``robot.tool is not None`` is decided
        when a function is traced: a robot without a tool runs the
        kinematics of the last frame alone, operation for operation.
    """

    theta: jnp.ndarray
    d: jnp.ndarray
    a: jnp.ndarray
    alpha: jnp.ndarray
    prismatic: jnp.ndarray
    lower: jnp.ndarray
    upper: jnp.ndarray
    wrap: jnp.ndarray
    home: jnp.ndarray
    tool: jnp.ndarray | None = None

    @property
    def n_joints(self) -> int:
        return self.a.shape[-1]


def make_robot(
    theta: Sequence[float],
    d: Sequence[float],
    a: Sequence[float],
    alpha: Sequence[float],
    prismatic: Sequence[bool],
    lower: Sequence[float],
    upper: Sequence[float],
    wrap: Sequence[bool],
    home: Sequence[float],
) -> Robot:
    """Builds a :class:`Robot` from per-joint sequences, checking shapes."""
    fields = dict(
        theta=theta, d=d, a=a, alpha=alpha, prismatic=prismatic, lower=lower, upper=upper, wrap=wrap, home=home
    )
    sizes = {k: len(v) for k, v in fields.items()}
    if len(set(sizes.values())) != 1:
        raise ValueError(f"robot fields must all have one length per joint, got {sizes}")
    lower_np, upper_np = np.asarray(lower, float), np.asarray(upper, float)
    if np.any(lower_np > upper_np):
        raise ValueError(f"robot limits: lower {lower_np} must not exceed upper {upper_np}")
    f32 = lambda x: jnp.asarray(np.asarray(x, np.float32))
    return Robot(
        theta=f32(theta),
        d=f32(d),
        a=f32(a),
        alpha=f32(alpha),
        prismatic=jnp.asarray(np.asarray(prismatic, bool)),
        lower=f32(lower),
        upper=f32(upper),
        wrap=jnp.asarray(np.asarray(wrap, bool)),
        home=f32(home),
    )


def with_tool(robot: Robot, tool: Sequence[float] | None) -> Robot:
    """``robot`` with a tool point ``tool`` = (x, y, z) in its last link's
    frame (float32 [3]), or without one (None).

    Raises:
      ValueError: ``tool`` does not have three finite entries.
    """
    if tool is None:
        return robot._replace(tool=None)
    t = np.asarray(tool, np.float64)
    if t.shape != (3,) or not np.all(np.isfinite(t)):
        raise ValueError(f"tool must be three finite numbers (x, y, z in the last link's frame), got {tool!r}")
    return robot._replace(tool=jnp.asarray(t.astype(np.float32)))


def tool_length(robot: Robot) -> float:
    """|tool| in float64, 0 without a tool."""
    if robot.tool is None:
        return 0.0
    return float(np.linalg.norm(np.asarray(robot.tool, np.float64)))


def planar_chain(n_links: int, lengths: Sequence[float] | None = None, continuous: bool = True) -> Robot:
    """An N-link planar chain of revolute joints (a snake-like robot).

    Args:
      n_links: number of links and joints, at least 1.
      lengths: link lengths; defaults to the paper's 3-link lengths for
        ``n_links == 3`` and otherwise to links of 23.375 / n_links each, so
        every chain has the same reach as the paper's arm.
      continuous: joints wrap into [-pi, pi) (True) or are clipped there.
    """
    if int(n_links) != n_links or n_links < 1:
        raise ValueError(f"planar_chain: n_links must be a positive integer, got {n_links!r}")
    n_links = int(n_links)
    if lengths is None:
        if n_links == 3:
            lengths = PLANAR_3LINK_LENGTHS
        else:
            lengths = [sum(PLANAR_3LINK_LENGTHS) / n_links] * n_links
    lengths = [float(x) for x in lengths]
    if len(lengths) != n_links:
        raise ValueError(f"planar_chain: lengths has {len(lengths)} entries, n_links is {n_links}")
    if any(x <= 0 for x in lengths):
        raise ValueError(f"planar_chain: lengths must be positive, got {lengths}")
    zeros = [0.0] * n_links
    return make_robot(
        theta=zeros,
        d=zeros,
        a=lengths,
        alpha=zeros,
        prismatic=[False] * n_links,
        lower=[-np.pi] * n_links,
        upper=[np.pi] * n_links,
        wrap=[continuous] * n_links,
        home=zeros,
    )


def planar_3link(continuous: bool = True) -> Robot:
    """The paper's three-link planar arm (Table 1): a = (8.625, 8.625, 6.125)."""
    return planar_chain(3, PLANAR_3LINK_LENGTHS, continuous=continuous)


def scara(d4_max: float = 2.0) -> Robot:
    """The paper's SCARA (Table 2): R-R-R-P, a1 = a2 = 20, alpha2 = pi.

    Limits follow the authors' public code: angles clipped to [-pi, pi], the
    prismatic d4 to [0, d4_max]; home pose q = (0, 0, 0, d4_max).
    """
    return make_robot(
        theta=[0.0, 0.0, 0.0, 0.0],
        d=[0.0, 0.0, 0.0, 0.0],
        a=[SCARA_LINK_LENGTHS[0], SCARA_LINK_LENGTHS[1], 0.0, 0.0],
        alpha=[0.0, np.pi, 0.0, 0.0],
        prismatic=[False, False, False, True],
        lower=[-np.pi, -np.pi, -np.pi, 0.0],
        upper=[np.pi, np.pi, np.pi, d4_max],
        wrap=[False, False, False, False],
        home=[0.0, 0.0, 0.0, d4_max],
    )


JOINT_TYPES = "RP"  # revolute, prismatic


def default_limits(joint_types: str) -> tuple[list[float], list[float]]:
    """(lower, upper) of a ``dh`` robot whose limits are not given:
    [-pi, pi] for a revolute joint, [0, 1] for a prismatic one."""
    prismatic = [c == "P" for c in joint_types]
    return [0.0 if p else -np.pi for p in prismatic], [1.0 if p else np.pi for p in prismatic]


def dh(
    a: Sequence[float],
    alpha: Sequence[float],
    d: Sequence[float],
    theta: Sequence[float],
    joint_types: str,
    lower: Sequence[float] | None = None,
    upper: Sequence[float] | None = None,
    home: Sequence[float] | None = None,
    continuous: bool = False,
) -> Robot:
    """Any serial chain from its standard DH table.

    Args:
      a, alpha, d, theta: [J] the DH rows (the joint variable adds to theta
        for a revolute joint, to d for a prismatic one).
      joint_types: J characters, ``R`` (revolute) or ``P`` (prismatic).
      lower, upper: [J] joint limits; default [-pi, pi] for revolute joints,
        [0, 1] for prismatic ones.
      home: [J] the pose every episode starts from; default 0 (the lower
        limit where 0 lies outside the limits).
      continuous: revolute joints wrap into [-pi, pi) instead of being
        clipped to their limits.

    Raises:
      ValueError: lengths differ, an unknown joint type, limits out of
        order, or a home pose outside them.
    """
    J = len(joint_types)
    if J < 1 or any(c not in JOINT_TYPES for c in joint_types):
        raise ValueError(f"joint_types must be a non-empty string of R and P, got {joint_types!r}")
    prismatic = [c == "P" for c in joint_types]
    default_lower, default_upper = default_limits(joint_types)
    lower = default_lower if lower is None else list(lower)
    upper = default_upper if upper is None else list(upper)
    if home is None:
        home = [min(max(0.0, lo), hi) for lo, hi in zip(lower, upper)]
    home = list(home)
    if (
        len(home) == J
        and len(lower) == J
        and len(upper) == J
        and any(not lo <= h <= hi for h, lo, hi in zip(home, lower, upper))
    ):
        raise ValueError(f"home {home} must lie within the limits [{lower}, {upper}]")
    return make_robot(
        theta=theta,
        d=d,
        a=a,
        alpha=alpha,
        prismatic=prismatic,
        lower=lower,
        upper=upper,
        wrap=[continuous and not p for p in prismatic],
        home=home,
    )


#: The PUMA 560 in standard DH (metres, radians), from the base: the
#: shoulder height d1 = 0.6718 and the tool at the wrist centre.
PUMA560_DH = {
    "d": (0.6718, 0.0, 0.15005, 0.4318, 0.0, 0.0),
    "a": (0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0),
    "alpha": (np.pi / 2, 0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, 0.0),
}
#: Its usual joint limits, in degrees.
PUMA560_LIMITS_DEG = (
    (-160.0, 160.0),
    (-45.0, 225.0),
    (-225.0, 45.0),
    (-110.0, 170.0),
    (-100.0, 100.0),
    (-266.0, 266.0),
)


def puma560() -> Robot:
    """The PUMA 560: six revolute joints, standard DH (d = 0.6718, 0,
    0.15005, 0.4318, 0, 0; a = 0, 0.4318, 0.0203, 0, 0, 0; alpha = pi/2, 0,
    -pi/2, pi/2, -pi/2, 0), joints clipped to the usual limits
    (:data:`PUMA560_LIMITS_DEG`), home q = 0. With a5 = a6 = d5 = d6 = 0 the
    tool is the wrist centre: joints 4 to 6 orient the tool and move no
    position."""
    lim = np.radians(np.asarray(PUMA560_LIMITS_DEG))
    return dh(
        a=PUMA560_DH["a"],
        alpha=PUMA560_DH["alpha"],
        d=PUMA560_DH["d"],
        theta=[0.0] * 6,
        joint_types="RRRRRR",
        lower=lim[:, 0],
        upper=lim[:, 1],
        home=[0.0] * 6,
    )


def reach_bound(robot: Robot, lower=None, upper=None) -> float:
    """An upper bound on the end effector's distance from the base: the sum
    of every link's |a| and |d|, plus each prismatic joint's largest
    travel within [lower, upper] (default: its limits), plus the tool's
    length (:func:`tool_length`)."""
    lower = robot.lower if lower is None else lower
    upper = robot.upper if upper is None else upper
    a, d = np.abs(np.asarray(robot.a, np.float64)), np.abs(np.asarray(robot.d, np.float64))
    travel = np.maximum(np.abs(np.asarray(lower, np.float64)), np.abs(np.asarray(upper, np.float64)))
    bound = float(np.sum(a + d) + np.sum(np.where(np.asarray(robot.prismatic), travel, 0.0)))
    length = tool_length(robot)
    return bound + length if length else bound


ROBOTS = {"planar_3link": planar_3link, "scara": scara, "planar_chain": planar_chain, "puma560": puma560, "dh": dh}
