"""Experiment configs: a TOML schema, validation, and the map to the static
TrainSpec and the traced Params of a run."""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import re
import tomllib
from pathlib import Path
from typing import Any, Callable

import numpy as np
import jax.numpy as jnp

from dmarl_jax import agents, centralized, env as env_mod, observations, rewards, robots
from dmarl_jax.agents import AgentParams
from dmarl_jax.env import EnvParams, EnvSpec
from dmarl_jax.kinematics import position_single
from dmarl_jax.rewards import RewardParams
from dmarl_jax.train import Params, TrainSpec


class ConfigError(ValueError):
    """A config is invalid; the message names the source, the key and what is
    allowed, on one line."""


@dataclasses.dataclass(frozen=True)
class Field:
    """One config key.

    kind: ``int``, ``float``, ``bool``, ``str``, ``floats`` (a number or a
    list of numbers), ``floats_or_none``, ``float_or_home``.
    static: True when the key fixes shapes or control flow (a sweep over it
    compiles one program per value); False when it is a traced value.
    """

    kind: str
    default: Any
    doc: str
    static: bool = False
    choices: tuple | None = None
    check: Callable[[Any], bool] | None = None
    allowed: str = ""


def _rng(lo, hi, lo_open=False, hi_open=False):
    def check(x):
        ok_lo = x > lo if lo_open else x >= lo
        ok_hi = x < hi if hi_open else x <= hi
        return ok_lo and ok_hi
    text = f"{'(' if lo_open else '['}{lo}, {hi}{')' if hi_open else ']'}"
    return check, text


def _f(kind, default, doc, static=False, choices=None, rng=None):
    check, allowed = rng if rng else (None, "")
    if choices:
        allowed = " | ".join(map(str, choices))
    return Field(kind, default, doc, static, choices, check, allowed)


INF = math.inf
POS = _rng(0, INF, lo_open=True)
NONNEG = _rng(0, INF)
UNIT_OPEN0 = _rng(0, 1, lo_open=True)
UNIT = _rng(0, 1)

