"""A sweep's settings are checked as one by one, in order, would check
them (the same first bad setting, the same message), but once per group
of settings and with arrays over each group, so the largest grid allowed
(10^6 settings) validates in seconds; progress goes to an optional
callable."""

import math

import numpy as np
import pytest
from builders import smoke

from dmarl_jax import config as C
from dmarl_jax.config import checks, grids, sizes

PAPER_SCALE = {"experiment": {"episodes": 100, "restarts": 1}, "env": {"max_steps": 400}}
SHORT = {"experiment": {"episodes": 10, "restarts": 1}, "env": {"max_steps": 100}}


def one_by_one(cfg: dict, source: str):
    """The definition: every setting merged and checked in order, and the
    running total of steps; the error as ("setting", message) or
    ("total", None), or None."""
    base = {s: v for s, v in cfg.items() if s != "sweep"}
    total = 0
    for i, ov in enumerate(grids.expand(cfg)):
        merged = {s: dict(v) for s, v in base.items()}
        for dotted, value in ov.items():
            section, key = dotted.split(".")
            merged[section][key] = value
        text = ", ".join(f"{k}={C.schema.short(v, 40)}" for k, v in ov.items())
        try:
            checks.check_consistency(merged, f"{source}: sweep setting {i} ({text})")
        except C.ConfigError as err:
            return "setting", str(err)
        ex = merged["experiment"]
        total += ex["restarts"] * ex["episodes"] * merged["env"]["max_steps"]
        if total > sizes.MAX_TOTAL_STEPS:
            return "total", None
    return None


def grouped(cfg: dict, source: str):
    try:
        checks.check_settings(cfg, source)
    except C.ConfigError as err:
        msg = str(err)
        return ("total", None) if "the sweep asks for more than" in msg else ("setting", msg)
    return None


def config(raw: dict) -> dict:
    """A validated config with its [sweep] attached unchecked."""
    cfg = C.validate({s: v for s, v in raw.items() if s != "sweep"}, "g.toml")
    cfg["sweep"] = grids.validate_sweep(raw["sweep"], "g.toml")
    return cfg


def merge(*tables):
    out: dict = {}
    for t in tables:
        for s, v in t.items():
            out[s] = {**out.get(s, {}), **v} if isinstance(v, dict) and s != "sweep" else v
    return out


ANNULUS = {"env": {"goal": "annulus", "goal_r_low": 10.0, "goal_r_high": 20.0}}
CASES = {
    "q overflow": merge(
        PAPER_SCALE, {"sweep": {"grid": {"reward.n": [1.0, 2.0, 30.0, 31.0], "agent.alpha": [0.1, 0.5]}}}
    ),
    "q overflow, gamma < 1 caps it": merge(
        PAPER_SCALE, {"sweep": {"grid": {"reward.n": [2.0, 30.0, 60.0], "agent.gamma": [0.5, 1.0, 0.99]}}}
    ),
    "goal radii in the wrong order": merge(
        ANNULUS, {"sweep": {"grid": {"env.goal_r_low": [5.0, 15.0, 25.0], "env.goal_r_high": [23.0, 20.0]}}}
    ),
    "goal angles in the wrong order": {
        "sweep": {"grid": {"env.goal_phi_low": [-1.0, 0.5], "env.goal_phi_high": [1.0, 0.0]}}
    },
    "reach at the tolerance's edge": merge(
        ANNULUS,
        {"sweep": {"grid": {"env.goal_r_high": [20.0, 23.375, 24.375, 24.5], "env.tolerance": [1.0, 0.5, 1.125]}}},
    ),
    "reach in height": merge(
        ANNULUS,
        {"robot": {"name": "scara"}},
        {"sweep": {"grid": {"env.goal_z": [-2.0, 0.0, 3.0, 3.5], "env.goal_r_high": [20.0, 40.0]}}},
    ),
    "reach with the home height": merge(
        ANNULUS,
        {"robot": {"name": "scara"}},
        {"sweep": {"grid": {"env.goal_z": ["home", 1.0], "env.goal_r_high": [40.0, 41.0, 41.25]}}},
    ),
    "robots and per-joint lists": {
        "actions": {"step": [0.1, 0.1, 0.1]},
        "sweep": {
            "settings": [
                {"agent.alpha": 0.2},
                {"robot.name": "planar_chain", "robot.n_links": 3},
                {"robot.name": "scara"},
                {"robot.name": "scara", "actions.step": 0.1},
            ]
        },
    },
    "joint bins against the robot": {
        "sweep": {"grid": {"observation.joint_bins": [4, [2, 3, 4], [2, 3]], "agent.alpha": [0.1, 0.2]}}
    },
    "a split beta only in some settings": merge(
        PAPER_SCALE,
        {
            "sweep": {
                "settings": [
                    {"reward.n": 2.0},
                    {"reward.goal_beta": 10.0},
                    {"reward.step_beta": 1e35},
                    {"reward.step_beta": 2.0**115},
                    {"reward.step_beta": 2.0**115 * 1.001},
                ]
            }
        },
    ),
    "discrete rewards and the episode's return": {
        "reward": {"kind": "discrete"},
        "env": {"max_steps": 25},
        "experiment": {"episodes": 2},
        "sweep": {"grid": {"reward.goal_value": [1.0, 1e36, 6e36, 7e36, 1e37], "reward.fail_value": [-1.0, -3e37]}},
    },
    "the authors' elbow penalty": merge(
        PAPER_SCALE,
        {"robot": {"name": "scara"}, "reward": {"kind": "authors"}},
        {"sweep": {"grid": {"reward.elbow_gain": [0.1, 1e30, 1e33], "reward.beta": [1.0, 1e-3]}}},
    ),
    "shaping": merge(
        PAPER_SCALE,
        {"reward": {"shaping": True}},
        {"sweep": {"grid": {"reward.shaping_n": [1.0, 20.0, 27.0, 30.0], "reward.shaping_beta": [1.0, 1e5]}}},
    ),
    "a learner's second rate": merge(
        PAPER_SCALE,
        {"agent": {"learner": "hysteretic"}, "reward": {"n": 20.0}},
        {"sweep": {"grid": {"agent.alpha_neg": [1e-6, 0.5, 1.0], "agent.alpha": [1e-6, 1e-3]}}},
    ),
    "increments times step": {
        "actions": {"increments": [-2.0, 2.0]},
        "sweep": {"grid": {"actions.step": [0.1, 8e37, 9e37]}},
    },
    "steps in all": {
        "experiment": {"restarts": 10**5, "episodes": 100},
        "sweep": {"grid": {"env.max_steps": [10**4, 10**5, 10]}},
    },
    "steps in all, a bad setting first": {
        "experiment": {"restarts": 10**5, "episodes": 100},
        "sweep": {"grid": {"reward.n": [2.0, 60.0], "env.max_steps": [10**4, 10**5]}},
    },
    "random samples": merge(
        PAPER_SCALE,
        {"sweep": {"random": {"reward.n": [0.0, 40.0], "agent.alpha": [1e-3, 1.0]}, "samples": 64, "sample_seed": 3}},
    ),
    "all valid": merge(
        SHORT, {"sweep": {"grid": {"agent.alpha": [0.1, 0.2], "reward.n": [1.0, 2.0], "env.tolerance": [0.5, 1.0]}}}
    ),
}


