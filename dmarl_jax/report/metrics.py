"""Episodes to convergence under named definitions, and their statistics:
per setting (:func:`summarize`), the best restart (:func:`best_run`), a
learning curve's mean and CI (:func:`mean_ci`), and the zigzag of a path
near its goal (:func:`path_ratio`, :func:`sign_flips`).

The definitions themselves (the paper does not define "the point at which
convergence is achieved", so several are offered: docs/convergence.md) are
:mod:`dmarl_jax.core.convergence`'s, re-exported here: every one returns,
per run, the index of the first converged episode, or -1 when the run
never converged.
"""

from __future__ import annotations

import math

import numpy as np

# The definitions themselves: one list, read by the config schema too.
from dmarl_jax.core.convergence import (
    DEFAULT_DEFINITION,
    DEFINITIONS,
    NEVER,
    Definition,
    first_streak,
    steps_plateau,
    success_thereafter,
    sustained_success,
)

__all__ = [
    "DEFAULT_DEFINITION",
    "DEFINITIONS",
    "NEVER",
    "Definition",
    "best_run",
    "bootstrap_ci",
    "converged_ci",
    "episodes_to_convergence",
    "first_streak",
    "mean_ci",
    "path_ratio",
    "sign_flips",
    "steps_plateau",
    "success_thereafter",
    "summarize",
    "sustained_success",
]


def episodes_to_convergence(success, steps, definition: str = DEFAULT_DEFINITION) -> np.ndarray:
    """[...] first converged episode (0-based) per run, NEVER (-1) if none.

    Args:
      success: [..., K] bool.
      steps: [..., K] steps per episode.
      definition: a key of :data:`DEFINITIONS`.
    """
    if definition not in DEFINITIONS:
        raise ValueError(f"definition must be one of {tuple(DEFINITIONS)}, got {definition!r}")
    return DEFINITIONS[definition].fn(np.asarray(success), np.asarray(steps))


def bootstrap_ci(x: np.ndarray, n_boot: int = 2000, level: float = 0.95, seed: int = 0):
    """Percentile bootstrap CI of the mean of x (1-D); (nan, nan) if empty."""
    x = np.asarray(x, np.float64)
    if x.size == 0:
        return (float("nan"), float("nan"))
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(n_boot, x.size))].mean(axis=1)
    lo, hi = np.quantile(means, [(1 - level) / 2, 1 - (1 - level) / 2])
    return float(lo), float(hi)


def converged_ci(
    success, steps, definition: str = DEFAULT_DEFINITION, n_boot: int = 2000, seed: int = 0
) -> tuple[float, float]:
    """Percentile bootstrap 95% CI of the fraction of R runs that converged
    (each run 1 or 0 under ``definition``).

    Args:
      success, steps: [R, K].
    """
    e = episodes_to_convergence(success, steps, definition)
    return bootstrap_ci((e >= 0).astype(np.float64), n_boot=n_boot, seed=seed)


def summarize(
    success, steps, definition: str = DEFAULT_DEFINITION, last: int = 10, n_boot: int = 2000, seed: int = 0
) -> dict:
    """Statistics of one setting's R runs.

    Args:
      success, steps: [R, K].

    Returns:
      dict with ``mean``, ``median``, ``best``, ``worst`` and the bootstrap 95%
      CI (``ci_low``, ``ci_high``) of episodes to convergence over the runs
      that converged; ``converged`` (fraction of runs); ``mean_censored``
      (never-converged runs counted as K: a lower bound on the true mean);
      ``success_rate`` over all episodes and ``final_success_rate`` over the
      last ``last``; ``final_steps``, mean steps of the successful episodes
      among the last ``last``. Episodes to convergence is the 0-based index
      of the first converged episode: the number of episodes run before it.
    """
    success = np.asarray(success, bool)
    steps = np.asarray(steps)
    R, K = success.shape
    e = episodes_to_convergence(success, steps, definition)
    conv = e[e >= 0]
    nan = float("nan")
    lo, hi = bootstrap_ci(conv, n_boot=n_boot, seed=seed)
    tail_s = success[:, -last:]
    tail_steps = steps[:, -last:]
    final_steps = float(tail_steps[tail_s].mean()) if tail_s.any() else nan
    return {
        "definition": definition,
        "runs": R,
        "converged": float(conv.size / R),
        "mean": float(conv.mean()) if conv.size else nan,
        "median": float(np.median(conv)) if conv.size else nan,
        "best": int(conv.min()) if conv.size else -1,
        "worst": int(conv.max()) if conv.size else -1,
        "ci_low": lo,
        "ci_high": hi,
        "mean_censored": float(np.where(e >= 0, e, K).mean()),
        "success_rate": float(success.mean()),
        "final_success_rate": float(tail_s.mean()),
        "final_steps": final_steps,
    }


