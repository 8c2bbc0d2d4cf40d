"""Edges of the statistics and tables: the sign flips of a path around a goal
away from the origin and over a batch, the bootstrap interval summarize
reports (its resamples and seed), 0/1 integer curves, the default window of
sustained_success, the rows of summary.csv, and the printed tables read back
column by column."""

import io
import json
import math

import numpy as np
import pytest

from dmarl_jax import config as C
from dmarl_jax.engine.execute import ExperimentResult
from dmarl_jax.engine.settings import setting_configs
from dmarl_jax.report import metrics as M, tables

NEVER = M.NEVER


def curve(pattern):
    return np.array([c == "1" for c in pattern.replace(" ", "")])


def result(success, steps, experiment=None, **sections):
    """An ExperimentResult of [S, R, K] curves under a config built from ``sections``."""
    raw = {
        "experiment": {"name": "t", "restarts": success.shape[1], "episodes": success.shape[2], **(experiment or {})},
        **sections,
    }
    cfg = C.validate(raw)
    overrides, _ = setting_configs(cfg)
    return ExperimentResult(
        cfg=cfg, overrides=overrides, arrays={"success": success, "steps": steps}, compile_s=0.0, run_s=0.0, run_steps=0
    )


def printed(fn, *args, **kw) -> list[str]:
    buf = io.StringIO()
    fn(*args, file=buf, **kw)
    return buf.getvalue().split("\n")


# -- sign_flips -----------------------------------------------------------------


def test_sign_flips_count_crossings_of_the_goal_not_of_the_origin():
    nan = np.nan
    goal = np.array([5.0, 5.0, 0.0])
    # x approaches 5 from below (error 4, 3, 2, 1: no flip); y crosses y = 5 three times
    # (error +1, -1, +1, -1); z stays on the goal's plane (error 0: no sign, no flip).
    zig = np.array([[1, 4, 0], [2, 6, 0], [3, 4, 0], [4, 6, 0], [nan, nan, nan]], float)
    assert M.sign_flips(zig, goal) == 3
    # The same path shifted to the other side of the goal's y: no crossing at all.
    below = zig.copy()
    below[:4, 1] -= 3.0  # y = 1, 3, 1, 3: error +4, +2, +4, +2
    assert M.sign_flips(below, goal) == 0


def test_sign_flips_are_counted_per_path_of_a_batch():
    nan = np.nan
    goal = np.array([5.0, 5.0, 0.0])
    zig = np.array([[1, 4, 0], [2, 6, 0], [3, 4, 0], [4, 6, 0], [nan, nan, nan]], float)
    # x crosses 5 once (error +1, then -1 for the rest), y never leaves the goal's value.
    once = np.array([[4, 5, 0], [6, 5, 0], [7, 5, 0], [nan, nan, nan], [nan, nan, nan]], float)
    got = M.sign_flips(np.stack([zig, once]), np.stack([goal, goal]))
    assert got.shape == (2,) and got.tolist() == [3, 1]
    # Two leading axes: [2, 2] paths.
    grid = np.stack([np.stack([zig, once]), np.stack([once, once])])
    assert M.sign_flips(grid, np.broadcast_to(goal, (2, 2, 3))).tolist() == [[3, 1], [1, 1]]


# -- summarize: the interval and integer curves ------------------------------------------


def loop_ci(values, n_boot, seed, level=0.95):
    """Percentile bootstrap of the mean by a loop: resample b takes the values at row b of
    default_rng(seed).integers(0, n, size=(n_boot, n)); the interval is the (1 - level) / 2
    and (1 + level) / 2 sample quantiles (linear interpolation) of the n_boot means."""
    n = len(values)
    idx = np.random.default_rng(seed).integers(0, n, size=(n_boot, n))
    means = sorted(sum(float(values[j]) for j in idx[b]) / n for b in range(n_boot))

    def quantile(q):
        h = (n_boot - 1) * q
        i = math.floor(h)
        return means[i] if i + 1 >= n_boot else means[i] + (h - i) * (means[i + 1] - means[i])

    return quantile((1 - level) / 2), quantile((1 + level) / 2)


