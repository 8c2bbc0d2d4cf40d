"""Convergence definitions on hand-made learning curves, and statistics."""

import numpy as np
import pytest

from dmarl_jax.report import metrics as M

K = 30


def curve(pattern):
    return np.array([c == "1" for c in pattern])


@pytest.mark.parametrize("name", list(M.DEFINITIONS))
def test_never_learning_never_converges(name):
    success = np.zeros((4, K), bool)
    steps = np.full((4, K), 400)  # a flat curve at the step limit
    assert (M.episodes_to_convergence(success, steps, name) == M.NEVER).all()


@pytest.mark.parametrize("name", ["sustained_success", "success_thereafter", "first_streak"])
def test_success_from_the_first_episode_converges_at_zero(name):
    success = np.ones((1, K), bool)
    steps = np.random.default_rng(0).integers(5, 300, size=(1, K))
    assert M.episodes_to_convergence(success, steps, name).tolist() == [0]


def test_hand_made_curves():
    #                       0         1         2
    #                       012345678901234567890123456789
    s = curve("000100111011111111111111111111")
    assert M.first_streak(s) == 6
    assert M.success_thereafter(s) == 10
    # Windows of 10 need 9 successes: the window 5..14 has 8 (misses 5 and
    # 9), the window 6..15 has 9, and every later one more; 6 is a success.
    assert M.sustained_success(s) == 6
    late_fail = curve("111111111111111111111111110000")
    assert M.success_thereafter(late_fail) == M.NEVER
    assert M.sustained_success(late_fail) == M.NEVER
    assert M.first_streak(late_fail) == 0


def test_steps_plateau():
    steps = np.array([400] * 10 + [30] * 20)
    success = steps < 400
    assert M.steps_plateau(success, steps) == 10
    assert M.steps_plateau(np.zeros(30, bool), np.full(30, 400)) == M.NEVER


def test_batched_over_leading_axes():
    s = np.stack([curve("000100111011111111111111111111"), np.ones(K, bool)])
    s = np.stack([s, s[::-1]])
    got = M.sustained_success(s)
    assert got.shape == (2, 2) and got.tolist() == [[6, 0], [0, 6]]


def test_summarize_counts_never_converged_apart():
    success = np.stack([np.ones(K, bool), curve("0" * 10 + "1" * 20), np.zeros(K, bool)])
    steps = np.where(success, 20, 400)
    s = M.summarize(success, steps, "success_thereafter")
    assert s["converged"] == pytest.approx(2 / 3)
    assert s["mean"] == pytest.approx(5.0) and s["median"] == pytest.approx(5.0)
    assert s["best"] == 0 and s["worst"] == 10
    assert s["mean_censored"] == pytest.approx((0 + 10 + K) / 3)
    assert s["ci_low"] <= s["mean"] <= s["ci_high"]
    assert s["final_success_rate"] == pytest.approx(2 / 3)
    assert s["final_steps"] == pytest.approx(20.0)


def test_bootstrap_ci_is_deterministic_and_sane():
    x = np.random.default_rng(1).normal(10, 2, size=200)
    lo, hi = M.bootstrap_ci(x)
    assert (lo, hi) == M.bootstrap_ci(x)
    assert lo < x.mean() < hi and hi - lo < 1.0
    assert all(np.isnan(M.bootstrap_ci(np.array([]))))


def test_unknown_definition():
    with pytest.raises(ValueError, match="definition must be one of"):
        M.episodes_to_convergence(np.ones(3, bool), np.ones(3), "fastest")


def test_path_ratio_and_sign_flips_hand_computed():
    nan = np.nan
    goal = np.array([10.0, 0.0, 0.0])
    # Straight from x = 0 to x = 9.5 in steps of 2.375: length 9.5, shortest 10 - 1 = 9.
    straight = np.array([[x, 0.0, 0.0] for x in np.linspace(0, 9.5, 5)] + [[nan] * 3])
    assert M.path_ratio(straight, goal, 1.0) == pytest.approx(9.5 / 9.0)
    assert M.sign_flips(straight, goal) == 0
    # A zigzag across y = 0 near the goal: 3 flips of the y error's sign.
    zig = np.array([[0, 0, 0], [6, 1, 0], [7, -1, 0], [8, 1, 0], [9, -1, 0], [nan, nan, nan]], float)
    length = 6.0827625 + 3 * np.sqrt(5.0)  # |(6, 1)| + three |(1, +-2)|
    assert M.path_ratio(zig, goal, 1.0) == pytest.approx(length / 9.0, rel=1e-6)
    # y error: 0 (no sign), then -1, +1, -1, +1: three flips.
    assert M.sign_flips(zig, goal) == 3
    # Batched over leading axes; a start inside the ball divides by the tolerance.
    both = np.stack([straight, zig])
    np.testing.assert_allclose(M.path_ratio(both, np.stack([goal, goal]), 1.0), [9.5 / 9, length / 9])
    near = np.array([[9.5, 0, 0], [9.6, 0, 0]])
    assert M.path_ratio(near, goal, 1.0) == pytest.approx(0.1 / 1.0)


