"""The arm as an RGB frame for the Gymnasium envs' ``render_mode="rgb_array"``,
drawn straight into a numpy array (no figure: a frame takes a few
milliseconds; :mod:`dmarl_jax.report` draws the figures).

A frame is :data:`SIZE` x :data:`SIZE` pixels per view: the arm from above
(x right, y up) and, for a non-planar arm, beside it from the side (x right,
z up), each an orthographic projection of the square [-h, h]^2 with h = 1.1
times the arm's reach bound (:func:`project`). The links are dark lines
between the joints' origins (grey discs), the goal a red disc with its
tolerance as a red ring in the top view, the tool a blue disc drawn last;
light grey lines are the axes through the base.
"""

from __future__ import annotations

import functools
import math

import jax
import numpy as np

from dmarl_jax.core.kinematics import link_transforms
from dmarl_jax.core.robots import reach_bound

#: Pixels of a view's side.
SIZE = 256
BACKGROUND = (255, 255, 255)
AXES = (225, 225, 225)
LINK = (40, 40, 40)
JOINT = (150, 150, 150)
GOAL = (214, 39, 40)
TOLERANCE = (240, 160, 160)
TOOL = (31, 119, 180)
LINK_WIDTH, JOINT_RADIUS, GOAL_RADIUS, TOOL_RADIUS = 4.0, 3.5, 5.0, 4.5


def views(robot) -> tuple[tuple[int, int], ...]:
    """The (horizontal, vertical) axes of each view: (x, y) for a planar arm
    (revolute joints about parallel z axes), (x, y) and (x, z) otherwise."""
    planar = bool(np.all(np.asarray(robot.alpha) == 0) and not np.any(np.asarray(robot.prismatic)))
    return ((0, 1),) if planar else ((0, 1), (0, 2))


def half_width(robot) -> float:
    """h: each view shows the square [-h, h]^2, h = 1.1 x the reach bound."""
    return 1.1 * max(float(reach_bound(robot)), 1e-6)


def project(points: np.ndarray, axes: tuple[int, int], half: float, size: int = SIZE) -> np.ndarray:
    """[..., 2] float (row, column) pixel coordinates of [..., 3] points in a
    view of ``axes`` (i, j): column (p_i + h) / 2h (size - 1), row
    (h - p_j) / 2h (size - 1)."""
    p = np.asarray(points, np.float64)
    i, j = axes
    col = (p[..., i] + half) / (2 * half) * (size - 1)
    row = (half - p[..., j]) / (2 * half) * (size - 1)
    return np.stack([row, col], axis=-1)


@functools.cache
def _points_program():
    return jax.jit(lambda robot, q: link_transforms(robot, q)[..., :3, 3])


def arm_points(robot, q) -> np.ndarray:
    """[..., J + 1, 3]: the base, then every frame's origin (the tool frame's
    last where the robot has a tool), of poses q [..., J] (one compiled call)."""
    origins = np.asarray(_points_program()(robot, np.asarray(q, np.float32)), np.float64)
    base = np.zeros(origins.shape[:-2] + (1, 3))
    return np.concatenate([base, origins], axis=-2)


def arm_image(robot, q, goal, tolerance: float, points: np.ndarray | None = None) -> np.ndarray:
    """[SIZE, SIZE x views, 3] uint8: the arm at pose ``q`` [J] and ``goal``
    (its first three entries, the position) with its ``tolerance`` ring.
    ``points``: the pose's :func:`arm_points`, where already computed."""
    pts = arm_points(robot, q) if points is None else np.asarray(points, np.float64)
    goal = np.asarray(goal, np.float64)[:3]
    half = half_width(robot)
    frames = []
    for n, axes in enumerate(views(robot)):
        img = _empty_view().copy()
        px, g = project(pts, axes, half), project(goal, axes, half)[None]
        radius = tolerance / (2 * half) * (SIZE - 1)
        if n == 0 and radius >= 1.5:
            _stamp(img, g, _stencil(radius + 0.5, radius - 0.5), TOLERANCE)
        _stamp(img, _along(px), _stencil(LINK_WIDTH / 2), LINK)
        _stamp(img, px[:-1], _stencil(JOINT_RADIUS), JOINT)
        _stamp(img, g, _stencil(GOAL_RADIUS), GOAL)
        _stamp(img, px[-1:], _stencil(TOOL_RADIUS), TOOL)
        frames.append(img)
    return np.concatenate(frames, axis=1)


def arm_images(robot, q, goal, tolerance: float) -> tuple[np.ndarray, ...]:
    """:func:`arm_image` of each of B poses q [B, J] and goals [B, G]."""
    pts = arm_points(robot, q)
    return tuple(arm_image(robot, None, g, tolerance, points=p) for p, g in zip(pts, np.asarray(goal)))


@functools.cache
def _empty_view() -> np.ndarray:
    """A view's background with the axes through the base (which every view
    projects to its centre)."""
    img = np.full((SIZE, SIZE, 3), BACKGROUND, np.uint8)
    mid = (SIZE - 1) // 2
    img[mid, :] = img[:, mid] = AXES
    img.flags.writeable = False
    return img


@functools.cache
def _stencil(radius: float, inner: float = -1.0) -> np.ndarray:
    """[K, 2] int pixel offsets (row, column) within ``radius`` of the
    origin and beyond ``inner``: a disc, or a ring."""
    r = math.ceil(radius)
    grid = np.arange(-r, r + 1)
    offsets = np.stack(np.meshgrid(grid, grid, indexing="ij"), axis=-1).reshape(-1, 2)
    d2 = np.sum(offsets**2, axis=-1)
    return offsets[(d2 <= radius**2) & (d2 > (inner**2 if inner > 0 else -1.0))]


def _along(points: np.ndarray) -> np.ndarray:
    """[M, 2] points every half pixel or closer along the polyline through
    ``points`` [N, 2], its vertices included."""
    a, b = points[:-1], points[1:]
    counts = np.ceil(2 * np.linalg.norm(b - a, axis=-1)).astype(np.int64) + 1
    segment = np.repeat(np.arange(len(a)), counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    t = (np.arange(counts.sum()) - first) / np.maximum(counts[segment] - 1, 1)
    return a[segment] + t[:, None] * (b - a)[segment]


def _stamp(img: np.ndarray, centres: np.ndarray, stencil: np.ndarray, color):
    """Paints ``stencil`` around each of ``centres`` [N, 2] (row, column;
    rounded to the nearest pixel), clipped to the image."""
    px = (np.rint(centres).astype(np.int64)[:, None, :] + stencil[None]).reshape(-1, 2)
    ok = (px[:, 0] >= 0) & (px[:, 0] < img.shape[0]) & (px[:, 1] >= 0) & (px[:, 1] < img.shape[1])
    img[px[ok, 0], px[ok, 1]] = color