def streak_curves():
    """Five runs of K = 12; first_streak (3 in a row) converges at 0, 4, 7 and 1; the last run never."""
    success = np.stack(
        [
            curve("111111111111"),
            curve("010011100000"),
            curve("000100011100"),
            curve("011100000000"),
            curve("110110110110"),
        ]
    )
    return success, np.where(success, 15, 400)


#: Where each run's only streak of 3 successes starts, in 200 episodes (-1: no streak).
STARTS = [0, 13, 37, 71, 104, -1, 150, 3, 88, 121, 59, 196]


def spread_curves():
    success = np.zeros((len(STARTS), 200), bool)
    for r, c in enumerate(STARTS):
        if c >= 0:
            success[r, c : c + 3] = True
        success[r, (c + 5) % 200] = True  # a lone success after it: not a streak
    return success, np.where(success, 15, 400)


def test_summarize_interval_is_the_bootstrap_of_the_converged_runs_with_2000_resamples_and_seed_0():
    success, steps = spread_curves()
    converged = [c for c in STARTS if c >= 0]  # in run order; the run without a streak is left out
    s = M.summarize(success, steps, "first_streak")
    assert s["mean"] == pytest.approx(np.mean(converged)) and s["converged"] == pytest.approx(11 / 12)
    assert (s["ci_low"], s["ci_high"]) == pytest.approx(loop_ci(converged, 2000, 0), rel=1e-12)
    # Other resamples and another seed are passed through.
    s = M.summarize(success, steps, "first_streak", n_boot=300, seed=7)
    assert (s["ci_low"], s["ci_high"]) == pytest.approx(loop_ci(converged, 300, 7), rel=1e-12)


def test_summarize_reads_0_1_integer_curves_as_booleans():
    success, steps = streak_curves()
    as_int = success.astype(np.int64)
    got, want = M.summarize(as_int, steps, "first_streak", last=4), M.summarize(success, steps, "first_streak", last=4)
    assert got == want
    # The last 4 episodes (8..11) hold 4 + 0 + 2 + 0 + 2 successes, each of 15 steps.
    assert got["final_steps"] == 15.0 and got["final_success_rate"] == pytest.approx(8 / 20)


def test_sustained_success_default_window_is_ten_episodes():
    # Failures at episodes 9 and 19 of 20: every window of 10 holds at most one of them (9 of 10
    # succeed, enough for 90%), so the run converges at its first episode. A window of 11 would
    # hold both in 9..19 (9 of 11, below 90%) and the run would never converge.
    s = curve("1111111110 1111111110")
    assert M.sustained_success(s) == 0
    assert M.sustained_success(s, window=11) == NEVER
    assert M.episodes_to_convergence(s[None], np.where(s, 20, 400)[None]).tolist() == [0]


# -- summary.csv rows --------------------------------------------------------------


def test_summary_rows_name_the_experiment_and_write_swept_lists_as_json():
    K = 12
    s = np.zeros((2, 2, K), bool)
    s[0] = True
    res = result(
        s,
        np.where(s, 20, 400),
        experiment={"name": "steps_sweep"},
        sweep={"grid": {"actions.step": [[0.1, 0.1, 0.1], [0.2, 0.25, 0.2]]}},
    )
    rows = tables.summary_rows(res)
    assert [r["experiment"] for r in rows] == ["steps_sweep", "steps_sweep"]
    assert [r["setting"] for r in rows] == [0, 1]
    cells = [r["actions.step"] for r in rows]
    assert all(isinstance(c, str) for c in cells)
    assert [json.loads(c) for c in cells] == [[0.1, 0.1, 0.1], [0.2, 0.25, 0.2]]


