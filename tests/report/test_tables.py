"""Tables: statistics per setting, the ranking of a sweep, the rows of
summary.csv and the final table."""

import io
import math

import numpy as np
import pytest

from dmarl_jax import config as C
from dmarl_jax.engine.execute import ExperimentResult
from dmarl_jax.engine.settings import setting_configs
from dmarl_jax.report import metrics, tables


def result(success, steps, sweep=None, definition=None):
    raw = {"experiment": {"name": "t", "restarts": success.shape[1], "episodes": success.shape[2]}}
    if sweep:
        raw["sweep"] = sweep
    if definition:
        raw["metrics"] = {"definition": definition}
    cfg = C.validate(raw)
    overrides, _ = setting_configs(cfg)
    return ExperimentResult(
        cfg=cfg, overrides=overrides, arrays={"success": success, "steps": steps}, compile_s=0.0, run_s=0.0, run_steps=0
    )


def curves():
    # Setting 0 converges at once in both runs; setting 1 never; setting 2 in one run of two.
    K = 12
    s = np.zeros((3, 2, K), bool)
    s[0] = True
    s[2, 0, 2:] = True
    steps = np.where(s, 10, 400)
    return s, steps


def test_summaries_are_memoised_and_ranked_by_the_censored_mean():
    s, steps = curves()
    res = result(s, steps, {"grid": {"agent.alpha": [0.1, 0.2, 0.3]}})
    stats = tables.summaries(res)
    assert tables.summaries(res) is stats
    assert [x["converged"] for x in stats] == [1.0, 0.0, 0.5]
    # Censored means: 0; 12 (never counted as K); (2 + 12) / 2 = 7.
    assert [x["mean_censored"] for x in stats] == [0.0, 12.0, 7.0]
    assert tables.ranked(res) == [0, 2, 1]
    assert stats[2] == metrics.summarize(s[2], steps[2])


def test_summary_rows_and_tables_print():
    s, steps = curves()
    res = result(s, steps, {"grid": {"agent.alpha": [0.1, 0.2, 0.3]}})
    rows = tables.summary_rows(res)
    assert [r["agent.alpha"] for r in rows] == [0.1, 0.2, 0.3] and rows[1]["converged"] == 0.0
    assert {"first_streak.mean", "steps_plateau.converged"} <= set(rows[0])
    buf = io.StringIO()
    tables.print_table([res], file=buf)
    text = buf.getvalue()
    assert "best 3 of 3 settings" in text and text.index("#0") < text.index("#2") < text.index("#1")
    one = result(s[:1], steps[:1])
    buf = io.StringIO()
    tables.print_table([one], file=buf)
    assert "sustained_success" in buf.getvalue() and "paper mean" in buf.getvalue()
    assert tables.fmt(float("nan")) == "-" and tables.fmt(1.25) == "1.2" and tables.value_text(0.123456) == "0.1235"


def test_value_text_of_every_kind_of_swept_value():
    # Floats to 4 significant digits in tables and labels, to 6 on a heatmap's ticks.
    assert tables.value_text(0.123456789) == "0.1235" and tables.value_text(0.123456789, 6) == "0.123457"
    assert tables.value_text(1e-5) == "1e-05" and tables.value_text(2.0) == "2"
    # A list value as a heatmap's axis holds it (a tuple), and a setting without the key.
    assert tables.value_text((0.5, 1.0, 2)) == "[0.5, 1, 2]" and tables.value_text(None) == ""


def curve(pattern):
    return np.array([c == "1" for c in pattern])


