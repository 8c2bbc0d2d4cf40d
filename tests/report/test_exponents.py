"""dmarl_jax.report.exponents against hand-computed values and plain NumPy:
the shapes of eq. (4) and (5), the censored statistics, the runs at a common
beta, and the text the notebook's conclusions are made of."""

from types import SimpleNamespace

import numpy as np
import pytest

from dmarl_jax import config as C
from dmarl_jax.engine import execute
from dmarl_jax.report import exponents as X
from dmarl_jax.sweep import builtin_config_path


@pytest.fixture(scope="module")
def planar():
    """The planar protocol (one beta = 1 and n = 2 for both equations, epsilon 0), tiny."""
    cfg = C.load(builtin_config_path("paper_planar.toml"))
    for key, value in [("experiment.restarts", 2), ("experiment.episodes", 3), ("env.max_steps", 40)]:
        cfg = C.set_value(cfg, key, value)
    return cfg


def stat(mean, low, high, converged=1.0):
    return {"mean_censored": mean, "cens_low": low, "cens_high": high, "converged": converged}


# -- shapes ----------------------------------------------------------------------------


def test_curves_are_eq_4_and_5(planar):
    p = C.params(planar).env.reward
    d = np.array([0.0, 0.5, 1.0, 2.0, 10.0, 40.0])
    ns = [0.0, 0.5, 2.0, 5.0]
    want_goal = np.array([1.0 / (1.0 + d**n) for n in ns])  # beta = 1; numpy's 0**0 is 1, as eq. (4)'s
    want_pun = np.array([-(d**n) for n in ns])
    np.testing.assert_allclose(X.goal_curves(p, d, ns), want_goal, rtol=1e-5)
    np.testing.assert_allclose(X.punishment_curves(p, d, ns), want_pun, rtol=1e-5, atol=1e-30)


def test_goal_range_punishment_growth_and_bonus(planar):
    p = C.params(planar).env.reward
    # On [0, 1]: 1 / (1 + d**n) runs from 1 (d = 0) to 1/2 (d = 1) for n > 0, and is 1/2 for n = 0.
    assert X.goal_range(p, 1.0, [0.0, 1.0, 3.0]) == pytest.approx((0.5, 1.0))
    assert X.goal_range(p, 1.0, [0.0]) == pytest.approx((0.5, 0.5))
    np.testing.assert_allclose(X.punishment_growth(p, [0.5, 1.0, 2.0, 5.0]), [10**0.5, 10.0, 100.0, 1e5], rtol=1e-5)
    # The bonus at d = tol = 1 is 1/2; one step at d = 10 costs step_beta * 100.
    assert float(X.bonus_per_step(p, 1.0, 10.0)) == pytest.approx(0.005, rel=1e-5)
    np.testing.assert_allclose(X.bonus_per_step(p, 1.0, [2.0, 10.0], step_beta=0.1), [1.25, 0.05], rtol=1e-5)


# -- statistics ---------------------------------------------------------------------------


def test_censored_summary_counts_never_as_K():
    K = 20
    success = np.zeros((2, K), bool)
    success[0] = True  # converged at episode 0 under every definition
    steps = np.where(success, 5, 100)
    s = X.censored_summary(success, steps)
    assert s["converged"] == 0.5 and s["mean"] == 0.0
    assert s["mean_censored"] == pytest.approx((0 + K) / 2)
    assert 0.0 <= s["cens_low"] <= s["mean_censored"] <= s["cens_high"] <= K
    never = X.censored_summary(np.zeros((3, K), bool), np.full((3, K), 100))
    assert (never["mean_censored"], never["cens_low"], never["cens_high"]) == (K, K, K)


def test_summaries_is_one_censored_summary_per_setting():
    res = SimpleNamespace(
        overrides=[{"a": 1}, {"a": 2}],
        arrays={
            "success": np.stack([np.ones((2, 12), bool), np.zeros((2, 12), bool)]),
            "steps": np.full((2, 2, 12), 7),
        },
    )
    out = X.summaries(res)
    assert [s["mean_censored"] for s in out] == [0.0, 12.0]


def test_disjoint_and_detectably():
    ref, inside, low, high = stat(50, 40, 60), stat(45, 35, 55), stat(20, 10, 30), stat(80, 70, 90)
    assert not X.disjoint(ref, inside) and X.disjoint(ref, low) and X.disjoint(high, ref)
    assert not X.disjoint(stat(50, 40, 60), stat(70, 60, 80))  # touching CIs overlap
    assert X.detectably([ref, inside, low, high], 0) == ([2], [3])
    assert X.detectably([ref, inside], 0) == ([], [])


