"""Reward kinds are found by module name: each module holds its kind's
record, and the config schema, RewardParams and the checks derive from
these records (a new kind is one module)."""

from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest
from builders import tiny

from dmarl_jax import config as C
from dmarl_jax.config import numerics
from dmarl_jax.core import rewards
from dmarl_jax.core.registry import Param


def test_every_module_holds_its_kind():
    folder = Path(rewards.__file__).parent
    files = tuple(sorted(p.stem for p in folder.glob("*.py") if not p.stem.startswith("_")))
    assert rewards.NAMES == rewards.REWARD_KINDS == files and "continuous" in files
    for kind in rewards.KINDS:
        assert isinstance(kind, rewards.Reward) and rewards.get(kind.name) is kind
        assert all(isinstance(p, Param) for p in kind.params)


def test_the_reward_section_is_the_kinds_keys_and_the_shared_ones():
    shared = ("kind", "elbow_joint", "shaping", "shaping_beta", "shaping_n", "shaping_gamma")
    assert set(C.SCHEMA["reward"]) == set(shared) | set(rewards.PARAMS)
    for key, p in rewards.PARAMS.items():
        field = C.SCHEMA["reward"][key]
        assert (field.default, field.doc, field.static) == (p.default, p.doc, p.static)
    assert C.SCHEMA["reward"]["kind"].choices == rewards.NAMES


def test_rewardparams_holds_every_kinds_fields_with_their_defaults():
    defaults = rewards.RewardParams()
    for kind in rewards.KINDS:
        own = kind.traced({p.key: p.default for p in kind.params})
        for field, value in own.items():
            assert getattr(defaults, field) == np.float32(value), (kind.name, field)
    # The build fills each field from the kind's own traced(), with the config's numbers.
    cfg = tiny({"reward.beta": 3.0, "reward.step_n": 1.5, "reward.fail_value": -4.0})
    rp = C.params(cfg).env.reward
    assert (float(rp.goal_beta), float(rp.step_beta), float(rp.goal_n), float(rp.step_n)) == (3.0, 3.0, 2.0, 1.5)
    assert float(rp.fail_value) == -4.0


@pytest.mark.parametrize("kind", rewards.NAMES)
def test_each_kinds_bound_holds_on_a_grid_of_distances(kind):
    cfg = tiny({"reward.kind": kind, "robot.name": "scara", "observation.joint_bins": 2})
    bound = numerics.max_abs_reward(cfg)
    d = jnp.linspace(0.0, float(numerics.max_distance(cfg)), 257, dtype=jnp.float32)
    p = C.params(cfg).env.reward
    for reached in (False, True):
        for q_elbow in (-np.pi, -0.5, 0.0, 1.0):
            r = np.asarray(rewards.reward(kind, d, reached, not reached, jnp.float32(q_elbow), p))
            assert np.isfinite(r).all() and (np.abs(r) <= bound * (1 + 1e-6)).all(), (reached, q_elbow)


def test_only_the_authors_rule_asks_for_the_elbow():
    d, tol = jnp.float32(0.5), jnp.float32(1.0)
    rules = {k.name: bool(rewards.success(k.name, d, tol, jnp.float32(-0.1))) for k in rewards.KINDS}
    assert rules["authors"] is False and rules["continuous"] is True
    assert rewards.get("authors").elbow and not rewards.get("continuous").elbow