SCHEMA: dict[str, dict[str, Field]] = {
    "experiment": {
        "name": _f("str", "run", "label of the experiment in tables and folders", static=True),
        "seed": _f("int", 0, "base seed; each (setting, restart) folds in its own index", static=True,
                   rng=_rng(0, 2**31 - 1)),
        "restarts": _f("int", 30, "independent runs per setting", static=True, rng=_rng(1, 10**7)),
        "episodes": _f("int", 100, "episodes per run", static=True, rng=_rng(1, 10**6)),
    },
    "robot": {
        "name": _f("str", "planar_3link", "robot model", static=True, choices=tuple(robots.ROBOTS)),
        "n_links": _f("int", 3, "links of planar_chain", static=True, rng=_rng(1, 64)),
        "lengths": _f("floats_or_none", None, "link lengths of a planar robot (default: paper Table 1)"),
        "joints": _f("str", "continuous", "planar revolute joints wrap (continuous) or clip to [-pi, pi]",
                     static=True, choices=("continuous", "clipped")),
        "d4_max": _f("float", 2.0, "SCARA prismatic range [0, d4_max]", rng=POS),
    },
    "env": {
        "max_steps": _f("int", 400, "step limit of an episode (truncation)", static=True,
                        rng=_rng(1, 10**7)),
        "tolerance": _f("float", 1.0, "goal reached when distance <= tolerance", rng=POS),
        "start": _f("str", "home", "episode start pose", static=True, choices=env_mod.START_MODES),
        "goal": _f("str", "joints", "goal sampling", static=True, choices=env_mod.GOAL_MODES),
        "goal_q_low": _f("floats_or_none", None, "joints goals: lower corner of the sampled box (default: limits)"),
        "goal_q_high": _f("floats_or_none", None, "joints goals: upper corner (default: limits)"),
        "goal_r_low": _f("float", 20.0, "annulus goals: inner radius", rng=NONNEG),
        "goal_r_high": _f("float", 38.0, "annulus goals: outer radius", rng=NONNEG),
        "goal_phi_low": _f("float", -math.pi, "annulus goals: lowest angle (rad)"),
        "goal_phi_high": _f("float", math.pi, "annulus goals: highest angle (rad)"),
        "first_quadrant": _f("bool", False, "annulus goals: take |x|, |y| (authors' code)", static=True),
        "goal_z": _f("float_or_home", "home", "annulus goals: z, or 'home' for the tool z at home"),
    },
    "observation": {
        "joint_bins": _f("int", 0, "joint-angle bins per agent; 0 = goal index only", static=True,
                         rng=_rng(0, 4096)),
        "angle": _f("str", "relative", "binned joint feature", static=True,
                    choices=observations.ANGLE_MODES),
        "dead_zone": _f("float", 0.0, "half-width of the zero band of the goal index", rng=NONNEG),
    },
    "actions": {
        "increments": _f("floats", [-2.0, -1.0, 0.0, 1.0, 2.0], "action multipliers (count is static)",
                         static=True),
        "step": _f("floats", 0.01, "increment unit, one number or one per joint", rng=POS),
    },
    "reward": {
        "kind": _f("str", "continuous", "reward function", static=True, choices=rewards.REWARD_KINDS),
        "beta": _f("float", 1.0, "eq. (4)/(5) beta, for goal and punishment unless split", rng=POS),
        "n": _f("float", 2.0, "eq. (4)/(5) exponent n, unless split", rng=_rng(0, 64)),
        "epsilon": _f("float", 0.0, "eq. (5) constraint term epsilon", rng=NONNEG),
        "goal_beta": _f("float", None, "eq. (4) beta (default: beta)", rng=POS),
        "goal_n": _f("float", None, "eq. (4) n (default: n)", rng=_rng(0, 64)),
        "step_beta": _f("float", None, "eq. (5) beta (default: beta)", rng=POS),
        "step_n": _f("float", None, "eq. (5) n (default: n)", rng=_rng(0, 64)),
        "elbow_joint": _f("int", 1, "joint penalised when negative (authors kind)", static=True,
                          rng=_rng(0, 63)),
        "elbow_offset": _f("float", 10.0, "authors kind: penalty offset", rng=NONNEG),
        "elbow_gain": _f("float", 0.1, "authors kind: penalty per degree", rng=NONNEG),
        "goal_value": _f("float", 1.0, "discrete kind: reward at the goal"),
        "step_value": _f("float", 0.0, "discrete kind: reward of an ordinary step"),
        "fail_value": _f("float", -1.0, "discrete kind: reward of the step that hits the limit"),
        "shaping": _f("bool", False, "add potential-based progress shaping gamma_s Phi(d') - Phi(d), "
                      "Phi = -shaping_beta d^shaping_n (Ng et al. 1999)", static=True),
        "shaping_beta": _f("float", 1.0, "shaping: scale of the potential", rng=POS),
        "shaping_n": _f("float", 1.0, "shaping: exponent of the potential", rng=_rng(0, 64)),
        "shaping_gamma": _f("float", None, "shaping: gamma_s (default: agent.gamma, policy-invariant)",
                            rng=UNIT),
    },
    "agent": {
        "learner": _f("str", "sarsa", "TD learner", static=True, choices=agents.LEARNERS),
        "architecture": _f("str", "per_joint", "one agent per joint (paper) or one centralized agent "
                           "over the product state and joint action", static=True,
                           choices=centralized.ARCHITECTURES),
        "alpha": _f("float", 0.3, "learning rate", rng=UNIT_OPEN0),
        "alpha_decay": _f("float", 1.0, "alpha multiplied by this per episode", rng=UNIT_OPEN0),
        "alpha_min": _f("float", 0.0, "floor of the alpha schedule", rng=UNIT),
        "alpha_neg": _f("float", 0.03, "hysteretic: learning rate of negative TD errors", rng=UNIT_OPEN0),
        "gamma": _f("float", 1.0, "discount", rng=UNIT),
        "epsilon": _f("float", 0.01, "exploration probability", rng=UNIT),
        "epsilon_decay": _f("float", 0.99, "epsilon multiplied by this per episode", rng=UNIT_OPEN0),
        "epsilon_min": _f("float", 0.0, "floor of the epsilon schedule", rng=UNIT),
        "q_init": _f("float", 0.0, "initial Q value"),
        "lenient_k": _f("float", 2.0, "lenient: leniency 1 - exp(-k T(s, a))", rng=NONNEG),
        "lenient_decay": _f("float", 0.995, "lenient: T(s, a) multiplied by this per update", rng=UNIT),
        "lenient_t0": _f("float", 1.0, "lenient: initial temperature", rng=NONNEG),
    },
    "metrics": {
        "definition": _f("str", "sustained_success", "headline episodes-to-convergence definition",
                         static=True),
    },
}

SECTIONS = tuple(SCHEMA) + ("sweep",)

# float32 limits: every float of a config becomes a float32 array (params).
F32_MAX = float(np.finfo(np.float32).max)  # about 3.4e38
F32_TINY = float(np.finfo(np.float32).tiny)  # smallest normal, about 1.2e-38
# Per-config sanity limits (grid.py limits the number of settings, the
# runner the memory of whole batches).
MAX_TOTAL_STEPS = 10**12  # settings x restarts x episodes x max_steps
MAX_RUN_STEPS = 2**31 - 2  # a run's int32 step counter n and draw index n + 1
MAX_Q_TABLE_BYTES = 2**30  # the [J, S, A] float32 tables of one run
# Distances are squared in float32: sqrt(F32_MAX) is about 1.8e19.
MAX_DISTANCE = 1e18
# Experiment names become file names in the results folder.
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
# The runner reads these from the base config only, and stacks every
# setting's results into [settings, restarts, episodes] arrays.
_UNSWEEPABLE = "experiment"