def best_run(success, steps, definition: str = DEFAULT_DEFINITION) -> int:
    """The paper's "best case": the restart that converged first under
    ``definition`` (ties: the lowest index); when none converged, the one
    with the highest success rate.

    Args:
      success, steps: [R, K].
    """
    e = episodes_to_convergence(success, steps, definition)
    if np.any(e >= 0):
        return int(np.argmin(np.where(e >= 0, e, np.iinfo(np.int64).max)))
    return int(np.argmax(np.asarray(success, float).mean(axis=-1)))


def mean_ci(x: np.ndarray, level_z: float = 1.96):
    """Pointwise mean of x [R, K] over axis 0 and its normal-approximation
    95% CI, mean +- z s / sqrt(R) (zero width for R = 1).

    Returns:
      (mean, low, high), each [K].
    """
    x = np.asarray(x, np.float64)
    m = x.mean(axis=0)
    if x.shape[0] < 2:
        return m, m, m
    half = level_z * x.std(axis=0, ddof=1) / math.sqrt(x.shape[0])
    return m, m - half, m + half


# -- the zigzag near the goal (paper Sec. 5.1) ------------------------------------


def _valid_steps(positions: np.ndarray) -> np.ndarray:
    """[..., L] True where a NaN-padded path [..., L, 3] has a position."""
    return ~np.any(np.isnan(positions), axis=-1)


def path_ratio(positions, goal, tolerance) -> np.ndarray:
    r"""Path length of the end effector over the shortest path that reaches
    the goal's tolerance ball:

    .. math:: \rho = \sum_t \|p_{t+1} - p_t\| \,/\, \max(\|p_0 - g\| - \mathrm{tol}, \mathrm{tol})

    1 for a straight path (up to the last step's overshoot into the ball);
    the zigzag the paper describes (each agent sees only the sign of the
    Cartesian error, which flips whenever the tip crosses the goal's x or y)
    raises it. The denominator is floored at the tolerance so that an
    episode starting next to the goal does not divide by ~0.

    Args:
      positions: [..., L, 3] end-effector path, NaN after the episode's end.
      goal: [..., 3].
      tolerance: the success radius.

    Returns:
      [...] float64 ratios.
    """
    p = np.asarray(positions, np.float64)
    ok = _valid_steps(p)
    seg = np.linalg.norm(np.diff(p, axis=-2), axis=-1)
    length = np.sum(np.where(ok[..., 1:] & ok[..., :-1], seg, 0.0), axis=-1)
    d0 = np.linalg.norm(p[..., 0, :] - np.asarray(goal, np.float64), axis=-1)
    return length / np.maximum(d0 - tolerance, tolerance)


def sign_flips(positions, goal) -> np.ndarray:
    """Times the goal reaching index changes because the sign of the error
    on one axis flips (below to above the goal, or back), summed over the
    axes: the tip crossing the goal's x, y or z. A path that approaches the
    goal monotonically flips at most once per axis.

    Args:
      positions: [..., L, 3] end-effector path, NaN after the episode's end.
      goal: [..., 3].

    Returns:
      [...] int flips per path.
    """
    p = np.asarray(positions, np.float64)
    ok = _valid_steps(p)
    s = np.sign(np.asarray(goal, np.float64)[..., None, :] - p)  # [..., L, 3]
    flip = (s[..., 1:, :] * s[..., :-1, :] < 0) & (ok[..., 1:] & ok[..., :-1])[..., None]
    return np.sum(flip, axis=(-2, -1))