def two_settings():
    """S = 2 settings x R = 3 runs x K = 12 episodes; successful episodes take 20 steps, failed 400.

    Episodes to convergence (sustained_success / success_thereafter / first_streak / steps_plateau):
      setting 0: all successes           0 /  0 /  0 /  0
                 000011100001            - /  - /  4 /  -  (4 of the last 10 succeed: below 0.5)
                 000000111111            - /  6 /  6 /  -  (the last 10 steps' mean 172 > 1.25 x 20)
      setting 1: 001111111111            2 /  2 /  2 /  2  (windows from 1 hold 9 and 10; steps means
                 all failures            - /  - /  - /  -   96, 58, 20 from episodes 0, 1, 2)
                 all failures            - /  - /  - /  -
    """
    s = np.stack(
        [
            np.stack([curve("1" * 12), curve("000011100001"), curve("000000111111")]),
            np.stack([curve("001111111111"), curve("0" * 12), curve("0" * 12)]),
        ]
    )
    return s, np.where(s, 20, 400)


def test_summary_rows_by_hand():
    s, steps = two_settings()
    res = result(s, steps, {"grid": {"agent.alpha": [0.1, 0.2]}})
    rows = tables.summary_rows(res)
    assert [(r["setting"], r["agent.alpha"], r["robot"]) for r in rows] == [
        (0, 0.1, "planar_3link"),
        (1, 0.2, "planar_3link"),
    ]
    # The headline, sustained_success: one run of three converged in each setting, at 0 and at 2.
    assert [r["definition"] for r in rows] == ["sustained_success"] * 2
    assert [r["converged"] for r in rows] == pytest.approx([1 / 3, 1 / 3])
    assert [r["mean"] for r in rows] == [0.0, 2.0]
    assert [r["mean_censored"] for r in rows] == pytest.approx([8.0, 26 / 3])  # (0 + 12 + 12) / 3, (2 + 24) / 3
    # The last 10 episodes: 10 + 4 + 6 and 10 + 0 + 0 successes of 30.
    assert [r["final_success_rate"] for r in rows] == pytest.approx([2 / 3, 1 / 3])
    # The other definitions: the mean over the runs that converged, and the fraction of R = 3 runs.
    assert rows[0]["success_thereafter.mean"] == pytest.approx(3.0)  # (0 + 6) / 2
    assert rows[0]["success_thereafter.converged"] == pytest.approx(2 / 3)
    assert rows[0]["first_streak.mean"] == pytest.approx(10 / 3)  # (0 + 4 + 6) / 3
    assert rows[0]["first_streak.converged"] == 1.0
    assert rows[0]["steps_plateau.mean"] == 0.0 and rows[0]["steps_plateau.converged"] == pytest.approx(1 / 3)
    for name in ("success_thereafter", "first_streak", "steps_plateau"):
        assert rows[1][f"{name}.mean"] == 2.0 and rows[1][f"{name}.converged"] == pytest.approx(1 / 3)
    assert "sustained_success.mean" not in rows[0]
    assert tables.ranked(res) == [0, 1]


def test_summary_rows_under_another_headline():
    s, steps = two_settings()
    res = result(s, steps, {"grid": {"agent.alpha": [0.1, 0.2]}}, definition="success_thereafter")
    rows = tables.summary_rows(res)
    assert [r["definition"] for r in rows] == ["success_thereafter"] * 2
    assert [r["mean"] for r in rows] == [3.0, 2.0] and rows[0]["converged"] == pytest.approx(2 / 3)
    assert rows[0]["sustained_success.mean"] == 0.0
    assert rows[0]["sustained_success.converged"] == pytest.approx(1 / 3)
    assert "success_thereafter.mean" not in rows[0]
    # A setting where no run converges under a definition: NaN mean, zero converged.
    none = np.zeros((2, 3, 12), bool)
    none[0] = True
    res = result(none, np.where(none, 20, 400), {"grid": {"agent.alpha": [0.1, 0.2]}})
    rows = tables.summary_rows(res)
    assert math.isnan(rows[1]["first_streak.mean"]) and rows[1]["first_streak.converged"] == 0.0
    assert rows[0]["first_streak.mean"] == 0.0 and rows[0]["first_streak.converged"] == 1.0