def _short(value, limit: int = 60) -> str:
    """repr of a value, cut to ``limit`` characters (a 400-digit integer
    should not fill the terminal)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _suggest(name, options):
    close = difflib.get_close_matches(name, list(options), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _coerce(field: Field, value, where: str):
    def fail(expect):
        raise ConfigError(f"{where}: expected {expect}, got {_short(value)}")

    def number(x):
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            fail("a number")
        try:
            x = float(x)
        except OverflowError:  # an integer beyond float64
            fail(f"a number within float32's range (|x| <= {F32_MAX:.3g})")
        if not math.isfinite(x):
            fail("a finite number")
        if abs(x) > F32_MAX:
            fail(f"a number within float32's range (|x| <= {F32_MAX:.3g})")
        if x != 0 and abs(x) < F32_TINY:
            # XLA on CPU flushes float32 subnormals to zero.
            fail(f"0 or a magnitude of at least {F32_TINY:.3g} (smaller values are 0 in float32)")
        return x

    k = field.kind
    if value is None and field.default is None:
        return None
    if isinstance(value, (list, dict)) and k in ("int", "float", "bool", "str", "float_or_home"):
        kind = {"int": "an integer", "float": "a number", "bool": "true or false",
                "str": "a string", "float_or_home": 'a number or "home"'}[k]
        fail(f"{kind} (one value; to try several, use a [sweep] grid)")
    if k == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            fail("an integer")
        v = value
    elif k == "float":
        v = number(value)
    elif k == "bool":
        if not isinstance(value, bool):
            fail("true or false")
        v = value
    elif k == "str":
        if not isinstance(value, str):
            fail("a string")
        v = value
    elif k in ("floats", "floats_or_none"):
        if isinstance(value, list):
            if not value:
                fail("a non-empty list of numbers")
            v = [number(x) for x in value]
        else:
            v = number(value)
    elif k == "float_or_home":
        if isinstance(value, str) and value != "home":
            fail('a number or "home"')
        v = value if value == "home" else number(value)
    else:  # pragma: no cover - schema bug
        raise AssertionError(k)
    if field.choices and v not in field.choices:
        raise ConfigError(f"{where}: {v!r} is not allowed; allowed: {field.allowed}{_suggest(str(v), field.choices)}")
    if field.check is not None:
        vals = v if isinstance(v, list) else [v]
        for x in vals:
            if isinstance(x, (int, float)) and not field.check(x):
                raise ConfigError(f"{where}: {_short(x)} is out of range; allowed: {field.allowed}")
    return v


def field_of(dotted: str, source: str = "config") -> Field:
    """The schema Field of ``section.key``, with a did-you-mean error."""
    if not isinstance(dotted, str) or dotted.count(".") != 1:
        raise ConfigError(f"{source}: {dotted!r} must be written section.key, e.g. agent.alpha")
    section, key = dotted.split(".")
    if section not in SCHEMA:
        raise ConfigError(f"{source}: unknown section [{section}]{_suggest(section, SCHEMA)}; "
                          f"allowed: {', '.join(SCHEMA)}")
    if key not in SCHEMA[section]:
        raise ConfigError(f"{source}: unknown key {section}.{key}{_suggest(key, SCHEMA[section])}; "
                          f"allowed: {', '.join(SCHEMA[section])}")
    return SCHEMA[section][key]


def defaults() -> dict:
    """The full config with every default (a fresh dict)."""
    return {s: {k: copy.deepcopy(f.default) for k, f in fields.items()} for s, fields in SCHEMA.items()}


def validate(raw: dict, source: str = "config") -> dict:
    """Checks a raw config dict and fills defaults.

    Besides each key's type and range (finite, within float32), it checks
    what would make a run fail or silently go wrong later: per-joint lists
    against the robot, sizes (steps per run, Q-table bytes, total steps),
    and a bound on the Q values against float32 overflow
    (:func:`check_numerics`). With a ``[sweep]``, every setting is checked
    the same way (:func:`check_settings`) before any work starts.

    Returns:
      a dict with every section of :data:`SCHEMA` (and ``sweep`` if given).
    Raises:
      ConfigError: one line naming ``source``, the key and what is allowed.
    """
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: a config must be a table of sections, got {type(raw).__name__}")
    out = defaults()
    for section, body in raw.items():
        if section == "sweep":
            continue
        if section not in SCHEMA:
            raise ConfigError(f"{source}: unknown section [{section}]{_suggest(section, SECTIONS)}; "
                              f"allowed: {', '.join(SECTIONS)}")
        if not isinstance(body, dict):
            raise ConfigError(f"{source}: [{section}] must be a table")
        for key, value in body.items():
            field = field_of(f"{section}.{key}", source)
            out[section][key] = _coerce(field, value, f"{source}: {section}.{key}")
    _check_consistency(out, source)
    if "sweep" in raw:
        from dmarl_jax.grid import validate_sweep  # noqa: PLC0415 (avoids a cycle)
        out["sweep"] = validate_sweep(_flatten_sweep(raw["sweep"]), source)
        check_settings(out, source)
    return out


def _flatten_sweep(sweep):
    """Accepts unquoted dotted keys in [sweep]: TOML reads
    ``grid = { agent.alpha = [...] }`` as a nested table, the quoted form
    ``"agent.alpha"`` as one key; both mean the same."""
    if not isinstance(sweep, dict):
        return sweep

    def flat(table, prefix=""):
        out = {}
        for k, v in table.items():
            if isinstance(v, dict):
                out.update(flat(v, f"{prefix}{k}."))
            else:
                out[f"{prefix}{k}"] = v
        return out

    out = dict(sweep)
    for mode in ("grid", "random"):
        if isinstance(out.get(mode), dict):
            out[mode] = flat(out[mode])
    if isinstance(out.get("settings"), list):
        out["settings"] = [flat(s) if isinstance(s, dict) else s for s in out["settings"]]
    return out


def check_settings(cfg: dict, source: str = "config"):
    """Checks every setting of ``cfg["sweep"]`` as a merged config, as
    :func:`validate` does for the config itself, and the steps the whole
    sweep asks for; call it again after changing a sweep by other means.

    Raises:
      ConfigError: naming the setting's index and values.
    """
    from dmarl_jax import grid  # noqa: PLC0415 (avoids a cycle)
    for dotted in grid.swept_keys(cfg.get("sweep")):
        if dotted.split(".")[0] == _UNSWEEPABLE:
            raise ConfigError(f"{source}: sweep over {dotted}: [experiment] keys (name, seed, restarts, "
                              f"episodes) are shared by every setting and cannot be swept; "
                              f"use one config per value")
    base = {s: v for s, v in cfg.items() if s != "sweep"}
    total = 0
    for i, overrides in enumerate(grid.expand(cfg)):
        merged = {s: dict(v) for s, v in base.items()}
        for dotted, value in overrides.items():
            section, key = dotted.split(".")
            merged[section][key] = value
        text = ", ".join(f"{k}={_short(v, 40)}" for k, v in overrides.items())
        _check_consistency(merged, f"{source}: sweep setting {i} ({text})")
        total += _steps_requested(merged)
        if total > MAX_TOTAL_STEPS:  # stops early on a huge grid
            raise ConfigError(f"{source}: the sweep asks for more than {MAX_TOTAL_STEPS:.0e} environment "
                              f"steps (settings x experiment.restarts x experiment.episodes x "
                              f"env.max_steps; {grid.count(cfg):,} settings); allowed: at most "
                              f"{MAX_TOTAL_STEPS:.0e}")


def _steps_requested(cfg: dict) -> int:
    ex = cfg["experiment"]
    return ex["restarts"] * ex["episodes"] * cfg["env"]["max_steps"]


def _check_consistency(cfg: dict, source: str):
    r, e = cfg["robot"], cfg["env"]
    name = cfg["experiment"]["name"]
    if not _NAME.fullmatch(name):
        raise ConfigError(f"{source}: experiment.name {name!r} becomes a file name; allowed: 1 to 100 "
                          f"letters, digits, '.', '_' or '-', starting with a letter or digit")
    J = n_joints(cfg)
    for key in ("goal_q_low", "goal_q_high"):
        v = e[key]
        if isinstance(v, list) and len(v) != J:
            raise ConfigError(f"{source}: env.{key} has {len(v)} entries; the robot has {J} joints")
    if e["goal_q_low"] is not None and e["goal_q_high"] is not None:
        lo, hi = np.broadcast_to(e["goal_q_low"], (J,)), np.broadcast_to(e["goal_q_high"], (J,))
        if np.any(lo > hi):
            raise ConfigError(f"{source}: env.goal_q_low ({e['goal_q_low']}) exceeds env.goal_q_high "
                              f"({e['goal_q_high']})")
    step = cfg["actions"]["step"]
    if isinstance(step, list) and len(step) != J:
        raise ConfigError(f"{source}: actions.step has {len(step)} entries; the robot has {J} joints")
    if r["lengths"] is not None and not isinstance(r["lengths"], list):
        raise ConfigError(f"{source}: robot.lengths must be a list of {J} link lengths, got {_short(r['lengths'])}")
    if isinstance(r["lengths"], list):
        if r["name"] == "scara":
            raise ConfigError(f"{source}: robot.lengths applies to planar robots only, robot.name is 'scara'")
        if len(r["lengths"]) != J:
            raise ConfigError(f"{source}: robot.lengths has {len(r['lengths'])} entries; the robot has {J} links")
        if any(x <= 0 for x in r["lengths"]):
            raise ConfigError(f"{source}: robot.lengths must be positive, got {r['lengths']}")
    if cfg["reward"]["elbow_joint"] >= J:
        raise ConfigError(f"{source}: reward.elbow_joint is {cfg['reward']['elbow_joint']}; "
                          f"allowed: 0 to {J - 1} for this robot")
    if e["goal_r_low"] > e["goal_r_high"]:
        raise ConfigError(f"{source}: env.goal_r_low ({e['goal_r_low']}) exceeds env.goal_r_high ({e['goal_r_high']})")
    if e["goal_phi_low"] > e["goal_phi_high"]:
        raise ConfigError(f"{source}: env.goal_phi_low ({e['goal_phi_low']}) exceeds env.goal_phi_high "
                          f"({e['goal_phi_high']})")
    from dmarl_jax.metrics import DEFINITIONS  # noqa: PLC0415
    d = cfg["metrics"]["definition"]
    if d not in DEFINITIONS:
        raise ConfigError(f"{source}: metrics.definition {d!r} is not allowed; allowed: "
                          f"{' | '.join(DEFINITIONS)}{_suggest(d, DEFINITIONS)}")
    _check_sizes(cfg, source)
    check_numerics(cfg, source)


def _check_sizes(cfg: dict, source: str):
    ex = cfg["experiment"]
    per_run = ex["episodes"] * cfg["env"]["max_steps"]
    if per_run > MAX_RUN_STEPS:
        raise ConfigError(f"{source}: experiment.episodes x env.max_steps = {per_run:,} steps per run "
                          f"overflows the int32 step counter; allowed: at most {MAX_RUN_STEPS:,}")
    total = _steps_requested(cfg)
    if total > MAX_TOTAL_STEPS:
        raise ConfigError(f"{source}: experiment.restarts x experiment.episodes x env.max_steps = "
                          f"{total:.3g} environment steps; allowed: at most {MAX_TOTAL_STEPS:.0e}")
    J = n_joints(cfg)
    A = len(np.atleast_1d(cfg["actions"]["increments"]))
    arch = cfg["agent"]["architecture"]
    if arch == "centralized":
        _check_centralized_size(cfg, J, A, source)
        return
    S = observations.n_states(cfg["observation"]["joint_bins"])
    nbytes = 4 * J * S * A
    if nbytes > MAX_Q_TABLE_BYTES:
        raise ConfigError(f"{source}: the Q tables of one run, float32 [{J}, {S}, {A}] (joints, states, "
                          f"actions), need {nbytes / 2**30:.3g} GiB; allowed: at most "
                          f"{MAX_Q_TABLE_BYTES / 2**30:.3g} GiB per run (lower observation.joint_bins, "
                          f"the number of actions.increments or robot.n_links)")


def table_entries(cfg: dict) -> int:
    """Q-table entries of one run (all agents), from the config alone: an
    exact Python integer, however large (no array is made)."""
    A = len(np.atleast_1d(cfg["actions"]["increments"]))
    N, S, A = centralized.table_shape(cfg["agent"]["architecture"], n_joints(cfg),
                                      cfg["observation"]["joint_bins"], A)
    return N * S * A


def table_bytes(cfg: dict) -> int:
    """Bytes of one run's float32 tables: Q, and the lenient learner's
    temperatures of the same shape."""
    copies = 2 if cfg["agent"]["learner"] == "lenient" else 1
    return 4 * copies * table_entries(cfg)


def _check_centralized_size(cfg: dict, J: int, A: int, source: str):
    """The centralized table grows as 27 nb**J x A**J: refuse it, naming its
    size, before anything is allocated (the number is a Python integer)."""
    S_c = centralized.n_states(J, cfg["observation"]["joint_bins"])
    A_c = centralized.n_actions(J, A)
    entries, nbytes = S_c * A_c, table_bytes(cfg)
    if nbytes > MAX_Q_TABLE_BYTES:
        lenient = " (x2: lenient temperatures)" if cfg["agent"]["learner"] == "lenient" else ""
        raise ConfigError(
            f"{source}: agent.architecture = \"centralized\" needs one float32 table of {S_c:,} states "
            f"x {A_c:,} joint actions = {entries:.4g} entries, {nbytes:.4g} bytes "
            f"({nbytes / 2**30:.3g} GiB){lenient}; allowed: at most {MAX_Q_TABLE_BYTES / 2**30:.3g} GiB "
            f"per run (fewer joints, observation.joint_bins or actions.increments; or "
            f"agent.architecture = \"per_joint\": {J * observations.n_states(cfg['observation']['joint_bins']) * A:,} entries)")


# -- numerics ---------------------------------------------------------------------

def max_reach(cfg: dict) -> float:
    """An upper bound on the end effector's distance from the base."""
    r = cfg["robot"]
    if r["name"] == "scara":
        return sum(robots.SCARA_LINK_LENGTHS) + r["d4_max"]
    if r["lengths"] is not None:
        return float(sum(r["lengths"]))
    # planar_chain's default lengths give every chain the paper arm's reach.
    return float(sum(robots.PLANAR_3LINK_LENGTHS))


