"""Values nested too deep (a --set value or a TOML file with an array
10,000 levels deep) are refused in one line naming the key, before
anything recurses into them; the deepest values the schema uses pass."""

import tomllib

import pytest

from dmarl_jax import config as C
from dmarl_jax.config import files
from dmarl_jax.config.values import MAX_NESTING

DEEP = 10_000
ALLOWED = f"allowed: at most {MAX_NESTING} levels of nesting"


def nested(depth: int, inner: str = "0.1") -> str:
    return "[" * depth + inner + "]" * depth


def assert_one_line(err, start: str):
    msg = str(err.value)
    assert msg.startswith(start), msg
    assert ALLOWED in msg and "\n" not in msg and len(msg) < 300


def test_a_deep_set_value_is_refused_naming_the_key():
    with pytest.raises(C.ConfigError) as err:
        C.parse_sets([f"agent.alpha={nested(DEEP)}"])
    assert_one_line(err, "--set agent.alpha: ")
    with pytest.raises(C.ConfigError) as err:
        C.parse_sets(['sweep.grid={"agent.alpha" = ' + nested(DEEP) + "}"])
    assert_one_line(err, "--set sweep.grid: ")
    # One level past the limit is refused the same way; the limit itself parses.
    with pytest.raises(C.ConfigError):
        C.parse_value(nested(MAX_NESTING + 1))
    assert C.parse_value(nested(MAX_NESTING)) == [[[[0.1]]]]


@pytest.mark.parametrize(
    "text, key",
    [
        (f"[agent]\nalpha = {nested(DEEP)}\n", "agent.alpha"),
        (f"agent.alpha = {nested(DEEP)}\n", "agent.alpha"),
        ('[sweep]\ngrid = { "agent.alpha" = ' + nested(DEEP) + " }\n", "sweep.grid"),
        ("[sweep]\nsettings = " + "[{ a = " * DEEP + "1" + "}]" * DEEP + "\n", "sweep.settings"),
        (f"[env]\ntolerance = 1.0\n[robot]\n# [[[[[[ a comment\nlengths = [\n  {nested(DEEP)}\n]\n", "robot.lengths"),
    ],
)
def test_a_deep_toml_file_is_refused_naming_the_key(tmp_path, text, key):
    path = tmp_path / "deep.toml"
    path.write_text(text)
    with pytest.raises(C.ConfigError) as err:
        C.load(path)
    assert_one_line(err, f"{path}: {key}: ")


def test_deep_python_values_are_refused_without_recursion():
    deep = 0.1
    for _ in range(DEEP):
        deep = [deep]
    with pytest.raises(C.ConfigError) as err:
        C.validate({"agent": {"alpha": deep}}, "api")
    assert_one_line(err, "api: agent.alpha: ")
    with pytest.raises(C.ConfigError) as err:
        C.validate({"sweep": {"grid": {"actions.step": deep}}}, "api")
    assert_one_line(err, "api: sweep.grid: ")
    with pytest.raises(C.ConfigError) as err:
        C.set_value(C.validate({}), "robot.lengths", deep, source="--set robot.lengths")
    assert_one_line(err, "--set robot.lengths: ")
    # Dotted keys nest tables: a key of 10,000 parts in [sweep] is refused too.
    table: dict = {"alpha": [0.1]}
    for _ in range(DEEP):
        table = {"a": table}
    with pytest.raises(C.ConfigError) as err:
        C.validate({"sweep": {"grid": table}}, "api")
    assert_one_line(err, "api: sweep.grid: ")


def test_the_deepest_values_of_the_schema_pass():
    # Per-joint lists in a grid under an unquoted dotted key: four levels
    # once TOML has read it ({actions: {step: [[...], ...]}}).
    text = "[sweep]\ngrid = { actions.step = [[0.1, 0.1, 0.1], [0.2, 0.2, 0.2]] }\n"
    assert files.too_deep_key(text) is None
    cfg = C.validate(tomllib.loads(text))
    assert cfg["sweep"]["grid"]["actions.step"] == [[0.1, 0.1, 0.1], [0.2, 0.2, 0.2]]
    sets = C.validate(tomllib.loads("[sweep]\nsettings = [{ actions.step = [0.1, 0.1, 0.2] }]\n"))
    assert sets["sweep"]["settings"] == [{"actions.step": [0.1, 0.1, 0.2]}]
    assert C.parse_sets(['sweep.settings=[{ "actions.step" = [0.1, 0.1, 0.2] }]'])[0][1] == [
        {"actions.step": [0.1, 0.1, 0.2]}
    ]


@pytest.mark.parametrize(
    "text",
    [
        '[robot]\njoint_types = "[[[[[[[[["\n',
        "[robot]\njoint_types = '[[[[[[[[['\n",
        '[experiment]\nname = """[[[[[[\n[[[[[[ \\""" ]]"""\n',
        "[experiment]\nname = '''[[[[[[\n[[[[[['''\n",
        "[agent]  # [[[[[[[\nalpha = 0.3  # [[[[[[[[[\n",
        "[[x]]\n[[x.y]]\n[a.b.c.d.e.f]\n",
        '[agent]\n"alpha" = [[[[0.1]]]]\n',
    ],
)
def test_brackets_in_strings_comments_and_headers_are_not_nesting(text):
    assert files.too_deep_key(text) is None
    tomllib.loads(text)  # the scan's examples are TOML


def test_the_scan_finds_the_value_after_strings_and_headers():
    text = '[robot]\njoint_types = "[[[[[["\n[agent]\nalpha = ' + nested(MAX_NESTING + 1) + "\n"
    assert files.too_deep_key(text) == "agent.alpha"
    assert files.too_deep_key("x = [\n" + nested(MAX_NESTING) + "\n]\n") == "x"
