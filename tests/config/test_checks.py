"""Validation: every mistake a user can make in a config is refused in one
line naming the source and the key, before any work; sizes and the float32
bound on Q values."""

import math
import tracemalloc
from pathlib import Path

import pytest
from builders import tiny

from dmarl_jax import config as C
from dmarl_jax.config import numerics, sizes
from dmarl_jax.config.values import F32_MAX
from dmarl_jax.core import rewards


@pytest.mark.parametrize(
    "raw, needle",
    [
        ({"agent": {"alpah": 0.3}}, "did you mean 'alpha'"),
        ({"agnet": {"alpha": 0.3}}, "did you mean 'agent'"),
        ({"agent": {"alpha": 0.0}}, "allowed: (0, 1]"),
        ({"agent": {"alpha": "fast"}}, "expected a number"),
        ({"agent": {"gamma": 1.5}}, "agent.gamma"),
        ({"agent": {"epsilon": -0.1}}, "agent.epsilon"),
        ({"reward": {"n": -1.0}}, "reward.n"),
        ({"reward": {"beta": 0.0}}, "reward.beta"),
        ({"reward": {"kind": "sparse"}}, "allowed: " + " | ".join(rewards.NAMES)),
        ({"robot": {"name": "puma"}}, "robot.name"),
        ({"env": {"max_steps": 0}}, "env.max_steps"),
        ({"agent": {"learner": "ppo"}}, "agent.learner"),
        ({"actions": {"step": [0.1, 0.2]}}, "actions.step has 2 entries"),
        ({"metrics": {"definition": "fast"}}, "metrics.definition"),
        ({"sweep": {"grid": {"agent.alpah": [0.1]}}}, "did you mean 'alpha'"),
        ({"sweep": {"grid": {"agent.alpha": []}}}, "non-empty list"),
        ({"sweep": {"grid": {"agent.alpha": [0.1, 2.0]}}}, "out of range"),
    ],
)
def test_bad_values_name_the_key(raw, needle):
    with pytest.raises(C.ConfigError) as err:
        C.validate(raw, "my.toml")
    msg = str(err.value)
    assert needle in msg and msg.startswith("my.toml") and "\n" not in msg


PAPER_SCALE = {"experiment": {"episodes": 100}, "env": {"max_steps": 400}}

