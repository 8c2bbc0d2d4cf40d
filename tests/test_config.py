"""Config schema: the shipped configs load, bad input is refused with a
one-line message that names the key, dumps round-trips."""

import tomllib
from pathlib import Path

import numpy as np
import pytest

from dmarl_jax import config as C, grid

CONFIGS = sorted((Path(__file__).resolve().parents[1] / "configs").glob("*.toml"))


def test_configs_folder_is_the_shipped_one():
    names = {p.name for p in CONFIGS}
    assert {"paper_planar.toml", "paper_scara.toml", "smoke.toml"} <= names


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_shipped_configs_validate_and_round_trip(path):
    cfg = C.load(path)
    again = C.validate(tomllib.loads(C.dumps(cfg)))
    assert again == cfg
    for _, c in zip(range(3), [cfg]):
        C.train_spec(c)
        C.params(c)


def test_paper_scara_matches_the_authors_code():
    cfg = C.load(next(p for p in CONFIGS if p.name == "paper_scara.toml"))
    p = C.params(cfg)
    assert cfg["reward"]["kind"] == "authors"
    np.testing.assert_allclose(np.asarray(p.env.increments * p.env.step_size[0]),
                               [-0.02, -0.01, 0, 0.01, 0.02], rtol=1e-6)
    assert float(p.agent.alpha) == pytest.approx(0.3) and float(p.agent.gamma) == 1.0
    assert float(p.env.reward.goal_beta) == pytest.approx(1e8)
    assert float(p.env.reward.step_beta) == pytest.approx(1e-4)
    # Goal z is the tool z at home, q = (0, 0, 0, 2): z = -d4 = -2.
    assert float(p.env.goal_z) == pytest.approx(-2.0)


@pytest.mark.parametrize("raw, needle", [
    ({"agent": {"alpah": 0.3}}, "did you mean 'alpha'"),
    ({"agnet": {"alpha": 0.3}}, "did you mean 'agent'"),
    ({"agent": {"alpha": 0.0}}, "allowed: (0, 1]"),
    ({"agent": {"alpha": "fast"}}, "expected a number"),
    ({"agent": {"gamma": 1.5}}, "agent.gamma"),
    ({"agent": {"epsilon": -0.1}}, "agent.epsilon"),
    ({"reward": {"n": -1.0}}, "reward.n"),
    ({"reward": {"beta": 0.0}}, "reward.beta"),
    ({"reward": {"kind": "sparse"}}, "allowed: continuous | discrete | authors"),
    ({"robot": {"name": "puma"}}, "robot.name"),
    ({"env": {"max_steps": 0}}, "env.max_steps"),
    ({"agent": {"learner": "ppo"}}, "agent.learner"),
    ({"actions": {"step": [0.1, 0.2]}}, "actions.step has 2 entries"),
    ({"metrics": {"definition": "fast"}}, "metrics.definition"),
    ({"sweep": {"grid": {"agent.alpah": [0.1]}}}, "did you mean 'alpha'"),
    ({"sweep": {"grid": {"agent.alpha": []}}}, "non-empty list"),
    ({"sweep": {"grid": {"agent.alpha": [0.1, 2.0]}}}, "out of range"),
])
def test_bad_values_name_the_key(raw, needle):
    with pytest.raises(C.ConfigError) as err:
        C.validate(raw, "my.toml")
    msg = str(err.value)
    assert needle in msg and msg.startswith("my.toml") and "\n" not in msg


def test_missing_and_invalid_files(tmp_path):
    with pytest.raises(C.ConfigError, match="no such config file"):
        C.load(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[agent\nalpha = ")
    with pytest.raises(C.ConfigError, match="not valid TOML"):
        C.load(bad)


def test_set_value_and_parse_value():
    cfg = C.validate({})
    assert C.set_value(cfg, "agent.alpha", C.parse_value("0.5"))["agent"]["alpha"] == 0.5
    assert C.set_value(cfg, "robot.name", C.parse_value("scara"))["robot"]["name"] == "scara"
    assert cfg["agent"]["alpha"] == 0.3  # the original is untouched
    with pytest.raises(C.ConfigError, match="section.key"):
        C.set_value(cfg, "alpha", 0.5)


def test_grid_expansion_and_stable_setting_ids():
    cfg = C.validate({"sweep": {"grid": {"agent.alpha": [0.1, 0.2], "reward.n": [1.0, 2.0, 3.0]}}})
    settings = grid.expand(cfg)
    assert len(settings) == 6 and settings[0] == {"agent.alpha": 0.1, "reward.n": 1.0}
    assert grid.setting_id(settings[0]) == grid.setting_id(dict(reversed(list(settings[0].items()))))
    assert len({grid.setting_id(s) for s in settings}) == 6
    rnd = C.validate({"sweep": {"random": {"agent.alpha": [0.1, 0.9]}, "samples": 5}})
    vals = [s["agent.alpha"] for s in grid.expand(rnd)]
    assert len(vals) == 5 and all(0.1 <= v <= 0.9 for v in vals)
    assert vals == [s["agent.alpha"] for s in grid.expand(rnd)]


def test_static_key_separates_shapes_only():
    a = C.validate({"agent": {"alpha": 0.1}})
    b = C.validate({"agent": {"alpha": 0.9}, "experiment": {"seed": 3}})
    c = C.validate({"observation": {"joint_bins": 4}})
    assert C.static_key(a) == C.static_key(b)
    assert C.static_key(a) != C.static_key(c)
