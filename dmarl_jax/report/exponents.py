"""What the reward's exponent ``n`` and scale ``beta`` do (eq. (4) and (5)),
the analysis behind notebooks/reward_exponents.ipynb.

- The shapes: eq. (4) and (5) over distance for several ``n``
  (:func:`goal_curves`, :func:`punishment_curves`, :func:`goal_range`,
  :func:`punishment_growth`) and how many steps of punishment one goal bonus
  outweighs (:func:`bonus_per_step`).
- Episodes to convergence per setting with a bootstrap CI of the censored
  mean (:func:`censored_summary`, :func:`summaries`), as a text table
  (:func:`convergence_table`), and which settings differ detectably from a
  reference (:func:`disjoint`, :func:`detectably`).
- ``beta`` as a common scale of both equations: one config run for several
  ``beta`` with the same keys (:func:`common_scale_runs`) and how far those
  runs stay identical (:func:`divergence`).

The conclusions written from these numbers are in
:mod:`dmarl_jax.report.exponent_text`.

"Detectably" means disjoint 95% CIs of the censored mean: a conservative
reading, not a formal test.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from dmarl_jax import config as C, train
from dmarl_jax.config import grids
from dmarl_jax.core import rewards
from dmarl_jax.engine import plan
from dmarl_jax.report import metrics

__all__ = [
    "ScaleRuns",
    "bonus_per_step",
    "censored_summary",
    "common_scale_runs",
    "convergence_table",
    "detectably",
    "disjoint",
    "divergence",
    "goal_curves",
    "goal_range",
    "punishment_curves",
    "punishment_growth",
    "setting_index",
    "summaries",
]


# -- the shapes of eq. (4) and (5) ---------------------------------------------------


def goal_curves(p, d, ns) -> np.ndarray:
    """[len(ns), len(d)] eq. (4), ``goal_beta / (1 + d**n)``, for each n.

    Args:
      p: :class:`dmarl_jax.core.rewards.RewardParams` (its ``goal_n`` is
        replaced by each n).
      d: [D] distances.
      ns: exponents.
    """
    d = jnp.asarray(d, jnp.float32)
    one = lambda n: rewards.goal_reward(d, p._replace(goal_n=n))
    return np.asarray(jax.vmap(one)(jnp.asarray(ns, jnp.float32)))


def punishment_curves(p, d, ns) -> np.ndarray:
    """[len(ns), len(d)] eq. (5), ``-step_beta d**n - epsilon`` (negative),
    for each n (``p.step_n`` replaced by it); arguments as :func:`goal_curves`."""
    d = jnp.asarray(d, jnp.float32)
    one = lambda n: rewards.punishment(d, p._replace(step_n=n))
    return np.asarray(jax.vmap(one)(jnp.asarray(ns, jnp.float32)))


def goal_range(p, tolerance: float, ns, points: int = 101) -> tuple[float, float]:
    """(lowest, highest) eq. (4) in units of its beta over distances
    ``[0, tolerance]`` (``points`` of them) and every n in ``ns``: the only
    distances at which eq. (4) is ever evaluated, since an episode ends as
    soon as the goal is within the tolerance."""
    goal = goal_curves(p, np.linspace(0.0, tolerance, points), ns) / float(p.goal_beta)
    return float(goal.min()), float(goal.max())


def punishment_growth(p, ns, near: float = 2.0, far: float = 20.0) -> np.ndarray:
    """[len(ns)] eq. (5) at distance ``far`` over eq. (5) at ``near``, per n
    (``(far / near)**n`` when epsilon is 0)."""
    pun = punishment_curves(p, [near, far], ns)
    return pun[:, 1] / pun[:, 0]


def bonus_per_step(p, tolerance: float, d, step_beta: float | None = None) -> np.ndarray:
    """How many steps of punishment at distance ``d`` one goal bonus
    outweighs: eq. (4) at ``d = tolerance`` (the smallest bonus an episode
    that reaches the goal can get, for n > 0) over minus eq. (5) at ``d``.

    Args:
      p: :class:`dmarl_jax.core.rewards.RewardParams`.
      tolerance: the goal's tolerance.
      d: distances (a scalar or an array).
      step_beta: eq. (5)'s beta instead of ``p.step_beta`` (None: keep it).

    Returns:
      an array of the shape of ``d``.
    """
    if step_beta is not None:
        p = p._replace(step_beta=jnp.float32(step_beta))
    bonus = rewards.goal_reward(jnp.float32(tolerance), p)
    return np.asarray(bonus / -rewards.punishment(jnp.asarray(d, jnp.float32), p))


# -- episodes to convergence -----------------------------------------------------------


def censored_summary(success, steps, definition: str = metrics.DEFAULT_DEFINITION) -> dict:
    """:func:`dmarl_jax.report.metrics.summarize` of one setting's R runs
    ([R, K] ``success`` and ``steps``), plus ``cens_low`` and ``cens_high``:
    the bootstrap 95% CI of ``mean_censored``, the mean episodes to
    convergence with a run that never converged counted as K."""
    e = metrics.episodes_to_convergence(success, steps, definition)
    censored = np.where(e >= 0, e, np.shape(success)[-1]).astype(float)
    s = metrics.summarize(success, steps, definition)
    s["cens_low"], s["cens_high"] = metrics.bootstrap_ci(censored)
    return s


def summaries(res, definition: str = metrics.DEFAULT_DEFINITION) -> list[dict]:
    """One :func:`censored_summary` per setting of an experiment's result
    (:class:`dmarl_jax.engine.execute.ExperimentResult`), in its order."""
    return [
        censored_summary(res.arrays["success"][i], res.arrays["steps"][i], definition)
        for i in range(len(res.overrides))
    ]


def convergence_table(labels: Mapping[str, Sequence[str]], stats: Sequence[dict], success: bool = False) -> str:
    """A text table of episodes to convergence, one row per setting.

    Args:
      labels: {column title: one text per setting}, the first columns
        (right-aligned where every text is a number, else left-aligned).
      stats: one :func:`censored_summary` per setting.
      success: add a column of the success rate over all episodes.

    Returns:
      the table: the label columns, the fraction of runs that converged, the
      mean over those and its 95% CI, the censored mean and its 95% CI.
    """

    def numeric(col):
        try:
            return all(float(v) == float(v) for v in col)
        except ValueError:
            return False

    # Numbers right-aligned, other labels left-aligned.
    align = {t: ">" if numeric(col) else "<" for t, col in labels.items()}
    widths = {t: max([len(t)] + [len(v) for v in col]) for t, col in labels.items()}
    ci = lambda lo, hi: f"[{lo:5.1f}, {hi:5.1f}]"
    head = " ".join(f"{t:{align[t]}{w}}" for t, w in widths.items())
    head += f" {'conv.':>6} {'mean':>6} {'95% CI':>14} {'censored':>9} {'95% CI':>14}"
    head += f" {'success':>8}" if success else ""
    rows = [head]
    for i, s in enumerate(stats):
        row = " ".join(f"{labels[t][i]:{align[t]}{w}}" for t, w in widths.items())
        row += (
            f" {s['converged']:>6.2f} {s['mean']:>6.1f} {ci(s['ci_low'], s['ci_high']):>14}"
            f" {s['mean_censored']:>9.1f} {ci(s['cens_low'], s['cens_high']):>14}"
        )
        row += f" {s['success_rate']:>8.2f}" if success else ""
        rows.append(row)
    return "\n".join(rows)


def disjoint(a: dict, b: dict) -> bool:
    """Whether two settings' 95% CIs of the censored mean are disjoint."""
    return a["cens_high"] < b["cens_low"] or b["cens_high"] < a["cens_low"]