BAD = [
    # types
    ({"agent": {"alpha": [0.1, 0.2]}}, "agent.alpha: expected a number (one value"),
    ({"agent": {"alpha": True}}, "agent.alpha: expected a number"),
    ({"experiment": {"restarts": 3.0}}, "experiment.restarts: expected an integer"),
    ({"experiment": {"restarts": True}}, "experiment.restarts: expected an integer"),
    ({"env": {"first_quadrant": 1}}, "env.first_quadrant: expected true or false"),
    ({"robot": {"name": 3}}, "robot.name: expected a string"),
    ({"env": {"goal_z": "top"}}, 'env.goal_z: expected a number or "home"'),
    ({"actions": {"increments": []}}, "actions.increments: expected a non-empty list"),
    ({"actions": {"increments": [1.0, "x"]}}, "actions.increments: expected a number"),
    # non-finite and float32-unrepresentable numbers (TOML allows nan and inf)
    ({"agent": {"alpha": math.nan}}, "agent.alpha: expected a finite number"),
    ({"agent": {"q_init": math.inf}}, "agent.q_init: expected a finite number"),
    ({"agent": {"q_init": -math.inf}}, "agent.q_init: expected a finite number"),
    ({"agent": {"q_init": 10**400}}, "agent.q_init: expected a number within float32's range"),
    ({"agent": {"q_init": 1e39}}, "float32's range"),
    ({"env": {"tolerance": 1e-40}}, "env.tolerance: expected 0 or a magnitude of at least"),
    # ranges
    ({"agent": {"alpha": 1.5}}, "allowed: (0, 1]"),
    ({"agent": {"gamma": -0.1}}, "agent.gamma: -0.1 is out of range; allowed: [0, 1]"),
    ({"agent": {"epsilon": 1.1}}, "agent.epsilon: 1.1 is out of range; allowed: [0, 1]"),
    ({"reward": {"beta": -1.0}}, "reward.beta"),
    ({"reward": {"step_n": -2.0}}, "reward.step_n"),
    ({"experiment": {"seed": -1}}, "experiment.seed: -1 is out of range"),
    ({"experiment": {"seed": 2**63}}, "experiment.seed"),
    ({"experiment": {"restarts": 0}}, "experiment.restarts"),
    ({"experiment": {"episodes": 0}}, "experiment.episodes"),
    ({"env": {"max_steps": -5}}, "env.max_steps"),
    ({"env": {"max_steps": 10**7 + 1}}, "env.max_steps: 10000001 is out of range; allowed: [1, 10000000]"),
    ({"experiment": {"episodes": 10**6 + 1}}, "experiment.episodes: 1000001 is out of range; allowed: [1, 1000000]"),
    # a zero that makes the task impossible
    ({"env": {"angle_tolerance": 0.0}}, "env.angle_tolerance: 0.0 is out of range; allowed: (0, 3.14159"),
    ({"env": {"tolerance": 0.0}}, "env.tolerance: 0.0 is out of range; allowed: (0, inf]"),
    ({"actions": {"increments": [0.0, 0.0]}}, "actions.increments are all 0: no action moves a joint"),
    ({"actions": {"increments": 0.0}}, "allowed: at least one nonzero increment"),
    # integers too long to show
    (
        {"experiment": {"seed": 10**5000}},
        "experiment.seed: an integer of about 5,001 digits is out of range; allowed: [0, 2147483647]",
    ),
    ({"experiment": {"restarts": -(10**5000)}}, "allowed: [1, 10000000]"),
    ({"env": {"goal_r_low": 30.0, "goal_r_high": 20.0}}, "env.goal_r_low (30.0) exceeds env.goal_r_high"),
    ({"env": {"goal_phi_low": 1.0, "goal_phi_high": 0.0}}, "env.goal_phi_low (1.0) exceeds"),
    ({"env": {"goal_q_low": [1.0, 0.0, 0.0], "goal_q_high": [0.0, 0.0, 0.0]}}, "env.goal_q_low"),
    ({"env": {"goal_q_low": [0.0, 0.0]}}, "env.goal_q_low has 2 entries; the robot has 3 joints"),
    ({"robot": {"lengths": [1.0, -1.0, 1.0]}}, "robot.lengths must be positive"),
    ({"robot": {"name": "scara", "lengths": [1.0, 1.0]}}, "robot.lengths applies to planar robots only"),
    ({"reward": {"elbow_joint": 3, "kind": "authors"}}, "reward.elbow_joint is 3; allowed: 0 to 2"),
    # names
    ({"robot": {"name": "scra"}}, "did you mean 'scara'"),
    ({"reward": {"kind": "continous"}}, "did you mean 'continuous'"),
    ({"agent": {"learner": "qlearning"}}, "did you mean 'q_learning'"),
    ({"metrics": {"definition": "sustained"}}, "metrics.definition"),
    ({"experiment": {"name": "a/b"}}, "experiment.name 'a/b' becomes a file name"),
    ({"experiment": {"name": ""}}, "experiment.name"),
    ({"experiment": {"name": ".hidden"}}, "experiment.name"),
    # structure
    ({"agent": 3}, "[agent] must be a table"),
    ({"agent": {"alpha": {"value": 0.3}}}, "agent.alpha: expected a number"),
    # sizes
    ({"experiment": {"episodes": 10**6}, "env": {"max_steps": 10**4}}, "overflows the int32 step counter"),
    (
        {"experiment": {"restarts": 10**6, "episodes": 10**4}, "env": {"max_steps": 1000}},
        "1e+13 environment steps; allowed: at most 1e+12",
    ),
    (
        {
            "robot": {"name": "planar_chain", "n_links": 64},
            "observation": {"joint_bins": 4096},
            "actions": {"increments": [float(i) for i in range(40)]},
        },
        "64 float32 table(s) of 110,592 states x 40 actions",
    ),
    # numerics
    ({"reward": {"n": 30.0}, **PAPER_SCALE}, "Q values could reach"),
    ({"reward": {"kind": "discrete", "goal_value": 1e37}}, "an episode's return could reach"),
    ({"reward": {"beta": 1e36}}, "reward.beta is 1e+36; eq. (5) saturates at 2**115"),
    ({"reward": {"beta": 1.0, "step_beta": 1e35}}, "reward.step_beta is 1e+35"),
    ({"reward": {"kind": "authors", "elbow_gain": 3e36}, "robot": {"name": "scara"}}, "rewards could reach"),
    ({"env": {"goal": "annulus", "goal_r_high": 1e20}}, "overflow float32 when squared"),
    ({"actions": {"step": 3e38, "increments": [-2.0, 2.0]}}, "actions.increments x actions.step"),
    # sweeps
    ({"sweep": 3}, "[sweep] must be a table"),
    ({"sweep": {"grid": []}}, "sweep.grid must be a non-empty table"),
    ({"sweep": {"grid": {}}}, "sweep.grid must be a non-empty table"),
    ({"sweep": {"grid": {"agent.alpha": 0.1}}}, "sweep.grid.agent.alpha must be a non-empty list"),
    ({"sweep": {"grid": {"agent.alpha": ["fast"]}}}, "sweep.grid.agent.alpha: expected a number"),
    ({"sweep": {"grid": {"agent.alpha": [math.nan]}}}, "expected a finite number"),
    ({"sweep": {"grid": {"alpha": [0.1]}}}, "must be written section.key"),
    (
        {
            "sweep": {
                "grid": {
                    "agent.alpha": [(i + 1) / 1001 for i in range(1001)],
                    "agent.gamma": [i / 1001 for i in range(1001)],
                }
            }
        },
        "1002001 settings",
    ),
    ({"sweep": {"gird": {"agent.alpha": [0.1]}}}, "did you mean 'grid'"),
    ({"sweep": {"grid": {"experiment.episodes": [5, 10]}}}, "sweep over experiment.episodes"),
    ({"sweep": {"grid": {"experiment.seed": [0, 1]}}}, "sweep over experiment.seed"),
    (
        {"sweep": {"grid": {"reward.n": [2.0, 30.0]}}, **PAPER_SCALE},
        "sweep setting 1 (reward.n=30.0): Q values could reach",
    ),
    (
        {"sweep": {"settings": [{"robot.name": "scara"}]}, "actions": {"step": [0.1, 0.1, 0.1]}},
        "sweep setting 0 (robot.name='scara'): actions.step has 3 entries; the robot has 4 joints",
    ),
    (
        {
            "sweep": {"grid": {"env.goal_r_low": [10.0, 50.0]}},
            "robot": {"name": "scara"},
            "env": {"goal": "annulus", "goal_r_high": 40.0},
        },
        "sweep setting 1 (env.goal_r_low=50.0): env.goal_r_low",
    ),
    (
        {"sweep": {"grid": {"env.max_steps": [10**4, 10**5]}}, "experiment": {"restarts": 10**5, "episodes": 100}},
        "the sweep asks for more than 1e+12 environment steps",
    ),
]


