"""Experiment configs: a TOML schema (:mod:`.schema`) and the coercion of
raw values to it (:mod:`.values`), the checks a config must pass before
any work (:mod:`.checks`, with its structure in :mod:`.structure`, its
sizes in :mod:`.sizes`, float32 bounds in :mod:`.numerics` and the reach
of goals in :mod:`.reach`), sweeps (:mod:`.grids`), files and ``--set``
(:mod:`.files`, with the scans of TOML text in :mod:`.text`), and the build of a run's static spec and traced params
(:mod:`.build`).

The usual calls: ``config.load(path_or_name)`` (a TOML file, or a shipped
config by name: ``config.load("paper_scara")``; ``config.shipped()`` lists
the names), ``config.train_spec(cfg)`` and ``config.params(cfg)``.
"""

from dmarl_jax.config.build import env_spec, make_robot, n_joints, params, static_key, train_spec
from dmarl_jax.config.checks import check_settings, validate
from dmarl_jax.config.files import (
    apply_sets,
    dumps,
    find,
    load,
    parse_sets,
    parse_value,
    set_sweep_value,
    set_value,
    shipped,
    shipped_folder,
    shipped_listing,
    shipped_path,
    with_overrides,
)
from dmarl_jax.config.numerics import check_numerics, q_value_bound
from dmarl_jax.config.schema import SCHEMA, ConfigError, defaults, field_of
from dmarl_jax.config.sizes import table_bytes, table_entries

__all__ = [
    "SCHEMA",
    "ConfigError",
    "apply_sets",
    "check_numerics",
    "check_settings",
    "defaults",
    "dumps",
    "env_spec",
    "field_of",
    "find",
    "load",
    "make_robot",
    "n_joints",
    "params",
    "parse_sets",
    "parse_value",
    "q_value_bound",
    "set_sweep_value",
    "set_value",
    "shipped",
    "shipped_folder",
    "shipped_listing",
    "shipped_path",
    "static_key",
    "table_bytes",
    "table_entries",
    "train_spec",
    "validate",
    "with_overrides",
]
