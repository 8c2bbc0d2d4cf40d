"""Small configs, batches and comparisons the tests share."""

from __future__ import annotations

import errno
import hashlib
import importlib.util
from pathlib import Path
from types import ModuleType

import jax
import jax.numpy as jnp
import numpy as np

from dmarl_jax import config as C
from dmarl_jax.config import grids
from dmarl_jax.core.env import EnvParams, EnvSpec, ReachEnv
from dmarl_jax.core.rewards import RewardParams
from dmarl_jax.core.robots import puma560, with_tool
from dmarl_jax.engine import files, folder, store
from dmarl_jax.engine.settings import shard_of

#: The repository's root (the experiments and the notebook's builder are scripts there).
ROOT = Path(__file__).resolve().parents[1]


def load_script(relative: str) -> ModuleType:
    """A script of the repository (``experiments/ppo_search.py``) loaded as
    a module under its file's stem, without running its ``__main__``."""
    path = ROOT / relative
    spec = importlib.util.spec_from_file_location(path.stem, path)
    assert spec is not None and spec.loader is not None, path
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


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


def pose_env(n_bins: int = 0, **spec):
    """A pose task built by hand, not from a config: the PUMA 560 with a
    0.1 m tool on z_6, goals from joints within +-0.5 rad, 0.02 m and 0.1
    rad tolerances, rho 0.1, no dead zone, 3 increments of 0.05 rad;
    ``spec`` passes further :class:`EnvSpec` fields. Returns (env, params)."""
    zeros = jnp.zeros(6, jnp.float32)
    params = EnvParams(
        robot=with_tool(puma560(), (0.0, 0.0, 0.1)),
        increments=jnp.asarray([-1.0, 0.0, 1.0], jnp.float32),
        step_size=jnp.full(6, 0.05, jnp.float32),
        tolerance=jnp.float32(0.02),
        dead_zone=jnp.float32(0.0),
        goal_q_low=zeros - 0.5,
        goal_q_high=zeros + 0.5,
        goal_r_low=jnp.float32(0),
        goal_r_high=jnp.float32(1),
        goal_phi_low=jnp.float32(0),
        goal_phi_high=jnp.float32(1),
        goal_z=jnp.float32(0),
        reward=RewardParams(),
        angle_tolerance=jnp.float32(0.1),
        angle_scale=jnp.float32(0.1),
    )
    return ReachEnv(EnvSpec(n_joints=6, n_actions=3, n_bins=n_bins, goal_mode="pose", **spec)), params


def shard_folder(
    out: Path, cfg: dict, k: int, n: int, run_s: float = 0.5, offset: int = 0, extra: dict | None = None
) -> None:
    """A complete folder of shard k of n of ``cfg``, as a sweep writes it,
    its arrays made up: total_steps names each run's setting i of the whole
    sweep (100 + i); ``extra`` adds arrays by name. Its timing in meta.json:
    compile_s 1 + ``offset``, ``run_s``, run_steps 7 S R + ``offset``."""
    name = cfg["experiment"]["name"]
    R, K = cfg["experiment"]["restarts"], cfg["experiment"]["episodes"]
    settings = shard_of(grids.expand(cfg), (k, n))
    S = len(settings)
    success = np.zeros((S, R, K), bool)
    success[:, :, 1:] = True
    index = np.arange(k, len(grids.expand(cfg)), n)
    assert len(index) == S
    arrays = {
        f"{name}.success": success,
        f"{name}.steps": np.where(success, 5, 25).astype(np.int32),
        f"{name}.total_steps": np.repeat(100 + index[:, None], R, axis=1).astype(np.int32),
        **{f"{name}.{a}": v for a, v in (extra or {}).items()},
    }
    out.mkdir(parents=True)
    folder.write_configs(out, [name], [C.dumps(cfg)])
    text = files.csv_text([{"experiment": name, "setting": i} for i in range(S)])
    record, npz = store.final_record(text, arrays)
    (out / "summary.csv").write_text(text)
    (out / "results.npz").write_bytes(npz)
    experiment = {
        "name": name,
        "settings": settings,
        "restarts": R,
        "episodes": K,
        "config_sha256": hashlib.sha256((out / f"{name}.toml").read_bytes()).hexdigest(),
        "compile_s": 1.0 + offset,
        "run_s": run_s,
        "run_steps": 7 * S * R + offset,
    }
    meta = {"version": store.META_VERSION, "complete": True, "shard": f"{k}/{n}", "files": record}
    files.atomic_write_text(out / "meta.json", files.json_text({**meta, "experiments": [experiment]}))


def files_too_large(monkeypatch, which) -> None:
    """Every write of the library's atomic writer to a path for which
    ``which(path)`` holds fails as a full file system's would (EFBIG, "File
    too large"); the other writes go through."""
    real = files._write

    def write(path, data):
        if which(path):
            raise OSError(errno.EFBIG, "File too large")
        real(path, data)

    monkeypatch.setattr(files, "_write", write)
