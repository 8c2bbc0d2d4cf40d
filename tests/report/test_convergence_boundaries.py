"""Every convergence definition at its boundaries on hand-written curves,
batched against looped, and against a plain-Python brute force written
from the definitions' docstrings on random curves."""

import numpy as np
import pytest

from dmarl_jax.report import metrics as M

NEVER = -1


def curve(pattern):
    """Success flags from a string of 0/1 (spaces ignored)."""
    return np.array([c == "1" for c in pattern.replace(" ", "")])


def test_every_definition_is_covered_here():
    # The brute forces below and the boundary tests cover these four; a new definition needs its own.
    assert set(M.DEFINITIONS) == set(BRUTE)


# -- sustained_success ----------------------------------------------------------


def test_sustained_nine_of_ten_passes_eight_of_ten_fails():
    #             episode 0123 4 5 6 7 8..19
    s = curve("0000 1 0 1 0 111111111111")
    # Windows of 10 need 9 successes. The window 6..15 misses only 7 (9/10: passes), as does 7..16;
    # 8..17 onwards have 10. The window 5..14 misses 5 and 7 (8/10: fails). So every window from 6 on
    # passes and 6 is a success: 6. (Counting 8/10 as passing would let the window 4..13 pass: 4.)
    assert M.sustained_success(s, window=10, min_rate=0.9) == 6
    # The last window 10..19 with 9 successes passes, and every earlier one has at most one failure.
    assert M.sustained_success(curve("1111111111 1111111110"), window=10, min_rate=0.9) == 0
    # The last window 10..19 with 8 successes fails: never converged, however good the rest.
    assert M.sustained_success(curve("1111111111 1111111100"), window=10, min_rate=0.9) == NEVER


def test_sustained_min_rates_where_the_rounding_matters():
    good = curve("1111111111 1111111100")  # every window >= 8/10, the last exactly 8/10
    # 0.85 x 10 = 8.5 successes: 9 are needed, 8/10 = 0.8 < 0.85 fails (rounding 8.5 to 8 would pass).
    assert M.sustained_success(good, window=10, min_rate=0.85) == NEVER
    # 0.81 x 10 = 8.1: 9 needed, 8/10 fails (rounding to nearest would need 8).
    assert M.sustained_success(good, window=10, min_rate=0.81) == NEVER
    # 0.8 x 10 = 8: 8/10 passes.
    assert M.sustained_success(good, window=10, min_rate=0.8) == 0
    # 7/10 is a rate of exactly 0.7: passes; 6/10 fails.
    seven = curve("1111111111 1111111000")  # the last window 10..19 has 7, the earlier ones 8 or more
    assert M.sustained_success(seven, window=10, min_rate=0.7) == 0
    assert M.sustained_success(curve("1111111111 1111110000"), window=10, min_rate=0.7) == NEVER  # 6/10
    # 0.56 x 25 is 14.000000000000002 in floating point, yet 14/25 is a rate of exactly 0.56. K = 25:
    # the one window is the whole run; 14 successes (episode 0 among them) pass, 13 fail.
    assert M.sustained_success(curve("1" * 14 + "0" * 11), window=25, min_rate=0.56) == 0
    assert M.sustained_success(curve("1" * 13 + "0" * 12), window=25, min_rate=0.56) == NEVER
    # Likewise 0.28 x 25 = 7.000000000000001 and 7/25 = 0.28; 0 fails, so the first success is 1.
    assert M.sustained_success(curve("0" + "1" * 7 + "0" * 17), window=25, min_rate=0.28) == 1
    # 3/5 = 0.6 passes. Windows of 5 over
    # 11011 01101 1: starts 0..6 hold 4, 3, 3, 4, 3, 3, 4 successes: all >= 3, episode 0 a success.
    assert M.sustained_success(curve("11011 01101 1"), window=5, min_rate=0.6) == 0
    # 0.95 x 10 = 9.5: 10 needed. One failure anywhere in the last 10 episodes kills it.
    assert M.sustained_success(curve("1111111111 1111111110"), window=10, min_rate=0.95) == NEVER
    assert M.sustained_success(curve("0000000000 1111111111"), window=10, min_rate=0.95) == 10


