"""Config files and changes: the shipped configs load and round-trip,
files that cannot be read are refused in one line (listing the shipped
names where no file is found), ``--set`` values are checked with every
setting."""

import tomllib
from pathlib import Path

import pytest

from dmarl_jax import config as C

CONFIGS = sorted((Path(__file__).resolve().parents[2] / "configs").glob("*.toml"))


def test_configs_folder_is_the_shipped_one():
    names = {p.name for p in CONFIGS}
    assert {"paper_planar.toml", "paper_scara.toml", "smoke.toml"} <= names
    # configs/ at the top of the checkout is the package's folder, found by name.
    assert sorted(p.stem for p in CONFIGS) == C.shipped()
    assert CONFIGS[0].parent.resolve() == C.shipped_folder().resolve()


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.name)
def test_shipped_configs_validate_and_round_trip(path):
    cfg = C.load(path)
    again = C.validate(tomllib.loads(C.dumps(cfg)))
    assert again == cfg
    for _, c in zip(range(3), [cfg]):
        C.train_spec(c)
        C.params(c)


def test_missing_and_invalid_files(tmp_path):
    with pytest.raises(
        C.ConfigError, match="no such config file; allowed: a TOML file or a shipped config's name: "
    ) as err:
        C.load(tmp_path / "nope.toml")
    assert str(err.value).endswith(", ".join(C.shipped())) and "\n" not in str(err.value)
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


def test_set_value_checks_keys_values_and_every_setting():
    cfg = C.validate(tomllib.loads(C.shipped_path("smoke.toml").read_text()))
    with pytest.raises(
        C.ConfigError, match=r"^--set agent\.alpah: unknown key agent\.alpah \(did you mean 'alpha'\?\)"
    ):
        C.set_value(cfg, "agent.alpah", 0.1, source="--set agent.alpah")
    with pytest.raises(C.ConfigError, match="unknown section"):
        C.set_value(cfg, "agnet.alpha", 0.1)
    with pytest.raises(C.ConfigError, match="expected a finite number"):
        C.set_value(cfg, "agent.q_init", C.parse_value("nan"))
    with pytest.raises(C.ConfigError, match="expected an integer"):
        C.set_value(cfg, "env.max_steps", C.parse_value("1e3"))
    # A key the sweep does not vary changes every setting: each is checked.
    short = C.validate(
        {"experiment": {"episodes": 5}, "env": {"max_steps": 20}, "sweep": {"grid": {"reward.n": [1.0, 30.0]}}}
    )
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
    with pytest.raises(C.ConfigError, match=r"no such config file \(it exists, but not as a file\)$"):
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


def test_sets_are_applied_together_then_checked_once_in_any_order():
    cfg = C.load("smoke")  # annulus goals up to 23.375 from the base, tolerance 2
    shorter = [("robot.lengths", [5.0, 5.0, 5.0]), ("env.goal_r_high", 16.0)]  # reach 15
    a, b = C.apply_sets(cfg, shorter), C.apply_sets(cfg, shorter[::-1])
    assert a == b and a["robot"]["lengths"] == [5.0, 5.0, 5.0] and a["env"]["goal_r_high"] == 16.0
    assert a["sweep"] == cfg["sweep"] and cfg["robot"]["lengths"] is None  # the original is untouched
    # Either alone leaves a config the checks refuse, named by the --set that made it.
    with pytest.raises(C.ConfigError, match=r"^--set robot\.lengths: annulus goals out of reach") as err:
        C.apply_sets(cfg, shorter[:1])
    assert "allowed: env.goal_r_high <= 17" in str(err.value)
    # A combination the checks refuse names every key set.
    with pytest.raises(C.ConfigError, match=r"^--set robot\.lengths, env\.goal_r_high: annulus goals out of reach"):
        C.apply_sets(cfg, [shorter[0], ("env.goal_r_high", 18.0)])
    # A bad value is named on its own, before the whole is checked.
    with pytest.raises(C.ConfigError, match=r"^--set env\.tolerance: env\.tolerance: 0\.0 is out of range"):
        C.apply_sets(cfg, [shorter[0], ("env.tolerance", 0.0), shorter[1]])
    # The last of a key given twice wins; a key of the resulting sweep is refused whatever the order.
    assert C.apply_sets(cfg, [("env.tolerance", 1.0), ("env.tolerance", 3.0)])["env"]["tolerance"] == 3.0
    grid = ("sweep.grid", {"env.tolerance": [1.0, 3.0]})
    for sets in ([grid, ("env.tolerance", 2.5)], [("env.tolerance", 2.5), grid]):
        with pytest.raises(C.ConfigError, match=r"^--set env\.tolerance: smoke's sweep varies env\.tolerance"):
            C.apply_sets(cfg, sets)
    assert C.apply_sets(cfg, [("agent.alpha", 0.2), grid])["sweep"]["grid"] == {"env.tolerance": [1.0, 3.0]}


def test_an_integer_too_long_to_read_is_one_line_naming_its_key(tmp_path):
    digits = "1" * 5000  # past Python's int-string limit (4300 digits)
    path = tmp_path / "long.toml"
    path.write_text(f'[experiment]\nname = "x{digits}"\nseed = {digits}\n')
    with pytest.raises(C.ConfigError) as err:
        C.load(path)
    msg = str(err.value)
    assert msg == (
        f"{path}: experiment.seed: an integer of more than 4,300 digits, too long to read; allowed: [0, 2147483647]"
    )
    # In a table of a [sweep], or an array over several lines, the key is found all the same.
    path.write_text(f'[sweep]\ngrid = {{ "agent.q_init" = [\n  0,\n  {digits},\n] }}\n')
    with pytest.raises(C.ConfigError, match=r"long\.toml: sweep\.grid\.agent\.q_init: an integer of more than"):
        C.load(path)
    # --set: the key and its range.
    with pytest.raises(C.ConfigError) as err:
        C.parse_sets([f"env.max_steps={digits}"])
    assert str(err.value) == (
        "--set env.max_steps: an integer of more than 4,300 digits, too long to read; allowed: [1, 10000000]"
    )
    # One that Python reads (hexadecimal) is shown by its size.
    with pytest.raises(C.ConfigError, match=r"^--set env\.max_steps: env\.max_steps: an integer of about 6,021 digits"):
        C.apply_sets(C.validate({}), C.parse_sets(["env.max_steps=0x" + "f" * 5000]))
