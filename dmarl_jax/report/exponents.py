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
- The conclusions as Markdown paragraphs written from those numbers
  (the ``*_paragraph`` functions), so that the text follows the numbers.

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
    "bonus_paragraph",
    "bonus_per_step",
    "censored_summary",
    "ci_text",
    "common_beta_paragraph",
    "common_scale_runs",
    "convergence_table",
    "detectably",
    "disjoint",
    "divergence",
    "goal_curves",
    "goal_range",
    "kind_label",
    "kinds_paragraph",
    "noise_paragraph",
    "punishment_curves",
    "punishment_growth",
    "quick_note",
    "setting_index",
    "setting_label",
    "shapes_paragraph",
    "summaries",
    "sweep_paragraph",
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


# -- the conclusions, as text ------------------------------------------------------------


def ci_text(s: dict) -> str:
    """A setting's censored mean and its 95% CI: ``52.1 [38.5, 65.2]``."""
    return f"{s['mean_censored']:.1f} [{s['cens_low']:.1f}, {s['cens_high']:.1f}]"


def setting_label(ov: dict) -> str:
    """A setting of an n x eq. (5) beta sweep: ``n = 2, eq. (5) beta 1``."""
    return f"n = {ov['reward.n']:g}, eq. (5) beta {ov['reward.step_beta']:g}"


def kind_label(ov: dict) -> str:
    """A setting of a sweep over ``reward.kind``: ``discrete (1, 0, -1)``
    (goal, other steps, the step that hits the limit),
    ``continuous eq. (4)/(5)`` or ``authors (elbow rule)``."""
    if ov["reward.kind"] == "discrete":
        return f"discrete (1, {ov['reward.step_value']:g}, -1)"
    return {"authors": "authors (elbow rule)", "continuous": "continuous eq. (4)/(5)"}.get(
        ov["reward.kind"], ov["reward.kind"]
    )


def quick_note(restarts: int, episodes: int) -> str:
    """The warning above conclusions drawn from a smoke-test-sized run."""
    return (
        f"**Quick setting ({restarts} restarts x {episodes} episodes): the sentences below are "
        "generated as in the full run, but these numbers carry no statistical weight.**"
    )


def shapes_paragraph(
    goal_lo: float, goal_hi: float, ns: Sequence[float], growth: Sequence[float], near: float = 2.0, far: float = 20.0
) -> str:
    """What n does to eq. (4) and (5).

    Args:
      goal_lo, goal_hi: :func:`goal_range` over ``ns``.
      ns: the exponents, ascending.
      growth: :func:`punishment_growth` of each n, from ``near`` to ``far``.
    """
    return (
        f"**Shapes.** Within the tolerance the goal reward of eq. (4) lies between {goal_lo:.2f} beta and "
        f"{goal_hi:.2f} beta for every n tried, so n barely changes what reaching the goal is worth; it "
        f"reshapes eq. (5), whose punishment grows {growth[0]:.3g}x to {growth[-1]:.3g}x from d = {near:g} "
        f"to d = {far:g} as n goes from {ns[0]:g} to {ns[-1]:g}."
    )


def bonus_paragraph(bonus: Mapping[str, float], d: float) -> str:
    """Which equation dominates each protocol's returns.

    Args:
      bonus: {protocol: :func:`bonus_per_step` at distance ``d`` and the
        protocol's eq. (5) beta}.
    """

    def share(x):
        if x < 0.1:
            return "almost all eq. (5)"
        if x > 10:
            return "almost all eq. (4) whenever they reach the goal"
        return "a mix of both equations"

    worth = ", ".join(f"{x:.3g} on the {name} protocol" for name, x in bonus.items())
    returns = ", ".join(
        f"the {name} agents' " + ("returns are " if k == 0 else "") + share(x)
        for k, (name, x) in enumerate(bonus.items())
    )
    return f"One goal bonus is worth this many steps of punishment at d = {d:g}: {worth}. So {returns}."


def sweep_paragraph(name: str, stats: Sequence[dict], overrides: Sequence[dict], ref: int, restarts: int) -> str:
    """An n x eq. (5) beta sweep against its reference setting.

    Args:
      name: the robot or protocol, for the heading.
      stats, overrides: per setting, :func:`censored_summary` and the
        overrides (``reward.n``, ``reward.step_beta``).
      ref: the reference setting (the protocol's n and beta).
      restarts: runs per setting.
    """
    order = sorted(range(len(stats)), key=lambda i: (stats[i]["mean_censored"], i))
    best, worst = order[0], order[-1]
    text = (
        f"**{name}, n x beta.** Censored mean episodes to convergence ranges from {ci_text(stats[best])} "
        f"({setting_label(overrides[best])}) to {ci_text(stats[worst])} ({setting_label(overrides[worst])}) "
        f"over {len(stats)} settings; the reference {setting_label(overrides[ref])} gives "
        f"{ci_text(stats[ref])}. "
    )
    faster, slower = detectably(stats, ref)
    if not faster and not slower:
        ns = [ov["reward.n"] for ov in overrides]
        return text + (
            f"No setting differs detectably from it at {restarts} restarts: over n = {min(ns):g} to "
            f"{max(ns):g} and this range of eq. (5)'s beta, the sweep detects no effect of the "
            "reward's shape."
        )
    listed = lambda idx: "; ".join(setting_label(overrides[i]) for i in idx) or "none"
    return text + (
        f"{len(faster) + len(slower)} of {len(stats) - 1} settings differ detectably: "
        f"faster {listed(faster)}; slower {listed(slower)}."
    )


