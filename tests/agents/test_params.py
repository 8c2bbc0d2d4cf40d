"""AgentParams and the [agent] keys come from the declarations: the keys
every learner reads, then each learner's own, each a float32 field of its
name; two learners may share a key only if they declare it alike."""

import dataclasses

import numpy as np
import pytest
from builders import tiny

from dmarl_jax import config as C
from dmarl_jax.agents import learners, params
from dmarl_jax.core.registry import Param, merged


def test_the_fields_are_the_common_keys_then_each_learners_own():
    own = [p.key for v in learners.values() for p in v.params]
    expected = [p.key for p in params.COMMON] + list(dict.fromkeys(own))
    assert list(params.AgentParams._fields) == expected == list(params.PARAMS)
    # The hysteretic learners share one declaration of alpha_neg; lenient declares three keys.
    assert learners.get("hysteretic").params == learners.get("hysteretic_q").params
    assert {p.key for p in learners.get("lenient").params} == {"lenient_k", "lenient_decay", "lenient_t0"}
    assert learners.get("sarsa").params == ()


def test_the_schema_and_the_build_derive_from_the_declarations():
    for key, p in params.PARAMS.items():
        field = C.SCHEMA["agent"][key]
        assert (field.kind, field.default, field.doc, field.static) == ("float", p.default, p.doc, False)
    # Each field gets its key's float32 value.
    cfg = tiny({"agent.alpha_neg": 0.125, "agent.lenient_t0": 0.75, "agent.q_init": -2.5})
    agent = C.params(cfg).agent
    for key in params.PARAMS:
        assert np.asarray(getattr(agent, key)).tobytes() == np.float32(cfg["agent"][key]).tobytes(), key
    assert (float(agent.alpha_neg), float(agent.lenient_t0), float(agent.q_init)) == (0.125, 0.75, -2.5)


def test_declared_bounds_are_checked():
    with pytest.raises(C.ConfigError, match=r"agent.alpha_neg: 0.0 is out of range; allowed: \(0, 1\]"):
        tiny({"agent.alpha_neg": 0.0})
    with pytest.raises(C.ConfigError, match=r"agent.lenient_decay: 1.5 is out of range; allowed: \[0, 1\]"):
        tiny({"agent.lenient_decay": 1.5})


def test_a_key_declared_two_ways_is_refused():
    a = Param("rate", 0.1, "a rate", low=0, high=1)
    assert list(merged([("x", (a,)), ("y", (a,))])) == ["rate"]
    with pytest.raises(AssertionError, match="y declares 'rate' unlike x"):
        merged([("x", (a,)), ("y", (dataclasses.replace(a, default=0.2),))])
