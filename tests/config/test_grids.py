"""Sweeps: grids, explicit settings and random samples, their stable
setting ids, and what a sweep section may not hold."""

import tomllib

import pytest

from dmarl_jax import config as C
from dmarl_jax.config import grids as grid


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


def test_unquoted_dotted_grid_keys_mean_the_quoted_ones():
    quoted = C.validate(tomllib.loads('[sweep]\ngrid = { "agent.alpha" = [0.1, 0.2] }\n'))
    bare = C.validate(tomllib.loads("[sweep]\ngrid = { agent.alpha = [0.1, 0.2] }\n"))
    assert bare == quoted and grid.expand(bare) == [{"agent.alpha": 0.1}, {"agent.alpha": 0.2}]
    sets = C.validate(tomllib.loads("[sweep]\nsettings = [{ agent.alpha = 0.1 }, { reward.n = 1.0 }]\n"))
    assert grid.expand(sets) == [{"agent.alpha": 0.1}, {"reward.n": 1.0}]


@pytest.mark.parametrize(
    "bounds, needle",
    [
        ([None, 0.5], "must be [low, high], two numbers"),
        ([0.1, None], "must be [low, high], two numbers"),
        ([0.1, "x"], "must be [low, high], two numbers"),
        ([0.3, 0.3], "low 0.3 must be below high 0.3"),
        ([0.5, 0.2], "low 0.5 must be below high 0.2"),
        ([0.1], "must be [low, high] of a float key"),
    ],
)
def test_random_bounds_are_two_increasing_numbers(bounds, needle):
    """From the Python API too: a None bound is refused in one line, not a
    TypeError; equal bounds would make every sample the same setting."""
    with pytest.raises(C.ConfigError) as err:
        C.validate({"sweep": {"random": {"reward.goal_beta": bounds}}}, "api")
    assert needle in str(err.value) and str(err.value).startswith("api: ")
    with pytest.raises(C.ConfigError, match="of a float key"):
        C.validate({"sweep": {"random": {"robot.name": ["scara", "planar_3link"]}}})
    # A per-joint float key takes one number for every joint.
    cfg = C.validate({"sweep": {"random": {"actions.step": [0.01, 0.02]}, "samples": 3}})
    assert all(0.01 <= s["actions.step"] <= 0.02 for s in grid.expand(cfg))


def test_random_samples_are_reproducible_and_seeded():
    cfg = lambda seed: C.validate(
        {"sweep": {"random": {"agent.alpha": [0.1, 0.9], "reward.n": [1.0, 3.0]}, "samples": 6, "sample_seed": seed}}
    )
    a, b, c = grid.expand(cfg(1)), grid.expand(cfg(1)), grid.expand(cfg(2))
    assert a == b and a != c and len(a) == 6
    assert all(0.1 <= s["agent.alpha"] <= 0.9 and 1.0 <= s["reward.n"] <= 3.0 for s in a)
    assert len({grid.setting_id(s) for s in a}) == 6
