"""Episodes to convergence under named definitions: per run, the index of
the first converged episode, or NEVER (-1) when the run never converged; a
run that never learned (a flat curve at the step limit) is never converged
under any of them.

The paper does not define "the point at which convergence is achieved", and
the number depends on the definition (docs/convergence.md), so several are
offered. :data:`DEFINITIONS` is their one list: the config schema offers
its names as ``metrics.definition`` and :mod:`dmarl_jax.report.metrics`
computes and summarises them. It lives in the lowest layer because both
read it and the config sits below the report; it is plain NumPy on the
per-episode success and steps of finished runs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

NEVER = -1


def _first_true(mask: np.ndarray) -> np.ndarray:
    """Index of the first True along the last axis, NEVER where none."""
    idx = np.argmax(mask, axis=-1)
    return np.where(np.any(mask, axis=-1), idx, NEVER)


def _suffix_all(mask: np.ndarray) -> np.ndarray:
    """out[..., t] = all(mask[..., t:])."""
    return np.flip(np.logical_and.accumulate(np.flip(mask, -1), axis=-1), -1)


def _window_sums(x: np.ndarray, w: int) -> np.ndarray:
    """[..., K - w + 1] sums of x over windows of length w."""
    cs = np.concatenate([np.zeros(x.shape[:-1] + (1,)), np.cumsum(x, axis=-1)], axis=-1)
    return cs[..., w:] - cs[..., :-w]


def _first_success_from(success: np.ndarray, start: np.ndarray) -> np.ndarray:
    """First successful episode at or after ``start`` (NEVER stays NEVER)."""
    K = success.shape[-1]
    ep = np.arange(K)
    ok = success & (ep >= np.where(start < 0, K, start)[..., None])
    return np.where(start < 0, NEVER, _first_true(ok))


def sustained_success(success, steps=None, window: int = 10, min_rate: float = 0.9):
    """Default. The first episode e (itself a success) from which every
    window of ``window`` consecutive episodes has a success rate of at least
    ``min_rate``, up to the end of the run. Windows shrink to K when K is
    shorter. Appending successes never makes convergence later.
    """
    success = np.asarray(success, bool)
    w = min(window, success.shape[-1])
    need = np.ceil(min_rate * w - 1e-9)
    passing = _window_sums(success.astype(np.int32), w) >= need
    start = _first_true(_suffix_all(passing))
    return _first_success_from(success, start)


def success_thereafter(success, steps=None, min_tail: int = 5):
    """The first episode from which every episode succeeds, with at least
    ``min_tail`` episodes left (min(min_tail, K) for short runs)."""
    success = np.asarray(success, bool)
    K = success.shape[-1]
    e = _first_true(_suffix_all(success))
    return np.where((e >= 0) & (K - e >= min(min_tail, K)), e, NEVER)


def first_streak(success, steps=None, streak: int = 3):
    """The first episode that starts ``streak`` consecutive successes. The
    most lenient definition: a run may fail often afterwards."""
    success = np.asarray(success, bool)
    k = min(streak, success.shape[-1])
    return _first_true(_window_sums(success.astype(np.int32), k) == k)


def steps_plateau(success, steps, window: int = 10, factor: float = 1.25, min_rate: float = 0.5):
    """The first episode from which the ``window``-episode moving average of
    steps stays at or below ``factor`` times the median steps of the last
    ``window`` episodes. A run whose last
    window succeeds less than ``min_rate`` of the time never converges."""
    success = np.asarray(success, bool)
    steps = np.asarray(steps, np.float64)
    w = min(window, steps.shape[-1])
    ma = _window_sums(steps, w) / w
    final_median = np.median(steps[..., -w:], axis=-1, keepdims=True)
    ok = _suffix_all(ma <= factor * final_median)
    start = _first_true(ok)
    learned = np.mean(success[..., -w:], axis=-1) >= min_rate
    return np.where(learned, start, NEVER)


@dataclasses.dataclass(frozen=True)
class Definition:
    """A definition: its name (the config's ``metrics.definition`` value),
    ``fn(success [..., K], steps [..., K]) -> [...]`` first converged
    episodes (NEVER where none), and one line of text for the tables."""

    name: str
    fn: Callable
    text: str


#: Every definition by name, the default first: the one list the config
#: schema's choices and the report's tables read.
DEFINITIONS = {
    d.name: d
    for d in (
        Definition(
            "sustained_success",
            sustained_success,
            "first success from which every 10-episode window has >= 90% successes",
        ),
        Definition(
            "success_thereafter", success_thereafter, "first episode from which every episode succeeds (>= 5 left)"
        ),
        Definition("first_streak", first_streak, "first of 3 consecutive successes"),
        Definition(
            "steps_plateau", steps_plateau, "10-episode mean steps stays <= 1.25 x final median; final success >= 50%"
        ),
    )
}
#: The default definition (the config's ``metrics.definition``).
DEFAULT_DEFINITION = "sustained_success"
