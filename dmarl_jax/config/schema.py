"""The config schema: every key of a TOML config, its type, default, range
and documentation (raw TOML values are coerced to them in
:mod:`dmarl_jax.config.values`).

Declarative: no arrays and no JAX code here. The choices of static keys
that a lower layer implements (robots, reward kinds, goal and start modes,
angle modes, learners, architectures, convergence definitions) are that
layer's own name lists, and the keys a reward kind or a learner adds are
declared in its own module (:class:`dmarl_jax.core.registry.Param`:
default, bounds, doc; :func:`declared` makes them Fields); everything else
a config must satisfy is checked in :mod:`dmarl_jax.config.checks`.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import math
from collections.abc import Callable
from typing import Any

from dmarl_jax.agents import architectures, learners, params as agent_params
from dmarl_jax.agents.base import TIE_BREAKS
from dmarl_jax.core import convergence, env as env_mod, observations, rewards, robots, spaces
from dmarl_jax.core.registry import Param


class ConfigError(ValueError):
    """A config is invalid; the message names the source, the key and what is
    allowed, on one line."""


@dataclasses.dataclass(frozen=True)
class Field:
    """One config key.

    kind: ``int``, ``ints`` (an integer or a list of integers), ``float``,
    ``bool``, ``str``, ``floats`` (a number or a list of numbers),
    ``floats_or_none``, ``float_or_home``.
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


def declared(p: Param) -> Field:
    """The Field of a key a value declares (a reward kind, a learner)."""
    bounded = p.low != -math.inf or p.high != math.inf
    return _f(p.kind, p.default, p.doc, p.static, rng=_rng(p.low, p.high, p.low_open, p.high_open) if bounded else None)


INF = math.inf
POS = _rng(0, INF, lo_open=True)
NONNEG = _rng(0, INF)
UNIT_OPEN0 = _rng(0, 1, lo_open=True)
UNIT = _rng(0, 1)