def test_setting_index():
    ovs = [
        {"reward.n": 0.0, "reward.step_beta": 1.0},
        {"reward.n": 2.0, "reward.step_beta": 0.1},
        {"reward.n": 2.0, "reward.step_beta": 1.0},
    ]
    assert X.setting_index(ovs, {"reward.n": 2.0}) == 1
    assert X.setting_index(ovs, {"reward.n": 2.0, "reward.step_beta": 1.0}) == 2
    with pytest.raises(ValueError, match="no setting"):
        X.setting_index(ovs, {"reward.n": 3.0})


def test_convergence_table():
    s = {
        "converged": 0.5,
        "mean": 12.25,
        "ci_low": 3.0,
        "ci_high": 20.0,
        "mean_censored": 16.0,
        "cens_low": 9.5,
        "cens_high": 22.0,
        "success_rate": 0.75,
    }
    text = X.convergence_table({"n": ["0", "10"], "reward": ["a", "bb"]}, [s, s], success=True)
    lines = text.splitlines()
    assert len(lines) == 3
    assert lines[0].split() == ["n", "reward", "conv.", "mean", "95%", "CI", "censored", "95%", "CI", "success"]
    assert lines[1].startswith(" 0 a     ")  # numbers right-aligned, other labels left-aligned
    assert lines[2] == "10 bb       0.50   12.2 [  3.0,  20.0]      16.0 [  9.5,  22.0]     0.75"
    assert len({len(line) for line in lines}) == 1
    assert "success" not in X.convergence_table({"n": ["0"]}, [s])


# -- beta as a common scale ---------------------------------------------------------------


def test_divergence():
    ref = np.array([[5, 6, 7], [9, 9, 9]])
    steps = np.stack([ref, ref, np.array([[5, 6, 8], [1, 9, 9]])])
    assert X.divergence(steps, 0) == [(2, []), (2, []), (0, [0, 2])]


@pytest.mark.slow
def test_common_scale_runs_are_the_experiment_and_scale_exactly(planar):
    runs = X.common_scale_runs(planar, [1.0, 2.0, 0.25])
    R, K = 2, 3
    assert runs.betas == (1.0, 2.0, 0.25) and runs.steps.shape == runs.success.shape == (3, R, K)
    # beta = 1 is the experiment itself, with its keys.
    res = execute.run_experiment(planar)
    np.testing.assert_array_equal(runs.steps[0], res.arrays["steps"][0])
    np.testing.assert_array_equal(runs.success[0], res.arrays["success"][0])
    # A power of two scales every float32 reward and Q value exactly: the same runs.
    assert X.divergence(runs.steps, 0) == [(R, []), (R, []), (R, [])]


def test_common_scale_runs_refuses_what_beta_cannot_scale(planar):
    with pytest.raises(ValueError, match="splits beta"):
        X.common_scale_runs(C.set_value(planar, "reward.step_beta", 1.0), [1.0])
    sweep = C.validate({**planar, "sweep": {"grid": {"reward.n": [1.0, 2.0]}}})
    with pytest.raises(ValueError, match="one setting"):
        X.common_scale_runs(sweep, [1.0])


# -- text ---------------------------------------------------------------------------------


def test_labels_and_ci_text():
    assert X.ci_text(stat(52.14, 38.5, 65.25)) == "52.1 [38.5, 65.2]"
    assert X.setting_label({"reward.n": 2.0, "reward.step_beta": 1e-4}) == "n = 2, eq. (5) beta 0.0001"
    assert X.kind_label({"reward.kind": "discrete", "reward.step_value": -1.0}) == "discrete (1, -1, -1)"
    assert X.kind_label({"reward.kind": "authors"}) == "authors (elbow rule)"
    assert X.kind_label({"reward.kind": "continuous"}) == "continuous eq. (4)/(5)"
    assert "4 restarts x 20 episodes" in X.quick_note(4, 20)