def test_sustained_first_episode_is_a_success_and_later_windows_count():
    # Windows of 10 from episode 0 on all have >= 9 successes (only 0 fails), but 0 is a failure: 1.
    assert M.sustained_success(curve("0111111111 1111111111"), window=10, min_rate=0.9) == 1
    # K = 24: two failures at 10 and 11. Windows starting 2..10 hold both (8/10: fail); windows 0 and 1
    # pass but a later one fails. From 11 on every window has at most one failure; 11 is a failure: 12.
    s = curve("1111111111 00 111111111111")
    assert M.sustained_success(s, window=10, min_rate=0.9) == 12


def test_sustained_short_run_shrinks_the_window():
    # K = 6 < window 10: the one window is the whole run. At 0.9, 0.9 x 6 = 5.4: all 6 needed.
    assert M.sustained_success(curve("111111"), window=10, min_rate=0.9) == 0
    assert M.sustained_success(curve("011111"), window=10, min_rate=0.9) == NEVER  # 5/6 = 0.83
    # At 0.8: 0.8 x 6 = 4.8, 5 needed; 5/6 passes and the first success is 1.
    assert M.sustained_success(curve("011111"), window=10, min_rate=0.8) == 1
    # A window exactly K long is not shrunk, and behaves the same.
    assert M.sustained_success(curve("0111111111"), window=10, min_rate=0.9) == 1
    assert M.sustained_success(curve("0011111111"), window=10, min_rate=0.9) == NEVER


def test_sustained_defaults_are_ten_and_ninety_percent():
    # The default window 10 and rate 0.9 give the first test's answers.
    assert M.sustained_success(curve("0000 1 0 1 0 111111111111")) == 6
    assert M.sustained_success(curve("1111111111 1111111100")) == NEVER


# -- success_thereafter ---------------------------------------------------------


def test_thereafter_exactly_min_tail_left():
    # All succeed from 15 on: episodes 15..19 are 5 left, exactly min_tail: 15.
    assert M.success_thereafter(curve("0000000000 0000011111"), min_tail=5) == 15
    # From 16 on: 4 left, one short: never.
    assert M.success_thereafter(curve("0000000000 0000001111"), min_tail=5) == NEVER
    assert M.success_thereafter(curve("0000000000 0000001111"), min_tail=4) == 16
    # A single failure at 15 moves the start past it: 16, then 4 left.
    late = curve("0000011111 1111101111")
    assert M.success_thereafter(late, min_tail=5) == NEVER
    assert M.success_thereafter(late, min_tail=4) == 16
    assert M.success_thereafter(late, min_tail=1) == 16
    # The default min_tail is 5.
    assert M.success_thereafter(curve("0000000000 0000011111")) == 15
    assert M.success_thereafter(curve("0000000000 0000001111")) == NEVER


def test_thereafter_short_run_and_never():
    # K = 3 < min_tail 5: min(5, 3) = 3 episodes must be left, so only a run of all successes.
    assert M.success_thereafter(curve("111"), min_tail=5) == 0
    assert M.success_thereafter(curve("011"), min_tail=5) == NEVER
    assert M.success_thereafter(curve("1111111111 1111111110"), min_tail=1) == NEVER  # the last fails
    assert M.success_thereafter(curve("0" * 20), min_tail=1) == NEVER


# -- first_streak ---------------------------------------------------------------


def test_streak_exactly_long_vs_one_shorter():
    #             streaks: 2-3 (2 long), 5-6 (2), 10-12 (3)
    s = curve("0011011000 1110000000")
    assert M.first_streak(s, streak=3) == 10
    assert M.first_streak(s, streak=2) == 2
    assert M.first_streak(s, streak=4) == NEVER
    # Only streaks of 2: never at 3.
    assert M.first_streak(curve("0110110110 1101101100"), streak=3) == NEVER
    # A streak exactly 3 long ending at the last episode: 17.
    assert M.first_streak(curve("0000000000 0000000111"), streak=3) == 17
    # A streak that runs on from 10: still its start.
    assert M.first_streak(curve("0000000000 1111111111"), streak=5) == 10
    # The default streak is 3.
    assert M.first_streak(s) == 10