SCHEMA: dict[str, dict[str, Field]] = {
    "experiment": {
        "name": _f("str", "run", "label of the experiment in tables and folders", static=True),
        "seed": _f(
            "int", 0, "base seed; each (setting, restart) folds in its own index", static=True, rng=_rng(0, 2**31 - 1)
        ),
        "restarts": _f("int", 30, "independent runs per setting", static=True, rng=_rng(1, 10**7)),
        "episodes": _f("int", 100, "episodes per run", static=True, rng=_rng(1, 10**6)),
    },
    "robot": {
        "name": _f("str", "planar_3link", "robot model", static=True, choices=tuple(robots.ROBOTS)),
        "n_links": _f("int", 3, "links of planar_chain", static=True, rng=_rng(1, 64)),
        "lengths": _f("floats_or_none", None, "link lengths of a planar robot (default: paper Table 1)"),
        "joints": _f(
            "str",
            "continuous",
            "revolute joints of a planar or dh robot wrap (continuous) or clip to their limits",
            static=True,
            choices=("continuous", "clipped"),
        ),
        "d4_max": _f("float", 2.0, "SCARA prismatic range [0, d4_max]", rng=POS),
        "joint_types": _f(
            "str", None, 'dh: one character per joint, "R" revolute or "P" prismatic, e.g. "RRRP"', static=True
        ),
        "a": _f("floats_or_none", None, "dh: link lengths a_i along x_i"),
        "alpha": _f("floats_or_none", None, "dh: link twists alpha_i about x_i (rad)"),
        "d": _f("floats_or_none", None, "dh: offsets d_i along z_{i-1} (a prismatic joint's variable adds to it)"),
        "theta": _f(
            "floats_or_none", None, "dh: offsets theta_i about z_{i-1} (rad; a revolute joint's variable adds to it)"
        ),
        "lower": _f("floats_or_none", None, "dh: lower joint limits (default -pi, or 0 for prismatic joints)"),
        "upper": _f("floats_or_none", None, "dh: upper joint limits (default pi, or 1 for prismatic joints)"),
        "home": _f("floats_or_none", None, "dh: the pose every episode starts from (default 0 within the limits)"),
        "tool": _f(
            "floats_or_none",
            None,
            "puma560, dh: a tool point (x, y, z) in the last link's frame (default: none, the last frame's origin)",
        ),
    },
    "env": {
        "max_steps": _f("int", 400, "step limit of an episode (truncation)", static=True, rng=_rng(1, 10**7)),
        "tolerance": _f("float", 1.0, "goal reached when distance <= tolerance", rng=POS),
        "start": _f("str", "home", "episode start pose", static=True, choices=env_mod.START_MODES),
        "goal": _f("str", "joints", "goal sampling", static=True, choices=env_mod.GOAL_MODES),
        "kinematics": _f(
            "str",
            "exact",
            "exact: positions from sin/cos of the joints; rotated: each joint's "
            "(cos, sin) carried and turned by its increment (faster, within rounding)",
            static=True,
            choices=env_mod.KINEMATICS,
        ),
        "goal_q_low": _f(
            "floats_or_none", None, "joints and pose goals: lower corner of the sampled box (default: limits)"
        ),
        "goal_q_high": _f("floats_or_none", None, "joints and pose goals: upper corner (default: limits)"),
        "angle_tolerance": _f(
            "float",
            0.2,
            "pose goals: reached also needs the rotation angle between tool and goal frames <= this (rad; "
            "0 would ask for an exact rotation, which float32 kinematics almost never give)",
            rng=_rng(0, math.pi, lo_open=True),
        ),
        "angle_scale": _f(
            "float",
            0.1,
            "pose goals: rho, length per rad, in the distance sqrt(d^2 + (rho angle)^2) the reward reads",
            rng=POS,
        ),
        "goal_r_low": _f("float", 20.0, "annulus goals: inner radius", rng=NONNEG),
        "goal_r_high": _f("float", 38.0, "annulus goals: outer radius", rng=NONNEG),
        "goal_phi_low": _f("float", -math.pi, "annulus goals: lowest angle (rad)"),
        "goal_phi_high": _f("float", math.pi, "annulus goals: highest angle (rad)"),
        "first_quadrant": _f("bool", False, "annulus goals: take |x|, |y| (authors' code)", static=True),
        "goal_z": _f("float_or_home", "home", "annulus goals: z, or 'home' for the tool z at home"),
    },
    "observation": {
        "kind": _f(
            "str",
            "indices",
            "indices: each agent's state index (the tabular learners'); continuous: a "
            "float32 vector of the joints' cos and sin and the tool and goal positions (function "
            "approximators: dmarl_jax.make, the PPO baseline)",
            static=True,
            choices=observations.KINDS,
        ),
        "joint_bins": _f(
            "ints",
            0,
            "joint-angle bins per agent (one count, or one per joint); 0 = goal index only",
            static=True,
            rng=_rng(0, 4096),
        ),
        "angle": _f("str", "relative", "binned joint feature", static=True, choices=observations.ANGLE_MODES),
        "dead_zone": _f("float", 0.0, "half-width of the zero band of the goal index", rng=NONNEG),
    },
    "actions": {
        "increments": _f("floats", [-2.0, -1.0, 0.0, 1.0, 2.0], "action multipliers (count is static)", static=True),
        "step": _f("floats", 0.01, "increment unit, one number or one per joint", rng=POS),
        "space": _f(
            "str",
            "multidiscrete",
            "the env's action: multidiscrete, one increment per joint (the tabular learners', the PPO "
            "baseline's); discrete, one of the A**J joint actions, joint 0 the least significant digit in "
            "base A (single-agent code through dmarl_jax.make; at most 2**20)",
            static=True,
            choices=spaces.ACTION_SPACES,
        ),
    },
    "reward": {
        "kind": _f(
            "str", "continuous", "reward function (dmarl_jax/core/rewards/)", static=True, choices=rewards.NAMES
        ),
        # Every kind's own keys, as its module declares them.
        **{key: declared(p) for key, p in rewards.PARAMS.items()},
        "elbow_joint": _f(
            "int",
            1,
            "joint whose angle a reward reads (the authors kind penalises it when negative)",
            static=True,
            rng=_rng(0, 63),
        ),
        "shaping": _f(
            "bool",
            False,
            "add potential-based progress shaping gamma_s Phi(d') - Phi(d), "
            "Phi = -shaping_beta d^shaping_n (Ng et al. 1999)",
            static=True,
        ),
        "shaping_beta": _f("float", 1.0, "shaping: scale of the potential", rng=POS),
        "shaping_n": _f("float", 1.0, "shaping: exponent of the potential", rng=_rng(0, 64)),
        "shaping_gamma": _f("float", None, "shaping: gamma_s (default: agent.gamma, policy-invariant)", rng=UNIT),
    },
    "agent": {
        "learner": _f("str", "sarsa", "TD learner (dmarl_jax/agents/learners/)", static=True, choices=learners.NAMES),
        "architecture": _f(
            "str",
            "per_joint",
            "one agent per joint (paper) or one centralized agent "
            "over the product state and joint action (dmarl_jax/agents/architectures/)",
            static=True,
            choices=architectures.NAMES,
        ),
        "tie_break": _f(
            "str",
            "random",
            "equal maximal Q values: a random one (default) or the first action (MATLAB's max, authors' code)",
            static=True,
            choices=TIE_BREAKS,
        ),
        "bootstrap_terminal": _f(
            "bool",
            False,
            "the TD target at a reached goal adds gamma Q(s', a') "
            "(authors' code); default: a termination does not bootstrap",
            static=True,
        ),
        # alpha, gamma, epsilon, ... and every learner's own keys, as the
        # agents layer and each learner's module declare them.
        **{key: declared(p) for key, p in agent_params.PARAMS.items()},
    },
    "metrics": {
        "definition": _f(
            "str",
            convergence.DEFAULT_DEFINITION,
            "headline episodes-to-convergence definition (dmarl_jax/core/convergence.py)",
            static=True,
            choices=tuple(convergence.DEFINITIONS),
        ),
    },
}

