"""Tables: statistics per setting, the ranking of a sweep, the rows of
summary.csv and the final table."""

import io

import numpy as np

from dmarl_jax import config as C
from dmarl_jax.engine.execute import ExperimentResult
from dmarl_jax.engine.plan import setting_configs
from dmarl_jax.report import metrics, tables


def result(success, steps, sweep=None):
    raw = {"experiment": {"name": "t", "restarts": success.shape[1], "episodes": success.shape[2]}}
    if sweep:
        raw["sweep"] = sweep
    cfg = C.validate(raw)
    overrides, _ = setting_configs(cfg)
    return ExperimentResult(cfg=cfg, overrides=overrides, arrays={"success": success, "steps": steps},
                            compile_s=0.0, run_s=0.0, run_steps=0)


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
