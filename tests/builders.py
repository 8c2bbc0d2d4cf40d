"""Small configs, batches and comparisons the tests share."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from dmarl_jax import config as C


def tiny(over: dict | None = None, **sections) -> dict:
    """A validated tiny planar config (a few short episodes, coarse steps),
    changed by ``over`` (``{"section.key": value}``) and by whole
    ``sections`` (``env={"max_steps": 5}``)."""
    raw = {
        "experiment": {"episodes": 4, "restarts": 2},
        "robot": {"name": "planar_3link"},
        "env": {"max_steps": 25, "tolerance": 3.0},
        "observation": {"joint_bins": 4, "angle": "absolute"},
        "actions": {"step": 0.15},
        "agent": {"epsilon": 0.2},
    }
    for k, v in sections.items():
        raw.setdefault(k, {}).update(v)
    for dotted, v in (over or {}).items():
        section, key = dotted.split(".")
        raw.setdefault(section, {})[key] = v
    return C.validate(raw)


def build(cfg, **kw):
    """(TrainSpec, Params) of a config."""
    return C.train_spec(cfg, **kw), C.params(cfg)


def batch(params, n: int, seed: int = 7, alphas=None):
    """(keys [n], params [n, ...]): n runs of one setting, each with its own
    key; ``alphas`` (optional) gives each run its own learning rate."""
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(seed), i))(jnp.arange(n))
    pb = jax.tree.map(lambda x: jnp.broadcast_to(x, (n,) + x.shape), params)
    if alphas is not None:
        pb = pb._replace(agent=pb.agent._replace(alpha=jnp.asarray(alphas, jnp.float32)))
    return keys, pb


def assert_same(a, b):
    """Every leaf of two pytrees equal, bit for bit."""
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    assert len(la) == len(lb)
    for x, y in zip(la, lb):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def smoke(**sweep_table):
    """The shipped smoke config (a 2 x 2 grid of tiny runs), with its
    [sweep] replaced by ``sweep_table`` when given."""

    cfg = C.load(C.shipped_path("smoke.toml"))
    for k, v in sweep_table.items():
        cfg = C.set_sweep_value(cfg, k, v, source="test")
    return cfg
