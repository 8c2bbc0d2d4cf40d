"""Learners and architectures are found by module name, and each module's
value carries its own name."""

from pathlib import Path

import pytest

from dmarl_jax.agents import architectures, learners
from dmarl_jax.agents.base import Architecture, Learner
from dmarl_jax.core.registry import Param


def modules(package) -> tuple:
    """The value modules of a package's folder, by file name."""
    return tuple(sorted(p.stem for p in Path(package.__file__).parent.glob("*.py") if not p.stem.startswith("_")))


def test_every_learner_module_holds_its_learner():
    assert learners.NAMES == modules(learners) and "sarsa" in learners.NAMES
    assert learners.values() == tuple(learners.get(n) for n in learners.NAMES)
    for name in learners.NAMES:
        value = learners.get(name)
        assert isinstance(value, Learner) and value.name == name
        assert value.uniforms in (0, 1) and set(value.rate_keys) >= {"alpha"}
        assert all(isinstance(p, Param) and not p.static for p in value.params)


def test_every_architecture_module_holds_its_architecture():
    assert architectures.NAMES == modules(architectures) and "per_joint" in architectures.NAMES
    for name in architectures.NAMES:
        value = architectures.get(name)
        assert isinstance(value, Architecture) and value.name == name


def test_unknown_names_are_refused_with_the_list():
    with pytest.raises(ValueError, match=r"learner must be one of \('expected_sarsa'"):
        learners.get("td_lambda")
    with pytest.raises(ValueError, match="architecture must be one of"):
        architectures.get("hierarchical")