def test_shapes_and_bonus_paragraphs():
    text = X.shapes_paragraph(0.5, 1.0, [0.5, 5.0], [3.1623, 1e5])
    assert "between 0.50 beta and 1.00 beta" in text and "3.16x to 1e+05x from d = 2 to d = 20" in text
    assert "n goes from 0.5 to 5" in text
    text = X.bonus_paragraph({"planar": 0.005, "scara": 5e6, "other": 1.0}, 10.0)
    assert "0.005 on the planar protocol, 5e+06 on the scara protocol" in text
    assert "the planar agents' returns are almost all eq. (5)" in text
    assert "the scara agents' almost all eq. (4) whenever they reach the goal" in text
    assert "the other agents' a mix of both equations" in text


def test_sweep_paragraph():
    ovs = [{"reward.n": n, "reward.step_beta": 1.0} for n in (0.0, 2.0, 5.0)]
    text = X.sweep_paragraph("planar", [stat(80, 70, 90), stat(50, 40, 60), stat(45, 35, 55)], ovs, 1, 30)
    assert text.startswith(
        "**planar, n x beta.** Censored mean episodes to convergence ranges from 45.0 [35.0, 55.0]"
        " (n = 5, eq. (5) beta 1) to 80.0 [70.0, 90.0] (n = 0, eq. (5) beta 1) over 3 settings"
    )
    assert "the reference n = 2, eq. (5) beta 1 gives 50.0 [40.0, 60.0]" in text
    assert text.endswith("1 of 2 settings differ detectably: faster none; slower n = 0, eq. (5) beta 1.")
    same = X.sweep_paragraph("scara", [stat(50, 40, 60)] * 3, ovs, 1, 30)
    assert "No setting differs detectably from it at 30 restarts: over n = 0 to 5" in same
    assert "ranges from 50.0 [40.0, 60.0] (n = 0, eq. (5) beta 1) to 50.0 [40.0, 60.0] (n = 5" in same  # ties: index


def test_common_beta_paragraph():
    s = stat(40.9, 29.8, 52.7)
    text = X.common_beta_paragraph([0.5, 1.0, 2.0], [s, s, s], [(30, []), (30, []), (29, [11])], 30)
    assert "in [0.5, 1.0, 2.0] left every run step-for-step identical to beta = 1 except 1/30 runs at beta 2" in text
    assert text.endswith("only the ratio of eq. (4)'s beta to eq. (5)'s can matter.")
    odd = X.common_beta_paragraph([1.0, 2.0], [s, stat(90, 80, 95)], [(30, []), (30, [])], 30)
    assert "identical to beta = 1, as" in odd and "inspect these runs" in odd


def test_noise_paragraph():
    text = X.noise_paragraph(
        "the planar protocol (n = 2, beta = 1)",
        {"section 2": stat(56.8, 43.6, 69.1), "section 4": stat(40.9, 29.8, 52.7)},
        30,
    )
    assert text.startswith("**Noise.** The planar protocol (n = 2, beta = 1) ran 2 times above")
    assert "56.8 [43.6, 69.1] (section 2), 40.9 [29.8, 52.7] (section 4)" in text
    assert "A spread of 15.9 episodes" in text and "30 restarts cannot resolve" in text


def test_kinds_paragraph_reads_the_claim():
    labels = ["authors (elbow rule)", "continuous eq. (4)/(5)", "discrete (1, 0, -1)", "discrete (1, -1, -1)"]
    cont, slow, same, fast = stat(50, 40, 60, 0.8), stat(90, 80, 95, 0.2), stat(55, 45, 65, 0.6), stat(10, 5, 20)
    both = X.kinds_paragraph("planar", labels, [same, cont, slow, slow])
    assert both.startswith("**planar, discrete vs continuous.** Continuous eq. (4)/(5): 50.0 [40.0, 60.0], 80% of runs")
    assert "discrete (1, 0, -1): 90.0 [80.0, 95.0], 20% converged (slower)" in both
    assert "the paper's claim holds: every discrete reward" in both
    assert both.endswith("(The protocol's elbow-rule reward: 55.0 [45.0, 65.0], 60% converged.)")
    part = X.kinds_paragraph("scara", labels[1:], [cont, same, slow])
    assert "(not detectably different)" in part and "elbow-rule" not in part
    assert (
        "holds only in part here: discrete (1, -1, -1) is detectably slower, the other discrete reward is not." in part
    )
    none = X.kinds_paragraph("scara", labels[1:], [cont, same, fast])
    assert "(faster)" in none and "the data do not support the paper's claim" in none