def test_fmt_and_value_text_of_values_that_are_not_floats():
    assert tables.fmt(3) == "3" and tables.fmt("-") == "-" and tables.fmt(2.25, 2) == "2.25"
    assert tables.value_text(4) == "4" and tables.value_text("scara") == "scara"
    assert tables.value_text(True) == "True" and tables.value_text("") == ""


def test_summaries_differ_per_definition():
    success, steps = streak_curves()
    res = result(success[None], steps[None])
    streak = tables.summaries(res, "first_streak")
    sustained = tables.summaries(res, "sustained_success")
    assert streak[0]["definition"] == "first_streak" and sustained[0]["definition"] == "sustained_success"
    assert streak[0]["converged"] == pytest.approx(4 / 5)
    assert sustained[0]["converged"] == pytest.approx(1 / 5)  # only the run that always succeeds
    assert tables.summaries(res, "first_streak") is streak


# -- the printed tables ------------------------------------------------------------------


def ranking_result():
    """Three settings x 2 runs x 12 episodes (sustained_success): setting 0 converges at 0 in both
    runs; setting 1 never; setting 2 at 2 in one run (the window from 1 holds 9 successes), never
    in the other. Setting 1 lacks agent.gamma."""
    s = np.zeros((3, 2, 12), bool)
    s[0] = True
    s[2, 0, 2:] = True
    sweep = {
        "settings": [
            {"agent.alpha": 0.1, "agent.gamma": 0.9},
            {"agent.alpha": 0.2},
            {"agent.alpha": 0.3, "agent.gamma": 0.8},
        ]
    }
    return result(s, np.where(s, 10, 400), experiment={"name": "rank_me"}, sweep=sweep)


def test_print_ranking_columns_read_back():
    lines = printed(tables.print_ranking, ranking_result())
    assert lines[0] == ""
    assert lines[1] == (
        "rank_me (planar_3link): best 3 of 3 settings x 2 restarts, by mean episodes to "
        "convergence under sustained_success (cens.: never-converged runs counted as 12)"
    )
    assert lines[2].split() == [
        "rank",
        "setting",
        "cens.",
        "mean",
        "median",
        "best",
        "conv.",
        "95%",
        "CI",
        "agent.alpha",
        "agent.gamma",
    ]
    assert lines[3] == "-" * len(lines[2])
    # Ranked by the censored mean: 0 (setting 0), (2 + 12) / 2 = 7 (setting 2), 12 (setting 1).
    assert lines[4].split() == ["1", "#0", "0.0", "0.0", "0.0", "0", "1.00", "[0.0,", "0.0]", "0.1", "0.9"]
    assert lines[5].split() == ["2", "#2", "7.0", "2.0", "2.0", "2", "0.50", "[2.0,", "2.0]", "0.3", "0.8"]
    # A setting that never converged: no mean, median, best or interval; no gamma of its own.
    assert lines[6].split() == ["3", "#1", "12.0", "-", "-", "-", "0.00", "[-,", "-]", "0.2"]
    assert lines[7:] == [""]


def test_print_ranking_under_another_headline():
    res = ranking_result()
    res.cfg["metrics"]["definition"] = "first_streak"
    lines = printed(tables.print_ranking, res)
    assert "under first_streak (cens." in lines[1]
    # first_streak: setting 2's converging run starts its streak at 2 as well.
    assert [ln.split()[:3] for ln in lines[4:7]] == [["1", "#0", "0.0"], ["2", "#2", "7.0"], ["3", "#1", "12.0"]]


def test_the_ranking_shows_the_ten_best_settings_by_default():
    S = 11
    s = np.zeros((S, 1, 3), bool)
    s[:, 0, 0] = True  # no run converges: the settings tie and keep their order
    res = result(s, np.where(s, 10, 400), sweep={"grid": {"agent.alpha": [round(0.05 * (i + 1), 2) for i in range(S)]}})
    lines = printed(tables.print_ranking, res)
    assert "best 10 of 11 settings" in lines[1]
    rows = [ln.split() for ln in lines[4:] if ln]
    assert [r[1] for r in rows] == [f"#{i}" for i in range(10)]
    lines = printed(tables.print_table, [res])
    assert "best 10 of 11 settings" in "\n".join(lines)
    lines = printed(tables.print_table, [res], top=2)
    assert "best 2 of 11 settings" in "\n".join(lines)
    assert sum(ln.split()[:1] in (["1"], ["2"], ["3"]) for ln in lines) == 2


