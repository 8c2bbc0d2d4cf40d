"""From a config to a run: the static spec with the learner and
architecture values it names, the traced params, and the static key that
groups settings into one compiled program."""

from pathlib import Path

import numpy as np
import pytest
from builders import tiny

from dmarl_jax import config as C
from dmarl_jax.agents import architectures, learners

CONFIGS = sorted((Path(__file__).resolve().parents[2] / "configs").glob("*.toml"))


def test_paper_scara_matches_the_authors_code():
    cfg = C.load(next(p for p in CONFIGS if p.name == "paper_scara.toml"))
    p = C.params(cfg)
    assert cfg["reward"]["kind"] == "authors"
    np.testing.assert_allclose(
        np.asarray(p.env.increments * p.env.step_size[0]), [-0.02, -0.01, 0, 0.01, 0.02], rtol=1e-6
    )
    assert float(p.agent.alpha) == pytest.approx(0.3) and float(p.agent.gamma) == 1.0
    assert float(p.env.reward.goal_beta) == pytest.approx(1e8)
    assert float(p.env.reward.step_beta) == pytest.approx(1e-4)
    # Goal z is the tool z at home, q = (0, 0, 0, 2): z = -d4 = -2.
    assert float(p.env.goal_z) == pytest.approx(-2.0)


def test_static_key_separates_shapes_only():
    a = C.validate({"agent": {"alpha": 0.1}})
    b = C.validate({"agent": {"alpha": 0.9}, "experiment": {"seed": 3}})
    c = C.validate({"observation": {"joint_bins": 4}})
    assert C.static_key(a) == C.static_key(b)
    assert C.static_key(a) != C.static_key(c)


def test_train_spec_holds_the_named_values():
    spec = C.train_spec(
        tiny(
            {
                "agent.learner": "hysteretic_q",
                "agent.architecture": "centralized",
                "agent.tie_break": "first",
                "agent.bootstrap_terminal": True,
            }
        )
    )
    assert spec.learner is learners.get("hysteretic_q") and spec.architecture is architectures.get("centralized")
    assert spec.tie_break == "first" and spec.bootstrap_terminal
    assert C.static_key(tiny({"agent.tie_break": "first"})) != C.static_key(tiny())


def test_a_dh_table_restating_planar_3link_runs_bit_identically():
    from builders import assert_same

    from dmarl_jax.engine import execute

    base = C.with_overrides(
        C.load(next(p for p in CONFIGS if p.name == "paper_planar.toml")),
        {"experiment.restarts": 6, "experiment.episodes": 8, "env.max_steps": 80},
    )
    dh = C.with_overrides(
        base,
        {
            "robot.name": "dh",
            "robot.joint_types": "RRR",
            "robot.a": [8.625, 8.625, 6.125],
            "robot.alpha": [0.0, 0.0, 0.0],
            "robot.d": [0.0, 0.0, 0.0],
            "robot.theta": [0.0, 0.0, 0.0],
        },
    )
    assert C.n_joints(dh) == 3 and C.static_key(dh) != C.static_key(base)
    a = execute.run_experiment(base, return_q=True).arrays
    b = execute.run_experiment(dh, return_q=True).arrays
    assert_same(a, b)
    # The DH values are traced: a sweep over link lengths compiles once.
    swept = C.validate({**dh, "sweep": {"grid": {"robot.a": [[8.625, 8.625, 6.125], [9.0, 8.0, 6.0]]}}})
    assert (
        len(
            {
                C.static_key(c)
                for c in [
                    C.with_overrides(swept, ov)
                    for ov in [{"robot.a": [8.625, 8.625, 6.125]}, {"robot.a": [9.0, 8.0, 6.0]}]
                ]
            }
        )
        == 1
    )