@pytest.mark.parametrize("raw, needle", BAD, ids=[f"{i}-{n[:30]}" for i, (_, n) in enumerate(BAD)])
def test_every_mistake_is_one_line_naming_source_and_key(raw, needle):
    with pytest.raises(C.ConfigError) as err:
        C.validate(raw, "my.toml")
    msg = str(err.value)
    assert needle in msg, msg
    assert msg.startswith("my.toml: ") and "\n" not in msg and len(msg) < 400


def test_tiny_large_n_and_saturating_rewards_are_accepted_where_q_cannot_overflow():
    # eq. (5)'s d^30 saturates at 2**115 (rewards.safe_power) for d > 14; that
    # is finite, and a short run cannot accumulate it past float32.
    cfg = C.validate({"reward": {"n": 30.0}, "experiment": {"episodes": 3}, "env": {"max_steps": 20}})
    assert numerics.max_abs_reward(cfg) == pytest.approx(2.0**115)
    assert 2 * numerics.q_value_bound(cfg) + numerics.max_abs_reward(cfg) < F32_MAX / 2
    # With gamma < 1, Q is bounded by R / (1 - gamma) however long the run.
    C.validate({"reward": {"n": 30.0}, "agent": {"gamma": 0.9}, **PAPER_SCALE})


def test_bounds_cover_the_shipped_configs():
    for path in sorted((Path(__file__).resolve().parents[2] / "configs").glob("*.toml")):
        cfg = C.load(path)
        assert numerics.max_distance(cfg) < 100 and numerics.q_value_bound(cfg) < 1e13