@pytest.mark.parametrize("name", list(CASES))
def test_the_first_bad_setting_and_its_message_are_those_of_one_by_one(name):
    cfg = config(CASES[name])
    expected = one_by_one(cfg, "g.toml")
    assert grouped(cfg, "g.toml") == expected
    if name != "all valid":
        assert expected is not None, "the case should hold a bad setting"


def test_random_grids_agree_with_one_by_one():
    """Grids drawn around the limits of every check that reads a column."""
    rng = np.random.default_rng(11)
    pools = {
        "reward.n": [0.0, 2.0, 14.0, 15.0, 29.0, 40.0],
        "reward.beta": [1e-3, 1.0, 1e3, 1e30],
        "reward.epsilon": [0.0, 1e36, 2e36],
        "agent.gamma": [0.0, 0.9, 0.999, 1.0],
        "agent.alpha": [1e-6, 0.01, 1.0],
        "agent.q_init": [0.0, -1e37, 5e37],
        "env.goal_r_high": [15.0, 23.375, 24.0, 24.375, 25.0],
        "env.goal_r_low": [0.0, 20.0, 24.0],
        "env.tolerance": [0.1, 0.625, 1.0],
        "env.goal_z": [0.0, 0.5, "home"],
        "env.max_steps": [10, 400, 4000],
        "observation.joint_bins": [0, 4, [1, 2, 3]],
        "actions.step": [0.01, [0.01, 0.02, 0.03], 1e37],
    }
    names = list(pools)
    disagreements = []
    for _ in range(40):
        keys = rng.choice(names, size=int(rng.integers(1, 4)), replace=False)
        grid = {
            k: [pools[k][j] for j in sorted(rng.choice(len(pools[k]), size=min(3, len(pools[k])), replace=False))]
            for k in keys
        }
        raw = merge(
            {"experiment": {"episodes": int(rng.choice([10, 100, 1000])), "restarts": 1}},
            {"env": {"goal": str(rng.choice(["joints", "annulus"])), "goal_r_low": 0.0, "goal_r_high": 20.0}},
            {"sweep": {"grid": grid}},
        )
        cfg = config(raw)
        a, b = grouped(cfg, "g.toml"), one_by_one(cfg, "g.toml")
        if a != b:
            disagreements.append((grid, a, b))
    assert not disagreements


