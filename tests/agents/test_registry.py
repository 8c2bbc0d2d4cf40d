"""Learners and architectures are found by module name, and each module's
value carries its own name."""

import pytest

from dmarl_jax.agents import architectures, learners
from dmarl_jax.agents.base import Architecture, Learner


def test_every_learner_module_holds_its_learner():
    assert learners.NAMES == ("expected_sarsa", "hysteretic", "hysteretic_q", "lenient", "q_learning", "sarsa")
    for name in learners.NAMES:
        value = learners.get(name)
        assert isinstance(value, Learner) and value.name == name
        assert value.uniforms in (0, 1) and set(value.rate_keys) >= {"alpha"}


def test_every_architecture_module_holds_its_architecture():
    assert architectures.NAMES == ("centralized", "per_joint")
    for name in architectures.NAMES:
        value = architectures.get(name)
        assert isinstance(value, Architecture) and value.name == name


def test_unknown_names_are_refused_with_the_list():
    with pytest.raises(ValueError, match=r"learner must be one of \('expected_sarsa'"):
        learners.get("td_lambda")
    with pytest.raises(ValueError, match="architecture must be one of"):
        architectures.get("hierarchical")
