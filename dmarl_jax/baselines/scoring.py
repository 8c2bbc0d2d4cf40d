"""Runs of any learner scored alike: episodes and environment steps to
convergence under the library's definitions, the converged fraction, final
success, bootstrap CIs. A run is its episodes in the order they ended, so
runs of unequal length (PPO's parallel envs end different numbers of
episodes) are scored as they are, none cut to the shortest."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dmarl_jax.report import metrics

#: The fewest episodes a run is scored on.
MIN_EPISODES = 10

Run = tuple[np.ndarray, np.ndarray, np.ndarray]  # success [K], steps [K], env_steps [K]


def tabular_runs(success, steps) -> list[Run]:
    """[R, K] arrays of a tabular experiment as runs: one environment, so
    env_steps is the running sum of the episodes' steps."""
    success, steps = np.asarray(success, bool), np.asarray(steps, np.int64)
    return [(success[r], steps[r], np.cumsum(steps[r])) for r in range(success.shape[0])]


def score(
    runs: Sequence[Run], definition: str = metrics.DEFAULT_DEFINITION, last: int = 10, n_boot: int = 2000, seed: int = 0
) -> dict:
    """Statistics over runs.

    Returns:
      dict: ``runs``; ``converged`` (fraction); ``episodes_median`` (the
      first converged episode's 0-based index, over converged runs);
      ``env_steps_median``, ``env_steps_mean`` and its bootstrap 95% CI
      ``env_steps_ci_low``/``env_steps_ci_high`` (environment steps up to
      the end of the first converged episode, over converged runs);
      ``final_success_rate`` (the last ``last`` episodes of every run) and
      its bootstrap CI; ``episodes_mean`` (episodes per run). A run of
      fewer than :data:`MIN_EPISODES` episodes counts as not converged
      (every definition looks at windows of up to that many).
    """
    conv_e, conv_steps, final = [], [], []
    for success, steps, env_steps in runs:
        e = -1
        if len(success) >= MIN_EPISODES:
            e = int(metrics.episodes_to_convergence(success[None], steps[None], definition)[0])
        if e >= 0:
            conv_e.append(e)
            conv_steps.append(int(env_steps[e]))
        final.append(float(np.mean(success[-last:])) if len(success) else 0.0)
    nan = float("nan")
    lo, hi = metrics.bootstrap_ci(np.asarray(conv_steps), n_boot=n_boot, seed=seed)
    f_lo, f_hi = metrics.bootstrap_ci(np.asarray(final), n_boot=n_boot, seed=seed)
    return {
        "definition": definition,
        "runs": len(runs),
        "converged": len(conv_e) / max(len(runs), 1),
        "episodes_median": float(np.median(conv_e)) if conv_e else nan,
        "env_steps_median": float(np.median(conv_steps)) if conv_steps else nan,
        "env_steps_mean": float(np.mean(conv_steps)) if conv_steps else nan,
        "env_steps_ci_low": lo,
        "env_steps_ci_high": hi,
        "final_success_rate": float(np.mean(final)) if final else nan,
        "final_ci_low": f_lo,
        "final_ci_high": f_hi,
        "episodes_mean": float(np.mean([len(r[0]) for r in runs])) if runs else nan,
    }
