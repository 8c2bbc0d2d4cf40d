"""Experiment configs: a TOML schema, validation, and the map to the static
TrainSpec and the traced Params of a run."""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
import tomllib
from pathlib import Path
from typing import Any, Callable

import numpy as np
import jax.numpy as jnp

from dmarl_jax import agents, env as env_mod, observations, rewards, robots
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
    },
    "agent": {
        "learner": _f("str", "sarsa", "TD learner", static=True, choices=agents.LEARNERS),
        "alpha": _f("float", 0.3, "learning rate", rng=UNIT_OPEN0),
        "alpha_decay": _f("float", 1.0, "alpha multiplied by this per episode", rng=UNIT_OPEN0),
        "alpha_min": _f("float", 0.0, "floor of the alpha schedule", rng=UNIT),
        "alpha_neg": _f("float", 0.03, "hysteretic: learning rate of negative TD errors", rng=UNIT_OPEN0),
        "gamma": _f("float", 1.0, "discount", rng=UNIT),
        "epsilon": _f("float", 0.01, "exploration probability", rng=UNIT),
        "epsilon_decay": _f("float", 0.99, "epsilon multiplied by this per episode", rng=UNIT_OPEN0),
        "epsilon_min": _f("float", 0.0, "floor of the epsilon schedule", rng=UNIT),
        "q_init": _f("float", 0.0, "initial Q value"),
    },
    "metrics": {
        "definition": _f("str", "sustained_success", "headline episodes-to-convergence definition",
                         static=True),
    },
}

SECTIONS = tuple(SCHEMA) + ("sweep",)


def _suggest(name, options):
    close = difflib.get_close_matches(name, list(options), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _coerce(field: Field, value, where: str):
    def fail(expect):
        raise ConfigError(f"{where}: expected {expect}, got {value!r}")

    def number(x):
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            fail("a number")
        if not math.isfinite(x):
            fail("a finite number")
        return float(x)

    k = field.kind
    if value is None and field.default is None:
        return None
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
        v = value if value == "home" else number(value)
    else:  # pragma: no cover - schema bug
        raise AssertionError(k)
    if field.choices and v not in field.choices:
        raise ConfigError(f"{where}: {v!r} is not allowed; allowed: {field.allowed}{_suggest(str(v), field.choices)}")
    if field.check is not None:
        vals = v if isinstance(v, list) else [v]
        for x in vals:
            if isinstance(x, (int, float)) and not field.check(x):
                raise ConfigError(f"{where}: {x!r} is out of range; allowed: {field.allowed}")
    return v


def field_of(dotted: str, source: str = "config") -> Field:
    """The schema Field of ``section.key``, with a did-you-mean error."""
    if dotted.count(".") != 1:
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

    Returns:
      a dict with every section of :data:`SCHEMA` (and ``sweep`` if given).
    Raises:
      ConfigError: one line naming ``source``, the key and what is allowed.
    """
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: a config must be a table of sections")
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
    if "sweep" in raw:
        from dmarl_jax.grid import validate_sweep  # noqa: PLC0415 (avoids a cycle)
        out["sweep"] = validate_sweep(raw["sweep"], source)
    _check_consistency(out, source)
    return out


def _check_consistency(cfg: dict, source: str):
    r, e = cfg["robot"], cfg["env"]
    J = n_joints(cfg)
    for key in ("goal_q_low", "goal_q_high"):
        v = e[key]
        if isinstance(v, list) and len(v) != J:
            raise ConfigError(f"{source}: env.{key} has {len(v)} entries; the robot has {J} joints")
    step = cfg["actions"]["step"]
    if isinstance(step, list) and len(step) != J:
        raise ConfigError(f"{source}: actions.step has {len(step)} entries; the robot has {J} joints")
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
    from dmarl_jax.metrics import DEFINITIONS  # noqa: PLC0415
    d = cfg["metrics"]["definition"]
    if d not in DEFINITIONS:
        raise ConfigError(f"{source}: metrics.definition {d!r} is not allowed; allowed: "
                          f"{' | '.join(DEFINITIONS)}{_suggest(d, DEFINITIONS)}")


def load(path) -> dict:
    """Reads and validates a TOML config file."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such config file")
    try:
        raw = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: not valid TOML: {err}") from None
    return validate(raw, str(path))


def set_value(cfg: dict, dotted: str, value, source: str = "override") -> dict:
    """A copy of ``cfg`` with ``section.key`` set to ``value`` (validated)."""
    field = field_of(dotted, source)
    section, key = dotted.split(".")
    raw = {s: dict(v) for s, v in cfg.items() if s != "sweep"}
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
                     return_q=return_q)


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
        q_init=f32(ag["q_init"]),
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
