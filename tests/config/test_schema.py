"""The schema: each key's type, range and choices, coerced in one line per
mistake; choices of learners and architectures come from their
registries."""

import math

import pytest

from dmarl_jax import config as C
from dmarl_jax.agents import architectures, learners
from dmarl_jax.config import schema, values


def test_choices_are_the_registries_names():
    assert schema.SCHEMA["agent"]["learner"].choices == learners.NAMES
    assert schema.SCHEMA["agent"]["architecture"].choices == architectures.NAMES
    assert schema.SCHEMA["agent"]["tie_break"].choices == ("random", "first")
    assert schema.SCHEMA["agent"]["tie_break"].static and schema.SCHEMA["agent"]["bootstrap_terminal"].static


def test_defaults_are_complete_and_fresh():
    a, b = schema.defaults(), schema.defaults()
    assert set(a) == set(schema.SCHEMA) and a == b
    a["actions"]["increments"].append(9.0)
    assert b["actions"]["increments"] == [-2.0, -1.0, 0.0, 1.0, 2.0]


def test_coerce_one_line_per_mistake():
    f = schema.field_of("agent.alpha")
    assert values.coerce(f, 1, "x") == 1.0
    for value, needle in [
        (True, "expected a number"),
        (math.nan, "finite"),
        (2.0, "allowed: (0, 1]"),
        ([0.1], "one value"),
    ]:
        with pytest.raises(C.ConfigError, match="^x: ") as err:
            values.coerce(f, value, "x")
        assert needle in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(C.ConfigError, match="did you mean 'sarsa'"):
        values.coerce(schema.field_of("agent.learner"), "sarssa", "x")
    with pytest.raises(C.ConfigError, match="must be written section.key"):
        schema.field_of("alpha")


def test_top_level_must_be_a_table():
    for raw in ([1, 2], "agent", None, 3):
        with pytest.raises(C.ConfigError, match="a config must be a table of sections"):
            C.validate(raw, "x.toml")


def test_huge_values_are_shortened_in_messages():
    with pytest.raises(C.ConfigError) as err:
        C.validate({"agent": {"q_init": 10**400}}, "x.toml")
    assert len(str(err.value)) < 200 and "..." in str(err.value)
