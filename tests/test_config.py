"""Config schema: the shipped configs load, bad input is refused with a
one-line message that names the key, dumps round-trips."""

import math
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


# -- issue 7: everything a user can mistype is refused in one line --------------------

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
    ({"env": {"goal_r_low": 30.0, "goal_r_high": 20.0}}, "env.goal_r_low (30.0) exceeds env.goal_r_high"),
    ({"env": {"goal_phi_low": 1.0, "goal_phi_high": 0.0}}, "env.goal_phi_low (1.0) exceeds"),
    ({"env": {"goal_q_low": [1.0, 0.0, 0.0], "goal_q_high": [0.0, 0.0, 0.0]}}, "env.goal_q_low"),
    ({"env": {"goal_q_low": [0.0, 0.0]}}, "env.goal_q_low has 2 entries; the robot has 3 joints"),
    ({"robot": {"lengths": [1.0, -1.0, 1.0]}}, "robot.lengths must be positive"),
    ({"robot": {"name": "scara", "lengths": [1.0, 1.0]}}, "robot.lengths applies to planar robots only"),
    ({"reward": {"elbow_joint": 3}}, "reward.elbow_joint is 3; allowed: 0 to 2"),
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
    ({"experiment": {"restarts": 10**6, "episodes": 10**4}, "env": {"max_steps": 1000}},
     "1e+13 environment steps; allowed: at most 1e+12"),
    ({"robot": {"name": "planar_chain", "n_links": 64}, "observation": {"joint_bins": 4096},
      "actions": {"increments": [float(i) for i in range(40)]}}, "[64, 110592, 40]"),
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
    ({"sweep": {"grid": {"agent.alpha": [(i + 1) / 1001 for i in range(1001)],
                         "agent.gamma": [i / 1001 for i in range(1001)]}}}, "1002001 settings"),
    ({"sweep": {"gird": {"agent.alpha": [0.1]}}}, "did you mean 'grid'"),
    ({"sweep": {"grid": {"experiment.episodes": [5, 10]}}}, "sweep over experiment.episodes"),
    ({"sweep": {"grid": {"experiment.seed": [0, 1]}}}, "sweep over experiment.seed"),
    ({"sweep": {"grid": {"reward.n": [2.0, 30.0]}}, **PAPER_SCALE},
     "sweep setting 1 (reward.n=30.0): Q values could reach"),
    ({"sweep": {"settings": [{"robot.name": "scara"}]}, "actions": {"step": [0.1, 0.1, 0.1]}},
     "sweep setting 0 (robot.name='scara'): actions.step has 3 entries; the robot has 4 joints"),
    ({"sweep": {"grid": {"env.goal_r_low": [10.0, 50.0]}}, "env": {"goal": "annulus", "goal_r_high": 40.0}},
     "sweep setting 1"),
    ({"sweep": {"grid": {"env.max_steps": [10**4, 10**5]}}, "experiment": {"restarts": 10**5, "episodes": 100}},
     "the sweep asks for more than 1e+12 environment steps"),
]


@pytest.mark.parametrize("raw, needle", BAD, ids=[f"{i}-{n[:30]}" for i, (_, n) in enumerate(BAD)])
def test_every_mistake_is_one_line_naming_source_and_key(raw, needle):
    with pytest.raises(C.ConfigError) as err:
        C.validate(raw, "my.toml")
    msg = str(err.value)
    assert needle in msg, msg
    assert msg.startswith("my.toml: ") and "\n" not in msg and len(msg) < 400


def test_top_level_must_be_a_table():
    for raw in ([1, 2], "agent", None, 3):
        with pytest.raises(C.ConfigError, match="a config must be a table of sections"):
            C.validate(raw, "x.toml")


def test_huge_values_are_shortened_in_messages():
    with pytest.raises(C.ConfigError) as err:
        C.validate({"agent": {"q_init": 10**400}}, "x.toml")
    assert len(str(err.value)) < 200 and "..." in str(err.value)


def test_unquoted_dotted_grid_keys_mean_the_quoted_ones():
    quoted = C.validate(tomllib.loads('[sweep]\ngrid = { "agent.alpha" = [0.1, 0.2] }\n'))
    bare = C.validate(tomllib.loads('[sweep]\ngrid = { agent.alpha = [0.1, 0.2] }\n'))
    assert bare == quoted and grid.expand(bare) == [{"agent.alpha": 0.1}, {"agent.alpha": 0.2}]
    sets = C.validate(tomllib.loads('[sweep]\nsettings = [{ agent.alpha = 0.1 }, { reward.n = 1.0 }]\n'))
    assert grid.expand(sets) == [{"agent.alpha": 0.1}, {"reward.n": 1.0}]


def test_tiny_large_n_and_saturating_rewards_are_accepted_where_q_cannot_overflow():
    # eq. (5)'s d^30 saturates at 2**115 (rewards.safe_power) for d > 14; that
    # is finite, and a short run cannot accumulate it past float32.
    cfg = C.validate({"reward": {"n": 30.0}, "experiment": {"episodes": 3}, "env": {"max_steps": 20}})
    assert C.max_abs_reward(cfg) == pytest.approx(2.0**115)
    assert 2 * C.q_value_bound(cfg) + C.max_abs_reward(cfg) < C.F32_MAX / 2
    # With gamma < 1, Q is bounded by R / (1 - gamma) however long the run.
    C.validate({"reward": {"n": 30.0}, "agent": {"gamma": 0.9}, **PAPER_SCALE})


def test_bounds_cover_the_shipped_configs():
    for path in CONFIGS:
        cfg = C.load(path)
        assert C.max_distance(cfg) < 100 and C.q_value_bound(cfg) < 1e13