def max_distance(cfg: dict) -> float:
    """An upper bound on the distance d of the end effector to any goal:
    the reach plus the largest goal norm."""
    e, reach = cfg["env"], max_reach(cfg)
    if e["goal"] == "joints":
        goal = reach
        if cfg["robot"]["name"] == "scara":
            # A goal box may put the prismatic d4 beyond its limits.
            ends = [abs(float(np.broadcast_to(e[k], (4,))[3])) for k in ("goal_q_low", "goal_q_high")
                    if e[k] is not None]
            goal = sum(robots.SCARA_LINK_LENGTHS) + max(ends + [cfg["robot"]["d4_max"]])
    else:
        z = reach if e["goal_z"] == "home" else abs(e["goal_z"])
        goal = math.hypot(max(abs(e["goal_r_low"]), abs(e["goal_r_high"])), z)
    return reach + goal


def max_abs_reward(cfg: dict) -> float:
    """An upper bound on |r| of any transition, eq. (4)/(5) evaluated with
    :func:`max_distance` and the saturation of :func:`rewards.safe_power`."""
    rw = cfg["reward"]
    kind = rw["kind"]
    if kind == "discrete":
        return max(abs(rw["goal_value"]), abs(rw["step_value"]), abs(rw["fail_value"])) + _shaping_bound(cfg)
    pick = lambda k, fallback: rw[k] if rw[k] is not None else rw[fallback]
    goal = pick("goal_beta", "beta")  # beta / (1 + d^n) <= beta
    beta, n = pick("step_beta", "beta"), pick("step_n", "n")
    d = max(max_distance(cfg), 1.0)  # d^n <= max(d_max, 1)^n for n >= 0
    log2_mag = min(math.log2(beta) + n * math.log2(d), rewards.LOG2_MAX_MAGNITUDE)
    step = 2.0 ** log2_mag + rw["epsilon"]
    if kind == "authors":
        # Joint angles stay in [-pi, pi]: |angle| <= 180 degrees.
        step *= max(1.0, rw["elbow_offset"] + rw["elbow_gain"] * 180.0)
    return max(goal, step) + _shaping_bound(cfg)