def single_result(robot="planar_3link", name="t"):
    """One setting, 3 runs x 12 episodes. Episodes to convergence per run:

    sustained_success   0, -, -    success_thereafter  0, -, 6
    first_streak        0, 4, 6    steps_plateau       0, -, -
    """
    s = np.stack([curve("1" * 12), curve("000011100001"), curve("000000111111")])[None]
    return result(s, np.where(s, 20, 400), experiment={"name": name}, robot={"name": robot})


def test_print_table_of_one_setting_reads_back():
    long_name = "x" * 8 + "abcdefghijklmnopqrstuvwx"  # 32 characters; the table shows the last 24
    never = result(np.zeros((1, 3, 12), bool), np.full((1, 3, 12), 400), experiment={"name": "never"})
    lines = printed(tables.print_table, [single_result(name=long_name), single_result("puma560"), never])
    assert lines[0].split() == [
        "robot",
        "protocol",
        "definition",
        "runs",
        "mean",
        "median",
        "best",
        "conv.",
        "95%",
        "CI",
        "final",
        "paper",
        "mean",
        "paper",
        "best",
    ]
    assert lines[1] == "-" * len(lines[0])
    rows = [ln.split() for ln in lines[2:10]]
    tail = "abcdefghijklmnopqrstuvwx"
    # Final: the last 10 episodes hold 10 + 4 + 6 successes of 30. The paper's planar figures: 50 and 4.
    assert rows[0] == [
        "planar_3link",
        tail,
        "sustained_success",
        "3",
        "0.0",
        "0.0",
        "0",
        "0.33",
        "[0.0,",
        "0.0]",
        "0.67",
        "50",
        "4",
    ]
    assert rows[1][:8] == ["planar_3link", tail, "success_thereafter", "3", "3.0", "3.0", "0", "0.67"]
    assert rows[2][:8] == ["planar_3link", tail, "first_streak", "3", "3.3", "4.0", "0", "1.00"]
    assert rows[3][:8] == ["planar_3link", tail, "steps_plateau", "3", "0.0", "0.0", "0", "0.33"]
    assert [r[-3:] for r in rows[1:4]] == [["0.67", "50", "4"]] * 3
    # A robot the paper did not use: no paper figures.
    assert [r[:3] for r in rows[4:8]] == [["puma560", "t", d] for d in M.DEFINITIONS]
    assert all(r[-2:] == ["-", "-"] for r in rows[4:8])
    # No run converged under any definition: no statistics but the fractions.
    assert [ln.split() for ln in lines[10:14]] == [
        ["planar_3link", "never", d, "3", "-", "-", "-", "0.00", "[-,", "-]", "0.00", "50", "4"] for d in M.DEFINITIONS
    ]
    text = "\n".join(lines)
    assert f"headline definition sustained_success: {M.DEFINITIONS['sustained_success'].text}" in text
    # No ranking for an experiment of one setting.
    assert "best 1 of 1" not in text and not any(ln.split()[:1] == ["rank"] for ln in lines)


def test_print_table_ranks_a_sweep_of_two_settings():
    s = np.zeros((2, 2, 12), bool)
    s[1] = True
    res = result(s, np.where(s, 10, 400), sweep={"grid": {"agent.alpha": [0.1, 0.2]}})
    lines = printed(tables.print_table, [single_result(), res])
    text = "\n".join(lines)
    assert "best 2 of 2 settings" in text
    first = next(i for i, ln in enumerate(lines) if ln.split()[:1] == ["1"])
    assert lines[first].split()[:2] == ["1", "#1"] and lines[first + 1].split()[:2] == ["2", "#0"]
