"""Every number-valued key refuses NaN and infinities, whichever way the
value comes: a config dict, a TOML file, --set, a sweep grid."""

import math

import pytest

from dmarl_jax import config as C
from dmarl_jax.config.schema import SCHEMA

#: The kinds whose values are floats (a list of them for the per-joint kinds).
FLOAT_KINDS = {"float": False, "floats": True, "floats_or_none": True, "float_or_home": False}
KEYS = [
    (f"{s}.{k}", FLOAT_KINDS[f.kind])
    for s, fields in SCHEMA.items()
    for k, f in fields.items()
    if f.kind in FLOAT_KINDS
]
BAD = [(math.nan, "nan"), (math.inf, "inf"), (-math.inf, "-inf")]
FINITE = "expected a finite number"


def test_the_table_covers_every_number_kind():
    kinds = {f.kind for fields in SCHEMA.values() for f in fields.values()}
    assert kinds - set(FLOAT_KINDS) == {"int", "ints", "bool", "str"}  # integers cannot be NaN
    names = {k for k, _ in KEYS}
    assert {"agent.alpha", "agent.gamma", "reward.n", "env.goal_z", "robot.lengths", "actions.step"} <= names


@pytest.mark.parametrize("dotted, per_joint", KEYS, ids=[k for k, _ in KEYS])
@pytest.mark.parametrize("value, text", BAD, ids=[t for _, t in BAD])
def test_non_finite_values_are_refused_everywhere(tmp_path, dotted, per_joint, value, text):
    section, key = dotted.split(".")
    where = f"{section}.{key}: {FINITE}"
    forms = [(value, text)] + ([([1.0, value, 1.0], f"[1.0, {text}, 1.0]")] if per_joint else [])
    for v, toml in forms:
        with pytest.raises(C.ConfigError, match=f"^api: {where}"):
            C.validate({section: {key: v}}, "api")
        path = tmp_path / "bad.toml"
        path.write_text(f"[{section}]\n{key} = {toml}\n")
        with pytest.raises(C.ConfigError, match=f"^{path}: {where}"):
            C.load(path)
        with pytest.raises(C.ConfigError, match=f"^--set {dotted}: {where}"):
            C.apply_sets(C.validate({}), C.parse_sets([f"{dotted}={toml}"]))
        with pytest.raises(C.ConfigError, match=f"^api: sweep.grid.{dotted}: {FINITE}"):
            C.validate({"sweep": {"grid": {dotted: [v]}}}, "api")
