"""Planning: settings into static groups, memory estimates that count the
learner's own tables, refusals with the estimate."""

import tomllib
from pathlib import Path

import pytest
from builders import smoke

from dmarl_jax import config as C
from dmarl_jax.config import grids
from dmarl_jax.engine import budget, plan as plan_mod, settings

SMOKE = str(C.shipped_path("smoke.toml"))


def test_forced_plan_and_estimate():
    cfg = smoke()
    with pytest.raises(plan_mod.PlanError, match="per device"):
        plan_mod.plan([cfg], memory_gb=1e-7)
    p = plan_mod.plan([cfg], memory_gb=1e-7, force=True)
    assert p.groups[0].chunk_runs >= 2
    est = budget.run_bytes(p.groups[0].spec, p.groups[0].params)
    assert est["q_tables"] == 3 * 27 * 5 * 4 and est["logs"] == 5 * 17 and est["device"] > est["state"]


@pytest.mark.parametrize(
    "agent,q_bytes",
    [
        ({"architecture": "centralized"}, 27 * 5**3 * 4),  # one table: 27 states x 125 joint actions
        ({"learner": "lenient"}, 3 * 27 * 5 * 4),  # per-joint tables, plus temperatures of that size
    ],
)
def test_estimate_counts_the_learners_own_tables(agent, q_bytes):
    """The memory plan sizes the tables the run really carries: the
    centralized table, and the lenient learner's temperatures (on the device,
    never in the output)."""
    raw = tomllib.loads(Path(SMOKE).read_text())
    raw.pop("sweep", None)
    raw["agent"].update(agent)
    cfg = C.validate(raw, "estimate")
    spec, params = C.train_spec(cfg), C.params(cfg)
    est = budget.run_bytes(spec, params)
    assert est["q_tables"] == q_bytes
    extra = q_bytes if agent.get("learner") == "lenient" else 0  # the temperatures
    assert est["state"] >= q_bytes + extra
    assert est["output"] <= est["state"] - q_bytes - extra  # tables stay on the device unless returned


def test_options_and_keywords_plan_alike():
    """plan() takes a PlanOptions value, keywords, or both (keywords win)."""
    cfg = C.load(SMOKE)
    by_keywords = plan_mod.plan([cfg], chunk_runs=4, shard=(1, 2))
    by_options = plan_mod.plan([cfg], plan_mod.PlanOptions(chunk_runs=4, shard=(1, 2)))
    both = plan_mod.plan([cfg], plan_mod.PlanOptions(chunk_runs=8, shard=(1, 2)), chunk_runs=4)
    assert by_keywords.id == by_options.id == both.id
    assert by_keywords.estimate == by_options.estimate == both.estimate
    with pytest.raises(TypeError):
        plan_mod.plan([cfg], chunk_run=4)


def test_settings_that_share_their_static_values_share_a_group():
    cfg = C.load(SMOKE)
    overrides, configs = settings.setting_configs(cfg)
    groups = settings.static_groups(cfg.get("sweep"), overrides, configs)
    assert sorted(i for g in groups for i in g) == list(range(len(overrides)))
    keys = [{C.static_key(configs[i]) for i in g} for g in groups]
    assert all(len(k) == 1 for k in keys) and len(set.union(*keys)) == len(groups)


# -- the time limit, from the sweep's values alone -------------------------------------


def _grid(sweep_grid: dict) -> dict:
    """The smoke config with ``sweep_grid`` as its grid, validated."""
    raw = tomllib.loads(Path(SMOKE).read_text())
    raw["sweep"] = {"grid": sweep_grid}
    return C.validate(raw, "grid")


@pytest.mark.parametrize("shard", [None, (0, 3), (1, 3)])
@pytest.mark.parametrize(
    "sweep_grid",
    [
        {"agent.alpha": [0.1, 0.5], "env.max_steps": [10, 60, 35], "reward.n": [1.0, 2.0]},
        {"env.max_steps": [10, 60]},
        {"agent.alpha": [0.1, 0.5, 0.9]},
    ],
)
def test_the_quick_worst_case_is_the_planned_one(sweep_grid, shard):
    cfg = _grid(sweep_grid)
    p = plan_mod.plan([cfg], shard=shard, force=True)
    assert budget.worst_run_steps(cfg, shard) == (p.estimate["runs"], p.estimate["worst_run_steps"])
    listed = dict(cfg, sweep={**cfg["sweep"], "mode": "settings", "settings": grids.expand(cfg)})
    assert budget.worst_run_steps(listed, shard) == budget.worst_run_steps(cfg, shard)


def test_a_million_settings_are_refused_before_any_is_built(monkeypatch):
    cfg = smoke()
    # 100 x 100 x 100 settings; validating them all is the config checks' work, not the planner's.
    axes = {
        "agent.alpha": [round(0.01 * i, 2) for i in range(1, 101)],
        "agent.gamma": [round(0.5 + 0.004 * i, 3) for i in range(100)],
        "env.max_steps": list(range(60, 160)),
    }
    cfg = dict(cfg, sweep={**cfg["sweep"], "grid": axes})
    assert grids.count(cfg) == 10**6

    def built(*a, **k):
        raise AssertionError("a setting was built before the time limit refused the sweep")

    monkeypatch.setattr(grids, "expand", built)
    monkeypatch.setattr(plan_mod, "setting_configs", built)
    with pytest.raises(plan_mod.PlanError, match=r"4000000 runs .* the limit is 1 h \(sweep.max_hours / --max-hours"):
        plan_mod.plan([cfg], max_hours=1)
    with pytest.raises(AssertionError, match="was built"):  # within the limit, planning goes on to the settings
        plan_mod.plan([cfg], max_hours=1e6)
