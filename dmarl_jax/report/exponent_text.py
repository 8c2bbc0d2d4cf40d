"""The conclusions of notebooks/reward_exponents.ipynb as Markdown
paragraphs written from the numbers of :mod:`dmarl_jax.report.exponents`
(the ``*_paragraph`` functions), so that the text follows the numbers, and
the settings' labels and CI texts they are made of.

"Detectably" means disjoint 95% CIs of the censored mean
(:func:`dmarl_jax.report.exponents.disjoint`): a conservative reading, not
a formal test.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from dmarl_jax.report.exponents import detectably, disjoint

__all__ = [
    "bonus_paragraph",
    "ci_text",
    "common_beta_paragraph",
    "kind_label",
    "kinds_paragraph",
    "noise_paragraph",
    "quick_note",
    "setting_label",
    "shapes_paragraph",
    "sweep_paragraph",
]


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
      goal_lo, goal_hi: :func:`dmarl_jax.report.exponents.goal_range` over ``ns``.
      ns: the exponents, ascending.
      growth: :func:`dmarl_jax.report.exponents.punishment_growth` of each
        n, from ``near`` to ``far``.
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
      bonus: {protocol: :func:`dmarl_jax.report.exponents.bonus_per_step`
        at distance ``d`` and the protocol's eq. (5) beta}.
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
      stats, overrides: per setting,
        :func:`dmarl_jax.report.exponents.censored_summary` and the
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
      betas: the scales run
        (:attr:`dmarl_jax.report.exponents.ScaleRuns.betas`), one of them 1.
      stats: :func:`dmarl_jax.report.exponents.censored_summary` of each.
      diverged: :func:`dmarl_jax.report.exponents.divergence` against beta = 1.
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
      estimates: {where it ran:
        :func:`dmarl_jax.report.exponents.censored_summary`}.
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
      stats: :func:`dmarl_jax.report.exponents.censored_summary` of each.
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