def summary_curves():
    """Four runs of K = 12 episodes; successful episodes take 10 + their index steps, failed ones 400."""
    success = np.stack(
        [
            curve("111111111111"),  # first_streak: 0
            curve("000011100001"),  # 4 (episodes 4-6)
            curve("010110111011"),  # 6 (episodes 6-8)
            curve("110110110110"),
        ]
    )  # never: streaks of 2 only
    steps = np.where(success, 10 + np.arange(12), 400)
    return success, steps


def test_summarize_statistics_by_hand():
    success, steps = summary_curves()
    s = M.summarize(success, steps, "first_streak", last=4)
    assert s["definition"] == "first_streak" and s["runs"] == 4
    # Converged runs at 0, 4 and 6; the fourth never.
    assert s["converged"] == 0.75
    assert s["mean"] == pytest.approx(10 / 3)  # (0 + 4 + 6) / 3: the never-converged run left out
    assert s["median"] == 4.0 and s["best"] == 0 and s["worst"] == 6
    assert s["mean_censored"] == pytest.approx(5.5)  # (0 + 4 + 6 + 12) / 4
    # Successes: 12 + 4 + 8 + 8 = 32 of 48 episodes.
    assert s["success_rate"] == pytest.approx(2 / 3)
    # The last 4 episodes (8..11) hold 4 + 1 + 3 + 2 = 10 successes of 16 (the first 4 hold 9).
    assert s["final_success_rate"] == pytest.approx(0.625)
    # Their steps: run 0 18 + 19 + 20 + 21, run 1 21, run 2 18 + 20 + 21, run 3 19 + 20: 197 / 10.
    assert s["final_steps"] == pytest.approx(19.7)
    # The default last 10 (episodes 2..11): 10 + 4 + 7 + 6 = 27 of 40 (the first 10 hold 26).
    assert M.summarize(success, steps, "first_streak")["final_success_rate"] == pytest.approx(0.675)


def test_summarize_uses_the_named_definition_and_defaults_to_sustained_success():
    success, steps = summary_curves()
    # sustained_success on K = 12: windows of 10 start at 0, 1, 2 and need 9 successes. Run 0: 0.
    # Run 1: the windows hold 3, 3, 4: never. Run 2: 6, 7, 7: never. Run 3: 7, 7, 6: never.
    s = M.summarize(success, steps)
    assert s["definition"] == "sustained_success"
    assert s["converged"] == 0.25 and s["mean"] == 0.0 and s["best"] == 0 and s["worst"] == 0
    assert s["mean_censored"] == pytest.approx(9.0)  # (0 + 3 x 12) / 4
    assert s["ci_low"] == 0.0 and s["ci_high"] == 0.0  # one converged run: a zero-width interval


def test_summarize_nothing_converged():
    K = 15
    success = np.zeros((3, K), bool)
    success[1, -2:] = True  # two late successes, too few for any definition
    steps = np.where(success, 25, 400)
    s = M.summarize(success, steps)
    assert s["converged"] == 0.0 and s["mean_censored"] == 15.0
    assert np.isnan(s["mean"]) and np.isnan(s["median"]) and np.isnan(s["ci_low"]) and np.isnan(s["ci_high"])
    assert s["best"] == -1 and s["worst"] == -1
    assert s["final_success_rate"] == pytest.approx(2 / 30) and s["final_steps"] == 25.0
    # No success among the last episodes: final_steps is NaN.
    assert np.isnan(M.summarize(np.zeros((2, K), bool), np.full((2, K), 400))["final_steps"])


def test_best_run_is_the_first_to_converge():
    success = np.array([[0, 0, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1], [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1], [0] * 12], bool)
    steps = np.where(success, 10, 100)
    assert M.best_run(success, steps) == 1
    # Nobody converged: the highest success rate.
    none = np.zeros((3, 12), bool)
    none[2, :4] = True
    assert M.best_run(none, steps) == 2


def test_mean_ci_of_restarts_and_of_one_restart():
    x = np.array([[1.0, 10.0], [3.0, 10.0], [5.0, 10.0], [7.0, 10.0]])
    m, lo, hi = M.mean_ci(x)
    # Column 0: mean 4, sample sd sqrt(20 / 3), half width 1.96 sd / 2; column 1: no spread.
    half = 1.96 * np.sqrt(20 / 3) / 2
    np.testing.assert_allclose(m, [4.0, 10.0])
    np.testing.assert_allclose(lo, [4.0 - half, 10.0])
    np.testing.assert_allclose(hi, [4.0 + half, 10.0])
    m, lo, hi = M.mean_ci(x[:1])
    assert (m == lo).all() and (m == hi).all() and m.tolist() == [1.0, 10.0]