def _shaping_bound(cfg: dict) -> float:
    """|gamma_s Phi(d') - Phi(d)| <= (1 + gamma_s) max |Phi| (0 unless
    reward.shaping), with the saturation of :func:`rewards.safe_power`."""
    rw = cfg["reward"]
    if not rw["shaping"]:
        return 0.0
    d = max(max_distance(cfg), 1.0)
    log2_mag = min(math.log2(rw["shaping_beta"]) + rw["shaping_n"] * math.log2(d), rewards.LOG2_MAX_MAGNITUDE)
    return 2.0 * 2.0 ** log2_mag


def q_value_bound(cfg: dict) -> float:
    r"""An upper bound on |Q| over a run.

    One TD update gives Q' = (1 - a) Q + a (r + g Q_next) with a <= 1, so
    the largest |Q| of a table, M, grows by at most a R per update, and not
    past R / (1 - g) when g < 1:

    .. math:: M_T \le \min(|q_0| + a R T,\ \max(|q_0|, R / (1 - g)))

    with T = episodes x max_steps updates per table. With g = 1 and
    bootstrapping at truncation, Q can keep growing across episodes, so the
    bound is not one episode's return.
    """
    ag = cfg["agent"]
    R = max_abs_reward(cfg)
    alpha = max(ag["alpha"], ag["alpha_min"],
                ag["alpha_neg"] if ag["learner"] in ("hysteretic", "hysteretic_q") else 0.0)
    T = cfg["experiment"]["episodes"] * cfg["env"]["max_steps"]
    q0 = abs(ag["q_init"])
    bound = q0 + alpha * R * T
    if ag["gamma"] < 1:
        bound = min(bound, max(q0, R / (1 - ag["gamma"])))
    return bound