SECTIONS = tuple(SCHEMA) + ("sweep",)


def short(value, limit: int = 60) -> str:
    """repr of a value, cut to ``limit`` characters (a 400-digit integer
    should not fill the terminal)."""
    try:
        text = repr(value)
    except ValueError:  # an integer past Python's int-to-string digit limit
        if isinstance(value, int):
            return f"an integer of about {int(value.bit_length() * math.log10(2)) + 1:,} digits"
        return f"a {type(value).__name__} holding an integer too long to show"
    return text if len(text) <= limit else text[: limit - 3] + "..."


def suggest(name, options) -> str:
    """A did-you-mean hint for a misspelt name, or ''."""
    close = difflib.get_close_matches(name, list(options), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def field_of(dotted: str, source: str = "config") -> Field:
    """The schema Field of ``section.key``, with a did-you-mean error."""
    if not isinstance(dotted, str) or dotted.count(".") != 1:
        raise ConfigError(f"{source}: {dotted!r} must be written section.key, e.g. agent.alpha")
    section, key = dotted.split(".")
    if section not in SCHEMA:
        raise ConfigError(
            f"{source}: unknown section [{section}]{suggest(section, SCHEMA)}; allowed: {', '.join(SCHEMA)}"
        )
    if key not in SCHEMA[section]:
        raise ConfigError(
            f"{source}: unknown key {section}.{key}{suggest(key, SCHEMA[section])}; "
            f"allowed: {', '.join(SCHEMA[section])}"
        )
    return SCHEMA[section][key]


def defaults() -> dict:
    """The full config with every default (a fresh dict)."""
    return {s: {k: copy.deepcopy(f.default) for k, f in fields.items()} for s, fields in SCHEMA.items()}