def test_q_value_bound_formula():
    base = {
        "reward": {"kind": "discrete", "goal_value": 1.0, "step_value": -2.0, "fail_value": 0.0},
        "experiment": {"episodes": 10},
        "env": {"max_steps": 50},
        "agent": {"alpha": 0.5, "q_init": 3.0},
    }
    cfg = C.validate(base)
    assert numerics.max_abs_reward(cfg) == 2.0
    assert numerics.q_value_bound(cfg) == 3.0 + 0.5 * 2.0 * 500  # gamma = 1: grows with every update
    base["agent"]["gamma"] = 0.5
    assert numerics.q_value_bound(C.validate(base)) == 4.0  # R / (1 - gamma) = 4 < 503


def test_too_large_centralized_table_is_refused_before_any_allocation():
    over = {
        "robot.name": "planar_chain",
        "robot.n_links": 12,
        "agent.architecture": "centralized",
        "observation.joint_bins": 0,
    }
    tracemalloc.start()
    try:
        with pytest.raises(C.ConfigError) as err:
            tiny(over)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    msg = str(err.value)
    assert "agent.architecture = 'centralized'" in msg and "244,140,625 actions" in msg
    assert f"{27 * 5**12 * 4:.4g} bytes" in msg and "GiB per run" in msg
    assert 'or agent.architecture = "per_joint": 1,620 entries' in msg
    assert peak < 16 * 2**20  # nothing near the table's 26 GB was allocated
    # The same chain per joint is small and accepted.
    assert C.table_entries(tiny({**over, "agent.architecture": "per_joint"})) == 12 * 27 * 5


def test_table_sizes_ask_the_architecture_and_the_learner():
    assert sizes.table_shape(tiny()) == (3, 27 * 4, 5)
    assert sizes.table_shape(tiny({"agent.architecture": "centralized"})) == (1, 27 * 4**3, 125)
    assert C.table_bytes(tiny()) == 4 * 3 * 108 * 5
    assert C.table_bytes(tiny({"agent.learner": "lenient"})) == 2 * 4 * 3 * 108 * 5  # + temperatures


def test_the_numerics_bound_uses_the_learners_rates():
    base = {
        "reward.kind": "discrete",
        "reward.step_value": -2.0,
        "experiment.episodes": 10,
        "env.max_steps": 50,
        "agent.alpha": 0.1,
        "agent.alpha_neg": 0.5,
        "agent.q_init": 0.0,
    }
    # sarsa's rate is alpha: 0.1 * 2 * 500 = 100; hysteretic's includes alpha_neg: 0.5 * 2 * 500 = 500.
    assert numerics.q_value_bound(tiny(base)) == pytest.approx(100.0)
    assert numerics.q_value_bound(tiny({**base, "agent.learner": "hysteretic"})) == pytest.approx(500.0)


def test_the_elbow_joint_is_checked_only_where_a_reward_reads_it():
    one = tiny({"robot.name": "planar_chain", "robot.n_links": 1})  # default elbow_joint 1, unused
    assert C.env_spec(one).elbow_joint == 0
    with pytest.raises(C.ConfigError, match="reward.elbow_joint is 1; allowed: 0 to 0"):
        tiny({"robot.name": "planar_chain", "robot.n_links": 1, "reward.kind": "authors"})