def test_streak_short_run():
    # K = 2 < streak 3: the streak shrinks to 2, the whole run.
    assert M.first_streak(curve("11"), streak=3) == 0
    assert M.first_streak(curve("01"), streak=3) == NEVER
    assert M.first_streak(curve("0" * 20), streak=1) == NEVER
    assert M.first_streak(curve("0" * 19 + "1"), streak=1) == 19


# -- steps_plateau --------------------------------------------------------------


def test_plateau_at_the_factor_boundary():
    # The last 10 episodes take 20 steps: median 20, limit 1.25 x 20 = 25. The 10-episode mean of
    # steps from episode 9 is (70 + 9 x 20) / 10 = 25 (at the limit: passes), from 8 it is
    # (400 + 70 + 8 x 20) / 10 = 63, and from 10 on 20: 9.
    steps = np.array([400] * 9 + [70] + [20] * 10)
    success = steps < 400
    assert M.steps_plateau(success, steps, window=10, factor=1.25, min_rate=0.5) == 9
    # With 71 steps at 9 the mean from 9 is 25.1 > 25: 10.
    steps71 = np.array([400] * 9 + [71] + [20] * 10)
    assert M.steps_plateau(success, steps71, window=10, factor=1.25, min_rate=0.5) == 10
    # A factor of 1.3 (limit 26) lets 25.1 pass: 9.
    assert M.steps_plateau(success, steps71, window=10, factor=1.3, min_rate=0.5) == 9
    # The defaults are window 10, factor 1.25, min_rate 0.5.
    assert M.steps_plateau(success, steps) == 9


def test_plateau_compares_with_the_median_of_the_last_window():
    # The last 10 episodes: six of 20 steps and four of 50 (median 20, mean 32). The mean from 10 on
    # is 32 > 1.25 x 20 = 25: even the last window's mean exceeds the limit, so never. (Against the
    # mean, 1.25 x 32 = 40, it would converge at 10.)
    steps = np.array([400] * 10 + [20] * 6 + [50] * 4)
    success = steps < 400
    assert M.steps_plateau(success, steps, window=10, factor=1.25, min_rate=0.5) == NEVER
    # A factor of 1.75 (limit 35) lets the mean of 32 from 10 pass; the mean from 9 is
    # (400 + 6 x 20 + 3 x 50) / 10 = 67: 10.
    assert M.steps_plateau(success, steps, window=10, factor=1.75, min_rate=0.5) == 10
    # An even window's median is the mean of its two middle values: last 10 = five of 20, five of 40,
    # median 30, limit 37.5; the means from 10 on are 30 and from 9 (400 + 4 x 20 + 5 x 40) / 10 = 68.
    steps = np.array([400] * 10 + [20] * 5 + [40] * 5)
    assert M.steps_plateau(steps < 400, steps, window=10, factor=1.25, min_rate=0.5) == 10
    # And with factor 1.0 the limit is 30: the mean from 10 on (30) is at it: still 10.
    assert M.steps_plateau(steps < 400, steps, window=10, factor=1.0, min_rate=0.5) == 10


def test_plateau_must_stay_to_the_end():
    # K = 30, 20 steps everywhere but 200 at episode 10: the last 10 give median 20, limit 25. The
    # mean from 0 is 20 (passes), but the means from 1..10 hold the 200: (200 + 9 x 20) / 10 = 38 > 25;
    # from 11 on they are 20 again: 11.
    steps = np.array([20] * 10 + [200] + [20] * 19)
    assert M.steps_plateau(np.ones(30, bool), steps, window=10, factor=1.25, min_rate=0.5) == 11