def detectably(stats: Sequence[dict], ref: int) -> tuple[list[int], list[int]]:
    """(faster, slower): the indices of the settings whose censored mean is
    detectably lower, respectively higher, than that of setting ``ref``."""
    r = stats[ref]
    differ = [i for i, s in enumerate(stats) if i != ref and disjoint(s, r)]
    return (
        [i for i in differ if stats[i]["mean_censored"] < r["mean_censored"]],
        [i for i in differ if stats[i]["mean_censored"] > r["mean_censored"]],
    )


def setting_index(overrides: Sequence[dict], values: Mapping) -> int:
    """The index of the first setting whose overrides hold every ``values``
    item (``{"reward.n": 2.0}``, say).

    Raises:
      ValueError: no setting does.
    """
    for i, ov in enumerate(overrides):
        if all(k in ov and ov[k] == v for k, v in values.items()):
            return i
    raise ValueError(f"no setting has {dict(values)}")


# -- beta as a common scale -------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class ScaleRuns:
    """One config's runs for several ``reward.beta``, all with the same keys."""

    betas: tuple[float, ...]
    steps: np.ndarray  #: [len(betas), R, K] steps per episode
    success: np.ndarray  #: [len(betas), R, K] bool


def common_scale_runs(cfg: dict, betas: Sequence[float]) -> ScaleRuns:
    """Runs a config of one setting once per ``reward.beta`` in ``betas``,
    with the keys of the config's own experiment for every beta, as one
    compiled batch: a run at ``beta = 1`` (when the config's beta is 1) is
    the experiment's run of the same restart, step for step.

    With one beta for both equations, q_init = 0 and epsilon = 0, every
    reward, TD error and Q value scales with beta, so in exact arithmetic
    every run is the same for every beta > 0; in float32 they may differ
    (:func:`divergence`).

    Raises:
      ValueError: the config has a sweep of several settings, or splits beta
        between the equations (``reward.goal_beta`` or ``reward.step_beta``
        set), where ``reward.beta`` would scale nothing.
    """
    if grids.count(cfg) != 1:
        raise ValueError("common_scale_runs takes a config of one setting, not a sweep")
    if any(cfg["reward"].get(k) is not None for k in ("goal_beta", "step_beta")):
        raise ValueError("the config splits beta (reward.goal_beta / reward.step_beta): reward.beta scales nothing")
    restarts = cfg["experiment"]["restarts"]
    params = plan.stack_params([C.params(C.set_value(cfg, "reward.beta", float(b))) for b in betas], restarts)
    keys = plan.run_keys(cfg["experiment"]["seed"], [grids.setting_id({})] * len(betas), restarts)
    out = jax.block_until_ready(jax.jit(train.make_train_batch(C.train_spec(cfg)))(keys, params))
    shape = (len(betas), restarts, -1)
    return ScaleRuns(
        tuple(float(b) for b in betas), np.asarray(out.steps).reshape(shape), np.asarray(out.success).reshape(shape)
    )


def divergence(steps, ref: int) -> list[tuple[int, list[int]]]:
    """How far a batch of runs stays identical to the runs of setting ``ref``.

    Args:
      steps: [S, R, K] steps per episode of S settings with the same keys.
      ref: the reference setting.

    Returns:
      per setting, (runs whose every episode has the reference run's step
      count, the sorted first differing episodes of the others).
    """
    steps = np.asarray(steps)
    out = []
    for s in steps:
        same = np.all(s == steps[ref], axis=-1)
        first = np.argmax(s != steps[ref], axis=-1)[~same]
        out.append((int(same.sum()), sorted(int(e) for e in first)))
    return out
