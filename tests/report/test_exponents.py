"""dmarl_jax.report.exponents against hand-computed values and plain NumPy:
the shapes of eq. (4) and (5), the censored statistics and the runs at a
common beta."""

from types import SimpleNamespace

import numpy as np
import pytest

from dmarl_jax import config as C
from dmarl_jax.engine import execute
from dmarl_jax.report import exponents as X


@pytest.fixture(scope="module")
def planar():
    """The planar protocol (one beta = 1 and n = 2 for both equations, epsilon 0), tiny."""
    cfg = C.load(C.shipped_path("paper_planar.toml"))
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