def test_plateau_success_guard_at_min_rate():
    steps = np.full(20, 20)  # every mean 20 <= 1.25 x 20: the plateau starts at 0
    # The last 10 episodes succeed 5 times: 5/10 = 0.5 >= 0.5, so the plateau counts: 0.
    assert M.steps_plateau(curve("0000000000 1010101010"), steps, window=10, factor=1.25, min_rate=0.5) == 0
    # 4 times: 0.4 < 0.5, never.
    assert M.steps_plateau(curve("0000000000 1010101000"), steps, window=10, factor=1.25, min_rate=0.5) == NEVER
    # The guard reads the last window: all the first 10 succeed, the last 10 fail: never.
    assert M.steps_plateau(curve("1111111111 0000000000"), steps, window=10, factor=1.25, min_rate=0.5) == NEVER
    # A guard of 0.7: 7/10 passes, 6/10 fails.
    assert M.steps_plateau(curve("0000000000 1111111000"), steps, window=10, factor=1.25, min_rate=0.7) == 0
    assert M.steps_plateau(curve("0000000000 1111110000"), steps, window=10, factor=1.25, min_rate=0.7) == NEVER


def test_plateau_short_run_and_flat_curve():
    # K = 6 < window 10: one window, the whole run; median 20, mean (40 + 5 x 20) / 6 = 23.3 <= 25: 0.
    assert M.steps_plateau(np.ones(6, bool), np.array([40, 20, 20, 20, 20, 20]), window=10) == 0
    # Mean (400 + 5 x 20) / 6 = 83.3 > 25: never.
    assert M.steps_plateau(np.ones(6, bool), np.array([400, 20, 20, 20, 20, 20]), window=10) == NEVER
    # A flat curve at the step limit: every mean equals the median, but no success.
    assert M.steps_plateau(np.zeros(20, bool), np.full(20, 400)) == NEVER


# -- batched inputs -------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(M.DEFINITIONS))
def test_batched_equals_looping_over_runs(name):
    rng = np.random.default_rng(7)
    S, R, K = 3, 5, 25
    p = rng.uniform(0.2, 1.0, size=(S, R, 1))
    success = rng.uniform(size=(S, R, K)) < p
    steps = np.where(success, rng.integers(10, 30, size=(S, R, K)), 400)
    got = M.episodes_to_convergence(success, steps, name)
    assert got.shape == (S, R)
    looped = [[int(M.episodes_to_convergence(success[i, r], steps[i, r], name)) for r in range(R)] for i in range(S)]
    assert got.tolist() == looped
    assert got.tolist() == [[BRUTE[name](success[i, r], steps[i, r], {}) for r in range(R)] for i in range(S)]


# -- brute force from the docstrings ---------------------------------------------


def bf_sustained(success, window=10, min_rate=0.9):
    """The first episode e, itself a success, such that every window of w = min(window, K)
    consecutive episodes starting at e or later (the last window when fewer than w episodes are
    left after e) has successes / w >= min_rate."""
    s = [bool(v) for v in success]
    K = len(s)
    w = min(window, K)
    for e in range(K):
        if not s[e]:
            continue
        ok = True
        for t in range(min(e, K - w), K - w + 1):
            count = 0
            for j in range(t, t + w):
                count += s[j]
            if count / w < min_rate:  # a correctly rounded division: exact rates compare equal
                ok = False
                break
        if ok:
            return e
    return NEVER


def bf_thereafter(success, min_tail=5):
    """The first episode e with every episode from e to the end a success and K - e (the episodes
    e..K-1) >= min(min_tail, K)."""
    s = [bool(v) for v in success]
    K = len(s)
    for e in range(K):
        if all(s[e:]) and K - e >= min(min_tail, K):
            return e
    return NEVER


def bf_streak(success, streak=3):
    """The first episode that starts min(streak, K) consecutive successes."""
    s = [bool(v) for v in success]
    K = len(s)
    k = min(streak, K)
    for e in range(K - k + 1):
        if all(s[e : e + k]):
            return e
    return NEVER