def test_q_value_bound_formula():
    base = {"reward": {"kind": "discrete", "goal_value": 1.0, "step_value": -2.0, "fail_value": 0.0},
            "experiment": {"episodes": 10}, "env": {"max_steps": 50},
            "agent": {"alpha": 0.5, "q_init": 3.0}}
    cfg = C.validate(base)
    assert C.max_abs_reward(cfg) == 2.0
    assert C.q_value_bound(cfg) == 3.0 + 0.5 * 2.0 * 500  # gamma = 1: grows with every update
    base["agent"]["gamma"] = 0.5
    assert C.q_value_bound(C.validate(base)) == 4.0  # R / (1 - gamma) = 4 < 503


def test_set_value_checks_keys_values_and_every_setting():
    cfg = C.validate(tomllib.loads(builtin("smoke.toml").read_text()))
    with pytest.raises(C.ConfigError, match=r"^--set agent\.alpah: unknown key agent\.alpah \(did you mean 'alpha'\?\)"):
        C.set_value(cfg, "agent.alpah", 0.1, source="--set agent.alpah")
    with pytest.raises(C.ConfigError, match="unknown section"):
        C.set_value(cfg, "agnet.alpha", 0.1)
    with pytest.raises(C.ConfigError, match="expected a finite number"):
        C.set_value(cfg, "agent.q_init", C.parse_value("nan"))
    with pytest.raises(C.ConfigError, match="expected an integer"):
        C.set_value(cfg, "env.max_steps", C.parse_value("1e3"))
    # A key the sweep does not vary changes every setting: each is checked.
    short = C.validate({"experiment": {"episodes": 5}, "env": {"max_steps": 20},
                        "sweep": {"grid": {"reward.n": [1.0, 30.0]}}})
    with pytest.raises(C.ConfigError, match=r"sweep setting 1 \(reward.n=30.0\): Q values could reach"):
        C.set_value(short, "env.max_steps", 4000)
    # Setting a swept key leaves the (already checked) settings as they are.
    assert C.set_value(cfg, "agent.alpha", 0.9)["sweep"] == cfg["sweep"]


def test_with_overrides_applies_all_keys_before_validating():
    cfg = C.validate({"actions": {"step": [0.1, 0.1, 0.1]}})
    out = C.with_overrides(cfg, {"robot.name": "scara", "actions.step": [0.1, 0.1, 0.1, 0.2]})
    assert out["robot"]["name"] == "scara" and out["actions"]["step"][-1] == 0.2
    with pytest.raises(C.ConfigError, match="actions.step has 3 entries"):
        C.with_overrides(cfg, {"robot.name": "scara"})


def test_unreadable_and_non_utf8_files(tmp_path):
    with pytest.raises(C.ConfigError, match="no such config file"):
        C.load(tmp_path)  # a folder
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe[agent]\n")
    with pytest.raises(C.ConfigError, match=r"bin\.toml: not valid TOML"):
        C.load(binary)
    nan = tmp_path / "nan.toml"
    nan.write_text("[agent]\nalpha = nan\n")
    with pytest.raises(C.ConfigError, match=r"nan\.toml: agent\.alpha: expected a finite number"):
        C.load(nan)
    multi = tmp_path / "multi.toml"
    multi.write_text('[agent]\nalpha = """\n0.3\n"""\n')
    with pytest.raises(C.ConfigError) as err:
        C.load(multi)
    assert "\n" not in str(err.value)


def builtin(name):
    from dmarl_jax.sweep import builtin_config_path  # noqa: PLC0415
    return builtin_config_path(name)


CLI_BAD = [
    ("[agent]\nalpah = 0.3\n", (), "did you mean 'alpha'"),
    ("[agent\nalpha = ", (), "not valid TOML"),
    ("[agent]\nalpha = inf\n", (), "agent.alpha: expected a finite number"),
    ("[sweep]\ngrid = {}\n", (), "sweep.grid must be a non-empty table"),
    ("[reward]\nn = 30.0\n", (), "Q values could reach"),
    ("", ("--set", "agent.alpah=0.3"), "--set agent.alpah: unknown key agent.alpah (did you mean 'alpha'?)"),
    ("", ("--set", "agent.alpha"), "expected KEY=VALUE"),
    ("", ("--set", "reward.kind=sparse"), "allowed: continuous | discrete | authors"),
    ("", ("--set", "experiment.seed=-3"), "experiment.seed: -3 is out of range"),
    ("", ("--set", "env.max_steps=[1, 2]"), "env.max_steps: expected an integer (one value"),
]


@pytest.mark.parametrize("text, extra, needle", CLI_BAD, ids=[n[:30] for _, _, n in CLI_BAD])
def test_cli_main_refuses_with_one_line_and_writes_nothing(tmp_path, capsys, text, extra, needle):
    from dmarl_jax import sweep  # noqa: PLC0415
    path = tmp_path / "user.toml"
    path.write_text(text)
    out = tmp_path / "results"
    assert sweep.main(["--config", str(path), "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and needle in err[0], err
    assert not out.exists()


def test_cli_missing_file_in_a_real_process(tmp_path):
    # One real process: the exit status, and no traceback on stderr.
    import subprocess  # noqa: PLC0415
    import sys  # noqa: PLC0415
    out = tmp_path / "results"
    p = subprocess.run([sys.executable, "-m", "dmarl_jax.sweep", "--config", str(tmp_path / "nope.toml"),
                        "--out", str(out)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert p.stderr.strip() == f"error: {tmp_path / 'nope.toml'}: no such config file"
    assert not out.exists()