def check_numerics(cfg: dict, source: str = "config"):
    """Refuses a config whose float32 arithmetic could overflow.

    Checks that distances stay finite when squared, that joint increments
    are finite, that an episode's return stays finite, and that the TD error
    r + g Q' - Q, at most R + 2 M with M from :func:`q_value_bound`, stays
    below float32's maximum with a factor 2 to spare. So no inf, and no NaN
    from inf - inf, can enter a Q table.

    Raises:
      ConfigError: naming the keys that set the offending magnitude.
    """
    d = max_distance(cfg)
    if d > MAX_DISTANCE:
        raise ConfigError(f"{source}: distances up to {d:.3g} (robot reach plus env.goal_r_high / "
                          f"env.goal_z) overflow float32 when squared; allowed: at most {MAX_DISTANCE:.0e}")
    inc = max(abs(x) for x in np.atleast_1d(cfg["actions"]["increments"]))
    step = max(np.atleast_1d(cfg["actions"]["step"]))
    if inc * step > F32_MAX / 2:
        raise ConfigError(f"{source}: actions.increments x actions.step reaches {inc * step:.3g}, "
                          f"beyond float32; allowed: at most {F32_MAX / 2:.3g}")
    limit = F32_MAX / 2
    rw = cfg["reward"]
    kind = rw["kind"]
    step_beta = rw["step_beta"] if rw["step_beta"] is not None else rw["beta"]
    if kind != "discrete" and step_beta > 2.0**rewards.LOG2_MAX_MAGNITUDE:
        # safe_power clips beta * d^n there: a larger beta would be clipped at every distance.
        key = "reward.step_beta" if rw["step_beta"] is not None else "reward.beta"
        raise ConfigError(f"{source}: {key} is {step_beta:.3g}; eq. (5) saturates at 2**115 = "
                          f"{2.0**rewards.LOG2_MAX_MAGNITUDE:.3g}; allowed: at most that")
    R = max_abs_reward(cfg)
    keys = ("reward.goal_value/step_value/fail_value" if kind == "discrete" else
            "reward.beta (goal_beta, step_beta), reward.n (step_n), reward.epsilon"
            + (", reward.elbow_offset/elbow_gain" if kind == "authors" else ""))
    if R > limit:
        raise ConfigError(f"{source}: rewards could reach {R:.3g} ({keys}), beyond float32's {F32_MAX:.3g}")
    ret = R * cfg["env"]["max_steps"]
    if ret > limit:
        raise ConfigError(f"{source}: an episode's return could reach {ret:.3g} (rewards up to {R:.3g} "
                          f"from {keys}, times env.max_steps), beyond float32's {F32_MAX:.3g}")
    M = q_value_bound(cfg)
    if R + 2 * M > limit:
        raise ConfigError(f"{source}: Q values could reach {M:.3g} (rewards up to {R:.3g} from {keys}, "
                          f"over experiment.episodes x env.max_steps updates at agent.alpha, "
                          f"with agent.gamma = {cfg['agent']['gamma']} and agent.q_init), beyond "
                          f"float32's {F32_MAX:.3g}: lower one of them or set agent.gamma < 1")


