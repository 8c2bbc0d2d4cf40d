"""Runs a config's settings x restarts as batched compiled programs and
collects per-episode arrays and statistics."""

from __future__ import annotations

import dataclasses
import functools
import time

import numpy as np
import jax
import jax.numpy as jnp

from dmarl_jax import config as C, grid, metrics
from dmarl_jax.train import Params, TrainSpec, make_train_batch


@functools.lru_cache(maxsize=64)
def jitted_train_batch(spec: TrainSpec):
    """One jitted batch program per static spec, reused across calls."""
    return jax.jit(make_train_batch(spec))


_COMPILED: dict = {}


def compiled_train_batch(spec: TrainSpec, keys, params):
    """(executable, compile seconds): compiled once per spec and batch
    shape, 0.0 seconds when it was already compiled."""
    shapes = jax.tree.map(lambda x: (x.shape, str(x.dtype)), (keys, params))
    cache_key = (spec, str(shapes))
    if cache_key in _COMPILED:
        return _COMPILED[cache_key], 0.0
    t0 = time.perf_counter()
    exe = jitted_train_batch(spec).lower(keys, params).compile()
    _COMPILED[cache_key] = exe
    return exe, time.perf_counter() - t0


def run_keys(seed: int, setting_ids, restarts: int) -> jax.Array:
    """[S * R] keys: fold_in(fold_in(key(seed), setting_id), restart).

    A run's key depends only on the base seed, its setting's coordinates and
    its restart index, never on the other settings or restarts of a sweep."""
    base = jax.random.key(seed)
    sid = jnp.repeat(jnp.asarray(setting_ids, jnp.uint32), restarts)
    rid = jnp.tile(jnp.arange(restarts, dtype=jnp.uint32), len(setting_ids))
    return jax.vmap(lambda s, r: jax.random.fold_in(jax.random.fold_in(base, s), r))(sid, rid)


def stack_params(param_list, restarts: int) -> Params:
    """Stacks S settings' Params and repeats each R times: leaves [S * R, ...]."""
    stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *param_list)
    return jax.tree.map(lambda x: jnp.repeat(x, restarts, axis=0), stacked)


@dataclasses.dataclass
class ExperimentResult:
    """Results of one config: S settings x R restarts x K episodes.

    Attributes:
      cfg: the validated config.
      overrides: S dicts of the swept values of each setting.
      arrays: name -> [S, R, ...] numpy arrays (steps, success, returns,
        final_distance, start_distance, total_steps, trace_q, trace_goal,
        and q_tables when requested).
      compile_s, run_s: seconds spent compiling and running.
      run_steps: total environment steps over all runs.
    """

    cfg: dict
    overrides: list
    arrays: dict
    compile_s: float
    run_s: float
    run_steps: int

    def summary(self, definition: str | None = None) -> list[dict]:
        """One statistics dict (metrics.summarize) per setting."""
        definition = definition or self.cfg["metrics"]["definition"]
        return [metrics.summarize(self.arrays["success"][i], self.arrays["steps"][i], definition)
                for i in range(len(self.overrides))]


def setting_configs(cfg: dict) -> tuple[list[dict], list[dict]]:
    """(overrides, configs) of every setting of a config's sweep."""
    overrides = grid.expand(cfg)
    configs = []
    for ov in overrides:
        c = cfg
        for dotted, value in ov.items():
            c = C.set_value(c, dotted, value, source="sweep")
        configs.append(c)
    return overrides, configs


def run_experiment(cfg: dict, trace_episodes=(), return_q: bool = False) -> ExperimentResult:
    """Runs every setting of ``cfg`` with its restarts.

    Settings that share their static structure run as one compiled program
    (one compile per group); results come back in the settings' order.
    """
    overrides, configs = setting_configs(cfg)
    R = cfg["experiment"]["restarts"]
    groups: dict[tuple, list[int]] = {}
    for i, c in enumerate(configs):
        groups.setdefault(C.static_key(c), []).append(i)
    per_setting: list[dict | None] = [None] * len(configs)
    compile_s = run_s = 0.0
    for idx in groups.values():
        spec = C.train_spec(configs[idx[0]], trace_episodes=trace_episodes, return_q=return_q)
        params = stack_params([C.params(configs[i]) for i in idx], R)
        keys = run_keys(cfg["experiment"]["seed"], [grid.setting_id(overrides[i]) for i in idx], R)
        compiled, seconds = compiled_train_batch(spec, keys, params)
        t1 = time.perf_counter()
        out = jax.block_until_ready(compiled(keys, params))
        compile_s += seconds
        run_s += time.perf_counter() - t1
        host = {k: np.asarray(v) for k, v in out._asdict().items()}
        for j, i in enumerate(idx):
            per_setting[i] = {k: v[j * R:(j + 1) * R] for k, v in host.items()}
    arrays = {}
    for k in per_setting[0]:
        shapes = {v[k].shape for v in per_setting}
        if len(shapes) == 1:
            arrays[k] = np.stack([v[k] for v in per_setting])
    if not return_q:
        arrays.pop("q_tables", None)
    run_steps = int(arrays["total_steps"].sum())
    return ExperimentResult(cfg=cfg, overrides=overrides, arrays=arrays, compile_s=compile_s,
                            run_s=run_s, run_steps=run_steps)
