"""``dmarl_jax.make``: an environment and its params from a config, in the
manner of ``gymnax.make``."""

from __future__ import annotations

from pathlib import Path

from dmarl_jax import config as C
from dmarl_jax.config import grids
from dmarl_jax.core.env import EnvParams, ReachEnv


def config_of(name_or_path, **overrides) -> dict:
    """The validated config ``make`` builds from: a shipped config's name or
    a TOML file, with ``overrides`` given per section (``env={"tolerance":
    0.5}``) or as dotted keys (``**{"env.tolerance": 0.5}``).

    A config whose [sweep] holds one setting gives that setting; one with
    more is refused (:func:`one_setting`).

    Raises:
      ConfigError: an unknown config, section or key, a value out of its
        range (the message names it), or a [sweep] of several settings.
    """
    cfg = one_setting(C.load(name_or_path), str(name_or_path))
    flat = {}
    for key, value in overrides.items():
        if "." in key:
            flat[key] = value
        elif isinstance(value, dict):
            flat.update({f"{key}.{k}": v for k, v in value.items()})
        else:
            raise C.ConfigError(
                f"make: override {key}={value!r} is neither a section given as a dict "
                f"(env={{'tolerance': 0.5}}) nor a dotted key (**{{'env.tolerance': 0.5}})"
            )
    return C.with_overrides(cfg, flat, source="make") if flat else cfg


def make(name_or_path, **overrides) -> tuple[ReachEnv, EnvParams]:
    """(env, env_params) of a config, as ``gymnax.make`` returns them.

    Args:
      name_or_path: a shipped config's name (``"paper_planar"``; the names:
        ``dmarl_jax.config.shipped()``) or a TOML file.
      **overrides: config values, per section or as dotted keys
        (:func:`config_of`); ``observation={"kind": "continuous"}`` gives
        the vector observation for function approximators.

    Returns:
      The :class:`~dmarl_jax.core.env.ReachEnv` (its ``default_params`` are
      ``env_params``, its ``name`` the config's) and its params.

    Example::

      env, env_params = dmarl_jax.make("paper_planar", observation={"kind": "continuous"})
      obs, state = env.reset(jax.random.key(0), env_params)
    """
    return env_of(config_of(name_or_path, **overrides), name_of(name_or_path))


def name_of(name_or_path) -> str:
    """The env's name for a config: a shipped name as given, a TOML file's stem."""
    return Path(str(name_or_path)).stem if str(name_or_path).endswith(".toml") else str(name_or_path)


def one_setting(cfg: dict, name: str) -> dict:
    """A validated config as one setting: itself without a [sweep], or the
    one setting of a sweep that has a single one (its [sweep] dropped).

    Raises:
      ConfigError: the sweep has several settings (one line naming the
        config and pointing to the sweep command).
    """
    if "sweep" not in cfg:
        return cfg
    n = grids.count(cfg)
    if n != 1:
        raise C.ConfigError(
            f"{name}: the config has a [sweep] of {n:,} settings, and an env takes one setting; "
            f"run the sweep with python -m dmarl_jax.sweep --config {name}, or give a config without [sweep]"
        )
    (setting,) = grids.expand(cfg)
    out = C.with_overrides(cfg, setting, source=name, checked=True) if setting else dict(cfg)
    return {k: v for k, v in out.items() if k != "sweep"}


def env_of(cfg: dict, name: str) -> tuple[ReachEnv, EnvParams]:
    """(env, env_params) of a validated config (:func:`config_of`), the env
    named ``name``.

    Raises:
      ConfigError: ``cfg`` has a [sweep] of several settings
        (:func:`one_setting`).
    """
    cfg = one_setting(cfg, name)
    params = C.params(cfg).env
    return ReachEnv(C.env_spec(cfg), params, name=name), params