def common_beta_paragraph(
    betas: Sequence[float], stats: Sequence[dict], diverged: Sequence[tuple[int, list]], restarts: int
) -> str:
    """beta as a common scale of both equations.

    Args:
      betas: the scales run (:attr:`ScaleRuns.betas`), one of them 1.
      stats: :func:`censored_summary` of each.
      diverged: :func:`divergence` against beta = 1.
      restarts: runs per beta.
    """
    same = "left every run step-for-step identical to beta = 1"
    others = [f"{restarts - k}/{restarts} runs at beta {b:g}" for b, (k, _) in zip(betas, diverged) if k < restarts]
    if others:
        same += " except " + ", ".join(others) + " (float32 rounding, amplified by learning)"
    means = ", ".join(f"{ci_text(s)} (beta {b:g})" for b, s in zip(betas, stats))
    any_disjoint = any(disjoint(a, b) for i, a in enumerate(stats) for b in stats[i + 1 :])
    verdict = (
        ". Some CIs are disjoint, which the invariance does not predict: inspect these runs."
        if any_disjoint
        else ". beta alone is no tuning knob; only the ratio of eq. (4)'s beta to eq. (5)'s can matter."
    )
    return (
        f"**Common beta.** With the same keys, scaling both equations by beta in {list(betas)} {same}, as "
        f"the exact scale invariance predicts; the censored means are {means}{verdict}"
    )


def noise_paragraph(setting: str, estimates: Mapping[str, dict], restarts: int) -> str:
    """One setting estimated several times under different keys.

    Args:
      setting: what was run, e.g. ``the planar protocol (n = 2, beta = 1)``.
      estimates: {where it ran: :func:`censored_summary`}.
      restarts: runs per estimate.
    """
    means = [s["mean_censored"] for s in estimates.values()]
    runs = ", ".join(f"{ci_text(s)} ({where})" for where, s in estimates.items())
    return (
        f"**Noise.** {setting[:1].upper() + setting[1:]} ran {len(estimates)} times above under different "
        f"keys: {runs}. A spread of {max(means) - min(means):.1f} episodes between estimates of one setting "
        f"is the size of difference that {restarts} restarts cannot resolve."
    )


def kinds_paragraph(name: str, labels: Sequence[str], stats: Sequence[dict]) -> str:
    """Discrete against continuous rewards on one robot, the paper's claim
    that continuous rewards learn where discrete ones do not.

    Args:
      name: the robot, for the heading.
      labels: :func:`kind_label` of each setting; one is
        ``continuous eq. (4)/(5)``, those of the discrete ones start with
        ``discrete``, an ``authors (elbow rule)`` one is mentioned apart.
      stats: :func:`censored_summary` of each.
    """
    cont = list(labels).index("continuous eq. (4)/(5)")
    c = stats[cont]
    discrete = [i for i, lab in enumerate(labels) if lab.startswith("discrete")]
    faster, slower = detectably(stats, cont)
    verdict = lambda i: "slower" if i in slower else "faster" if i in faster else "not detectably different"
    parts = "; ".join(
        f"{labels[i]}: {ci_text(stats[i])}, {stats[i]['converged']:.0%} converged ({verdict(i)})" for i in discrete
    )
    text = (
        f"**{name}, discrete vs continuous.** Continuous eq. (4)/(5): {ci_text(c)}, {c['converged']:.0%} of "
        f"runs converged; {parts}. "
    )
    worse = [i for i in discrete if i in slower]
    if discrete and len(worse) == len(discrete):
        text += "On this robot the paper's claim holds: every discrete reward learns detectably slower."
    elif worse:
        text += (
            "The paper's claim holds only in part here: "
            + ", ".join(labels[i] for i in worse)
            + f" {'is' if len(worse) == 1 else 'are'} detectably slower, the other discrete "
            + ("reward is not." if len(discrete) - len(worse) == 1 else "rewards are not.")
        )
    else:
        text += "On this robot the data do not support the paper's claim: no discrete reward is detectably slower."
    if "authors (elbow rule)" in labels:
        a = stats[list(labels).index("authors (elbow rule)")]
        text += f" (The protocol's elbow-rule reward: {ci_text(a)}, {a['converged']:.0%} converged.)"
    return text