def load(path) -> dict:
    """Reads and validates a TOML config file.

    Raises:
      ConfigError: the file is missing, unreadable, not TOML, or invalid.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such config file")
    try:
        text = path.read_text(encoding="utf-8")
        raw = tomllib.loads(text)
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: not valid TOML: {_one_line(err)}") from None
    except OSError as err:
        raise ConfigError(f"{path}: cannot read: {err.strerror or err}") from None
    return validate(raw, str(path))


def _one_line(err) -> str:
    return " ".join(str(err).split())


def set_value(cfg: dict, dotted: str, value, source: str = "override") -> dict:
    """A copy of ``cfg`` with ``section.key`` set to ``value`` (validated)."""
    field = field_of(dotted, source)
    section, key = dotted.split(".")
    raw = {s: dict(v) for s, v in cfg.items() if s != "sweep"}
    raw[section][key] = _coerce(field, value, f"{source}: {dotted}")
    out = validate(raw, source)
    if "sweep" in cfg:
        out["sweep"] = cfg["sweep"]
        # A swept key is overridden by every setting, which then stay as
        # checked; any other key changes every setting, so check them again.
        from dmarl_jax.grid import swept_keys  # noqa: PLC0415 (avoids a cycle)
        if dotted not in swept_keys(cfg["sweep"]):
            check_settings(out, source)
    return out


def with_overrides(cfg: dict, overrides: dict, source: str = "override") -> dict:
    """A copy of ``cfg`` with every ``section.key`` of ``overrides`` set at
    once, then validated (so per-joint lists may change with the robot)."""
    raw = {s: dict(v) for s, v in cfg.items() if s != "sweep"}
    for dotted, value in overrides.items():
        field = field_of(dotted, source)
        section, key = dotted.split(".")
        raw[section][key] = _coerce(field, value, f"{source}: {dotted}")
    out = validate(raw, source)
    if "sweep" in cfg:
        out["sweep"] = cfg["sweep"]
    return out


def parse_value(text: str):
    """Parses the value of a ``--set key=value`` as a TOML value, falling back
    to a bare string (so ``--set robot.name=scara`` works)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


# -- from config to spec and params --------------------------------------------

def n_joints(cfg: dict) -> int:
    r = cfg["robot"]
    if r["name"] == "scara":
        return 4
    if r["name"] == "planar_3link":
        return 3
    return r["n_links"]


def make_robot(cfg: dict) -> robots.Robot:
    r = cfg["robot"]
    continuous = r["joints"] == "continuous"
    if r["name"] == "scara":
        return robots.scara(d4_max=r["d4_max"])
    if r["name"] == "planar_3link":
        lengths = r["lengths"] or robots.PLANAR_3LINK_LENGTHS
        return robots.planar_chain(3, lengths, continuous=continuous)
    return robots.planar_chain(r["n_links"], r["lengths"], continuous=continuous)