def test_a_grid_is_checked_once_per_group(monkeypatch):
    calls = []
    real = checks.check_consistency
    monkeypatch.setattr(checks, "check_consistency", lambda cfg, source: calls.append(source) or real(cfg, source))
    n = 100
    raw = merge(
        SHORT,
        {
            "sweep": {
                "grid": {
                    "agent.alpha": [(i + 1) / n for i in range(n)],
                    "reward.n": [1.0 + i / n for i in range(n)],
                    "observation.joint_bins": [3, 4],
                }
            }
        },
    )
    cfg = C.validate(raw, "g.toml")
    assert grids.count(cfg) == 2 * n * n and calls == ["g.toml"]  # the base; no setting needed its own check
    # A bad setting is checked on its own, after the arrays flagged it. With
    # n = 40, eq. (5) saturates at R = 2**115 (d = 46.75 > 2**(115 / 40)); over
    # T = 41 x 50 = 2050 updates, R + 2 alpha R T passes F32_MAX / 2 = 1.7014e38
    # at alpha = 1 (1.7035e38), not at 0.99 (1.6864e38).
    calls.clear()
    raw["sweep"]["grid"]["reward.n"][-1] = 40.0
    raw["experiment"]["episodes"], raw["env"]["max_steps"] = 41, 50
    first_bad = "g.toml: sweep setting 19998 (agent.alpha=1.0, reward.n=40.0, observation.joint_bins=3)"
    with pytest.raises(C.ConfigError) as err:
        C.validate(raw, "g.toml")
    assert str(err.value).startswith(f"{first_bad}: Q values could reach")
    assert calls == ["g.toml", first_bad]


def test_a_grid_validates_and_expands_to_every_crossed_setting_in_order():
    """Every combination once, the last key varying fastest, each a plain
    override dict (the time a 10^6-setting grid takes is measured by
    bench/sweep_scale.py, not here)."""
    alphas, gammas, ns = [0.1, 0.2, 0.3], [0.0, 0.5], [1.0, 2.0, 3.0, 4.0]
    raw = merge(SHORT, {"sweep": {"grid": {"agent.alpha": alphas, "agent.gamma": gammas, "reward.n": ns}}})
    cfg = C.apply_sets(C.validate(raw), C.parse_sets(["env.tolerance=1.5"]))
    settings = grids.expand(cfg)
    want = [{"agent.alpha": a, "agent.gamma": g, "reward.n": n} for a in alphas for g in gammas for n in ns]
    assert settings == want
    assert cfg["env"]["tolerance"] == 1.5


def test_progress_goes_to_the_callable_once_the_check_runs_long(monkeypatch, tmp_path):
    raw = {"sweep": {"grid": {"observation.joint_bins": [3, 4], "agent.alpha": [0.1, 0.2]}}}
    lines: list[str] = []
    C.validate(raw, "p.toml", progress=lines.append)
    assert lines == []  # quick: silent
    monkeypatch.setattr(checks, "PROGRESS_AFTER_S", 0.0)
    monkeypatch.setattr(checks, "PROGRESS_EVERY_S", 0.0)
    C.validate(raw, "p.toml", progress=lines.append)
    assert lines and all(line.startswith("p.toml: checking 4 sweep settings: ") for line in lines)
    assert "all 4 done" in lines[-1] and all(" done (" in line and "\n" not in line for line in lines)
    # load and --set pass it on; without it, nothing is called.
    path = tmp_path / "p.toml"
    path.write_text('[sweep]\ngrid = { "observation.joint_bins" = [3, 4], "agent.alpha" = [0.1, 0.2] }\n')
    got: list[str] = []
    cfg = C.load(path, progress=got.append)
    assert got and got[-1].startswith(f"{path}: checking 4 sweep settings: all 4 done")
    got.clear()
    C.apply_sets(cfg, C.parse_sets(["env.tolerance=2.0"]), progress=got.append)
    assert got and got[-1].startswith("--set env.tolerance: checking 4 sweep settings: all 4 done")
    got.clear()
    C.apply_sets(smoke(), C.parse_sets(['sweep.grid={"agent.alpha" = [0.1, 0.2]}']), progress=got.append)
    assert got and got[-1].startswith("--set sweep.grid: checking 2 sweep settings: all 2 done")
    C.validate(raw, "p.toml")


def test_setting_ids_and_order_are_those_of_the_expansion():
    # The grouping must not reorder: the first bad setting in expansion order is named.
    raw = merge(PAPER_SCALE, {"sweep": {"grid": {"observation.joint_bins": [3, 4], "reward.n": [2.0, 30.0]}}})
    with pytest.raises(C.ConfigError, match=r"sweep setting 1 \(observation.joint_bins=3, reward.n=30.0\)"):
        C.validate(raw)
    assert math.prod(len(v) for v in raw["sweep"]["grid"].values()) == 4
