"""Planning: settings into static groups, memory estimates that count the
learner's own tables, refusals with the estimate."""

import tomllib
from pathlib import Path

import pytest
from builders import smoke

from dmarl_jax import config as C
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