def train_spec(cfg: dict, trace_episodes=(), return_q=False) -> TrainSpec:
    """The static part of a config."""
    J = n_joints(cfg)
    env_spec = EnvSpec(
        n_joints=J,
        n_actions=len(np.atleast_1d(cfg["actions"]["increments"])),
        n_bins=cfg["observation"]["joint_bins"],
        angle_mode=cfg["observation"]["angle"],
        goal_mode=cfg["env"]["goal"],
        first_quadrant=cfg["env"]["first_quadrant"],
        start=cfg["env"]["start"],
        reward_kind=cfg["reward"]["kind"],
        elbow_joint=cfg["reward"]["elbow_joint"],
        max_steps=cfg["env"]["max_steps"],
    )
    return TrainSpec(env=env_spec, episodes=cfg["experiment"]["episodes"],
                     learner=cfg["agent"]["learner"], trace_episodes=tuple(trace_episodes),
                     return_q=return_q, architecture=cfg["agent"]["architecture"],
                     shaping=cfg["reward"]["shaping"])


def static_key(cfg: dict) -> tuple:
    """Everything static in a config (settings with equal keys share one
    compiled program)."""
    items = []
    for section, fields in SCHEMA.items():
        for key, f in fields.items():
            shapes = f.static and (section != "experiment" or key == "episodes")
            if shapes:
                v = cfg[section][key]
                items.append((f"{section}.{key}", tuple(v) if isinstance(v, list) else v))
    if cfg["robot"]["name"] != "planar_chain":
        items = [(k, v) for k, v in items if k != "robot.n_links"]
    return tuple(items)


def _per_joint(value, J):
    arr = np.asarray(value, np.float32)
    return jnp.asarray(np.broadcast_to(arr, (J,)).copy())


def params(cfg: dict) -> Params:
    """The traced part of a config, as float32 arrays."""
    robot = make_robot(cfg)
    J = robot.n_joints
    e, rw, ag = cfg["env"], cfg["reward"], cfg["agent"]
    f32 = lambda x: jnp.asarray(x, jnp.float32)
    lo = robot.lower if e["goal_q_low"] is None else _per_joint(e["goal_q_low"], J)
    hi = robot.upper if e["goal_q_high"] is None else _per_joint(e["goal_q_high"], J)
    goal_z = position_single(robot, robot.home)[2] if e["goal_z"] == "home" else f32(e["goal_z"])
    pick = lambda k, fallback: rw[k] if rw[k] is not None else rw[fallback]
    reward = RewardParams(
        goal_beta=f32(pick("goal_beta", "beta")), goal_n=f32(pick("goal_n", "n")),
        step_beta=f32(pick("step_beta", "beta")), step_n=f32(pick("step_n", "n")),
        step_eps=f32(rw["epsilon"]), elbow_offset=f32(rw["elbow_offset"]),
        elbow_gain=f32(rw["elbow_gain"]), goal_value=f32(rw["goal_value"]),
        step_value=f32(rw["step_value"]), fail_value=f32(rw["fail_value"]),
        shaping_beta=f32(rw["shaping_beta"]), shaping_n=f32(rw["shaping_n"]),
        shaping_gamma=f32(ag["gamma"] if rw["shaping_gamma"] is None else rw["shaping_gamma"]),
    )
    env_params = EnvParams(
        robot=robot,
        increments=jnp.asarray(np.atleast_1d(cfg["actions"]["increments"]).astype(np.float32)),
        step_size=_per_joint(cfg["actions"]["step"], J),
        tolerance=f32(e["tolerance"]), dead_zone=f32(cfg["observation"]["dead_zone"]),
        goal_q_low=lo, goal_q_high=hi,
        goal_r_low=f32(e["goal_r_low"]), goal_r_high=f32(e["goal_r_high"]),
        goal_phi_low=f32(e["goal_phi_low"]), goal_phi_high=f32(e["goal_phi_high"]),
        goal_z=f32(goal_z), reward=reward,
    )
    agent = AgentParams(
        alpha=f32(ag["alpha"]), alpha_decay=f32(ag["alpha_decay"]), alpha_min=f32(ag["alpha_min"]),
        alpha_neg=f32(ag["alpha_neg"]), gamma=f32(ag["gamma"]), epsilon=f32(ag["epsilon"]),
        epsilon_decay=f32(ag["epsilon_decay"]), epsilon_min=f32(ag["epsilon_min"]),
        q_init=f32(ag["q_init"]), lenient_k=f32(ag["lenient_k"]),
        lenient_decay=f32(ag["lenient_decay"]), lenient_t0=f32(ag["lenient_t0"]),
    )
    return Params(env=env_params, agent=agent)


def dumps(cfg: dict) -> str:
    """The config as TOML text (every key, defaults included); ``validate``
    of its parse gives ``cfg`` back."""
    lines = []
    for section, body in cfg.items():
        if section == "sweep":
            continue
        lines.append(f"[{section}]")
        for key, value in body.items():
            if value is None:
                continue
            lines.append(f"{key} = {_toml_value(value)}")
        lines.append("")
    if "sweep" in cfg:
        from dmarl_jax.grid import dumps_sweep  # noqa: PLC0415
        lines.append(dumps_sweep(cfg["sweep"]))
    return "\n".join(lines)


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return str(v)
