"""The convergence definitions are one list: the config's choices and the
report's definitions are the same records."""

import numpy as np
import pytest

from dmarl_jax import config as C
from dmarl_jax.core import convergence
from dmarl_jax.report import metrics


def test_one_list_read_by_the_schema_and_the_report():
    field = C.SCHEMA["metrics"]["definition"]
    assert field.choices == tuple(convergence.DEFINITIONS) and field.default == convergence.DEFAULT_DEFINITION
    assert metrics.DEFINITIONS is convergence.DEFINITIONS
    assert next(iter(convergence.DEFINITIONS)) == convergence.DEFAULT_DEFINITION
    for name, d in convergence.DEFINITIONS.items():
        assert d.name == name and callable(d.fn) and d.text


def test_every_definition_answers_a_clear_run():
    # Fails the first 4 episodes, then succeeds in 16 of 16 with steps 10 (from 100).
    success = np.array([False] * 4 + [True] * 16)
    steps = np.array([100] * 4 + [10] * 16)
    got = {n: int(metrics.episodes_to_convergence(success, steps, n)) for n in convergence.DEFINITIONS}
    assert got == {n: 4 for n in convergence.DEFINITIONS}


def test_an_unknown_definition_is_refused_with_the_list():
    with pytest.raises(C.ConfigError, match="allowed: " + " [|] ".join(convergence.DEFINITIONS)):
        C.validate({"metrics": {"definition": "median"}})