def bf_median(values):
    v = sorted(values)
    n = len(v)
    return float(v[n // 2]) if n % 2 else (v[n // 2 - 1] + v[n // 2]) / 2


def bf_plateau(success, steps, window=10, factor=1.25, min_rate=0.5):
    """Never when the last w = min(window, K) episodes succeed less than min_rate of the time;
    else the first episode e such that the mean steps of the w episodes starting at every t >= e
    (t <= K - w) is at most factor x the median steps of the last w episodes."""
    s = [bool(v) for v in success]
    st = [int(v) for v in steps]
    K = len(s)
    w = min(window, K)
    if sum(s[K - w :]) / w < min_rate:
        return NEVER
    limit = factor * bf_median(st[K - w :])
    for e in range(K - w + 1):
        if all(sum(st[t : t + w]) / w <= limit for t in range(e, K - w + 1)):
            return e
    return NEVER


BRUTE = {
    "sustained_success": lambda s, st, kw: bf_sustained(s, **kw),
    "success_thereafter": lambda s, st, kw: bf_thereafter(s, **kw),
    "first_streak": lambda s, st, kw: bf_streak(s, **kw),
    "steps_plateau": lambda s, st, kw: bf_plateau(s, st, **kw),
}


def random_curves(n, seed):
    """n (success, steps) learning curves: K from 1 to 40, failing with a low success rate up to a
    random onset and succeeding at a high rate after it, or at one rate throughout; successful
    episodes take 10..40 steps (ties common), failed ones the limit 400 or fewer."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        K = int(rng.integers(1, 41))
        if rng.uniform() < 0.25:
            p = np.full(K, rng.choice([0.0, 0.3, 0.5, 0.8, 0.9, 1.0]))
        else:
            onset = int(rng.integers(0, K + 1))
            p = np.where(np.arange(K) < onset, rng.choice([0.0, 0.1, 0.3]), rng.choice([0.7, 0.85, 0.9, 0.95, 1.0]))
        success = rng.uniform(size=K) < p
        steps = np.where(
            success,
            rng.integers(10, 41, size=K),
            np.where(rng.uniform(size=K) < 0.8, 400, rng.integers(40, 400, size=K)),
        )
        out.append((success, steps))
    return out


PARAMS = {
    "sustained_success": [
        {"window": w, "min_rate": r}
        for w in (1, 3, 5, 7, 10, 15, 25)
        for r in (0.1, 0.28, 1 / 3, 0.5, 0.56, 0.6, 0.7, 0.8, 0.85, 0.9, 0.95, 1.0)
    ],
    "success_thereafter": [{"min_tail": m} for m in (1, 2, 3, 5, 8, 12)],
    "first_streak": [{"streak": k} for k in (1, 2, 3, 4, 6, 10)],
    "steps_plateau": [
        {"window": w, "factor": f, "min_rate": r}
        for w in (1, 4, 5, 10, 15)
        for f in (1.0, 1.1, 1.25, 2.0)
        for r in (0.0, 0.5, 0.7, 1.0)
    ],
}


@pytest.mark.parametrize("name", sorted(M.DEFINITIONS))
def test_against_brute_force_on_random_curves(name):
    fn = M.DEFINITIONS[name].fn
    params = PARAMS[name]
    converged = 0
    checked = 0
    for i, (success, steps) in enumerate(random_curves(300, seed=2024)):
        # Every curve under a few parameter sets, cycling through all of them.
        for j in range(4):
            kw = params[(4 * i + j) % len(params)]
            want = BRUTE[name](success, steps, kw)
            got = int(fn(success, steps, **kw))
            assert got == want, (name, kw, success.astype(int).tolist(), steps.tolist())
            converged += want >= 0
            checked += 1
    # The curves exercise both outcomes.
    assert 0.2 * checked < converged < 0.9 * checked


def test_brute_force_on_random_curves_batched():
    # Curves of one length stacked [S, R, K] under non-default parameters.
    rng = np.random.default_rng(11)
    S, R, K = 4, 6, 30
    onset = rng.integers(0, K, size=(S, R, 1))
    success = rng.uniform(size=(S, R, K)) < np.where(np.arange(K) < onset, 0.2, 0.9)
    steps = np.where(success, rng.integers(10, 30, size=(S, R, K)), 400)
    for name, kw in [
        ("sustained_success", {"window": 7, "min_rate": 0.85}),
        ("success_thereafter", {"min_tail": 3}),
        ("first_streak", {"streak": 4}),
        ("steps_plateau", {"window": 8, "factor": 1.1, "min_rate": 0.7}),
    ]:
        got = M.DEFINITIONS[name].fn(success, steps, **kw)
        want = [[BRUTE[name](success[i, r], steps[i, r], kw) for r in range(R)] for i in range(S)]
        assert got.tolist() == want, name
