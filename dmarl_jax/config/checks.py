"""What a config must satisfy beyond each key's own type and range: the
keys agree with each other and with the robot, the sizes fit (steps per
run, table bytes, total steps), float32 cannot overflow (a bound on
rewards and Q values), and annulus goals lie within the robot's reach;
every setting of a sweep likewise.
:func:`validate` is the entry point: raw TOML dict in, complete config out,
or one ConfigError before any work starts."""

from __future__ import annotations

import functools
import math
import re
import time
from collections.abc import Callable

import numpy as np

from dmarl_jax.agents import architectures, learners
from dmarl_jax.config import build, grids
from dmarl_jax.config.schema import F32_MAX, SCHEMA, ConfigError, coerce_sections, short
from dmarl_jax.core import reward_base, rewards, robots

# Per-config sanity limits (grids.py limits the number of settings, the
# engine's plan the memory of whole batches).
MAX_TOTAL_STEPS = 10**12  # settings x restarts x episodes x max_steps
MAX_RUN_STEPS = 2**31 - 2  # a run's int32 step counter n and draw index n + 1
MAX_Q_TABLE_BYTES = 2**30  # the float32 tables of one run
# Distances are squared in float32: sqrt(F32_MAX) is about 1.8e19.
MAX_DISTANCE = 1e18
# Experiment names become file names in the results folder.
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")
# The engine reads these from the base config only, and stacks every
# setting's results into [settings, restarts, episodes] arrays.
_UNSWEEPABLE = "experiment"
#: A progress callback: called with one line of text.
Progress = Callable[[str], None]
#: A sweep's check reports progress once it has run this long (seconds),
#: then at most this often.
PROGRESS_AFTER_S = 3.0
PROGRESS_EVERY_S = 10.0
#: The keys whose values :func:`check_settings` checks for a whole column
#: of settings at once: the traced scalars that no check of a config's
#: structure (:func:`check_structure`, :func:`check_sizes`) reads. Every
#: other swept key splits the settings into groups, each checked once.
COLUMN_KEYS = frozenset(
    f"{section}.{key}"
    for section, fields in SCHEMA.items()
    for key, f in fields.items()
    if not f.static and section != "robot" and f.kind in ("float", "floats", "float_or_home")
)
# Relative slack of the column check on bounds computed with logarithms
# and powers (numpy's vector and scalar results may differ in the last
# bits); a setting within it of a limit is checked again on its own.
_SLACK = 1e-9


def validate(raw: dict, source: str = "config", progress: Progress | None = None) -> dict:
    """Checks a raw config dict and fills defaults.

    Besides each key's type and range (finite, within float32), it checks
    what would make a run fail or silently go wrong later: per-joint lists
    against the robot, sizes (steps per run, Q-table bytes, total steps),
    a bound on the Q values against float32 overflow
    (:func:`check_numerics`) and annulus goals out of the robot's reach
    (:func:`check_goal_reach`). With a ``[sweep]``, every setting is checked
    the same way (:func:`check_settings`) before any work starts.

    Args:
      raw: the config as TOML reads it.
      source: names the config in messages (its path, say).
      progress: called with a line of text while a large sweep is checked
        (see :func:`check_settings`); default silent.

    Returns:
      a dict with every section of the schema (and ``sweep`` if given).
    Raises:
      ConfigError: one line naming ``source``, the key and what is allowed.
    """
    out = coerce_sections(raw, source)
    check_consistency(out, source)
    if "sweep" in raw:
        out["sweep"] = grids.validate_sweep(raw["sweep"], source)
        check_settings(out, source, progress)
    return out


def check_settings(cfg: dict, source: str = "config", progress: Progress | None = None):
    """Checks every setting of ``cfg["sweep"]`` as a merged config, as
    :func:`validate` does for the config itself, and the steps the whole
    sweep asks for; call it again after changing a sweep by other means.

    The error is that of the first setting that fails, as checking the
    settings one by one in order would give, but the work is done once
    per group of settings that agree in every swept key outside
    :data:`COLUMN_KEYS` (the structure: robot, sizes, ...), and for the
    column keys' values with array arithmetic over the group; a setting
    the arrays flag is then checked on its own, which gives its message.

    Args:
      cfg: a validated config with a ``sweep``.
      source: names the config in messages.
      progress: called with a line of text once the check has run
        :data:`PROGRESS_AFTER_S` seconds, then every
        :data:`PROGRESS_EVERY_S`; default silent.

    Raises:
      ConfigError: naming the setting's index and values.
    """
    for dotted in grids.swept_keys(cfg.get("sweep")):
        if dotted.split(".")[0] == _UNSWEEPABLE:
            raise ConfigError(
                f"{source}: sweep over {dotted}: [experiment] keys (name, seed, restarts, "
                f"episodes) are shared by every setting and cannot be swept; "
                f"use one config per value"
            )
    base = {s: v for s, v in cfg.items() if s != "sweep"}
    overrides = grids.expand(cfg)
    report = Reporter(progress, f"{source}: checking {len(overrides):,} sweep settings")
    columns = _columns(base, overrides, grids.swept_keys(cfg.get("sweep")))
    groups = _groups(overrides, [k for k in grids.swept_keys(cfg.get("sweep")) if k not in columns], report)
    steps = np.empty(len(overrides), np.int64)
    flagged: list[int] = []
    done = 0
    for idx in groups:
        rep = _merged(base, overrides[idx[0]])
        steps[idx] = min(_steps_requested(rep), MAX_TOTAL_STEPS + 1)
        if not _structure_ok(rep):
            flagged.append(int(idx[0]))
        else:
            may_fail = _values_may_fail(_merged(rep, {k: col[idx] for k, col in columns.items()}))
            flagged.extend(idx[np.broadcast_to(may_fail, idx.shape)].tolist())
        done += len(idx)
        report(f"{done:,} done")
    over = np.flatnonzero(np.cumsum(steps) > MAX_TOTAL_STEPS)  # exact: at most 10^6 x (10^12 + 1)
    first_over = int(over[0]) if len(over) else len(overrides)
    for i in sorted(flagged):
        if i > first_over:
            break
        text = ", ".join(f"{k}={short(v, 40)}" for k, v in overrides[i].items())
        check_consistency(_merged(base, overrides[i]), f"{source}: sweep setting {i} ({text})")
    report(f"all {len(overrides):,} done", last=True)
    if len(over):
        raise ConfigError(
            f"{source}: the sweep asks for more than {MAX_TOTAL_STEPS:.0e} environment "
            f"steps (settings x experiment.restarts x experiment.episodes x "
            f"env.max_steps; {grids.count(cfg):,} settings); allowed: at most "
            f"{MAX_TOTAL_STEPS:.0e}"
        )


class Reporter:
    """Calls ``progress`` with ``prefix: text (N s)`` once
    :data:`PROGRESS_AFTER_S` have passed, then every
    :data:`PROGRESS_EVERY_S`, and a last time if it ever did."""

    def __init__(self, progress: Progress | None, prefix: str):
        self.progress, self.prefix = progress, prefix
        self.start = time.monotonic()
        self.last: float | None = None

    def __call__(self, text: str, last: bool = False):
        if self.progress is None:
            return
        now = time.monotonic()
        due = now - self.start >= PROGRESS_AFTER_S and (self.last is None or now - self.last >= PROGRESS_EVERY_S)
        if due or (last and self.last is not None):
            self.last = now
            self.progress(f"{self.prefix}: {text} ({now - self.start:.0f} s)")


def _merged(base: dict, overrides: dict) -> dict:
    """``base`` with ``section.key`` overrides (new section dicts, values shared)."""
    out = {s: dict(v) for s, v in base.items()}
    for dotted, value in overrides.items():
        section, key = dotted.split(".")
        out[section][key] = value
    return out


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _columns(base: dict, overrides: list, swept: list) -> dict:
    """{key: float64 [settings]} of the swept :data:`COLUMN_KEYS` whose
    value is a number in every setting (the base's where one is not set)."""
    out = {}
    for dotted in swept:
        if dotted not in COLUMN_KEYS:
            continue
        section, key = dotted.split(".")
        default = base[section][key]
        values = [ov.get(dotted, default) for ov in overrides]
        if all(map(_is_number, values)):
            out[dotted] = np.asarray(values, np.float64)
    return out


def _frozen(v):
    return tuple(v) if isinstance(v, list) else v


def _groups(overrides: list, keys: list, report: Reporter) -> list[np.ndarray]:
    """The setting indices (ascending) of each distinct combination of the
    ``keys``' values, in order of first appearance."""
    if not keys:
        return [np.arange(len(overrides))]
    missing = object()
    index: dict[tuple, list[int]] = {}
    for i, ov in enumerate(overrides):
        index.setdefault(tuple(_frozen(ov.get(k, missing)) for k in keys), []).append(i)
        if i % 100_000 == 0:
            report(f"grouping, {i:,} done")
    return [np.asarray(v) for v in index.values()]


def _structure_ok(cfg: dict) -> bool:
    """Whether ``cfg`` passes the checks that read no :data:`COLUMN_KEYS`."""
    try:
        check_structure(cfg, "")
        check_sizes(cfg, "")
    except ConfigError:
        return False
    return True


def _values_may_fail(cfg: dict) -> np.ndarray:
    """Per setting, whether a check that reads :data:`COLUMN_KEYS` might
    fail: ``cfg`` holds float64 arrays for them (one entry per setting);
    exact where the checks use only exactly rounded arithmetic, with
    :data:`_SLACK` where they use logarithms and powers."""
    e = cfg["env"]
    bad = (e["goal_r_low"] > e["goal_r_high"]) | (e["goal_phi_low"] > e["goal_phi_high"])
    for value, limit, slack in _numeric_terms(cfg).values():
        if value is not None:
            bad = bad | (value > limit * (1 - slack))
    gap = goal_gap(cfg)
    if gap is not None:
        bad = bad | (gap[0] > gap[1])
    return np.asarray(bad)


def _steps_requested(cfg: dict) -> int:
    ex = cfg["experiment"]
    return ex["restarts"] * ex["episodes"] * cfg["env"]["max_steps"]


def check_consistency(cfg: dict, source: str):
    """Every check of one complete config beyond its keys' own types and
    ranges, in this order: :func:`check_structure`, the goal ranges,
    :func:`check_sizes`, :func:`check_numerics`, :func:`check_goal_reach`.

    Raises:
      ConfigError: the first that fails, starting with ``source``.
    """
    check_structure(cfg, source)
    e = cfg["env"]
    if e["goal_r_low"] > e["goal_r_high"]:
        raise ConfigError(f"{source}: env.goal_r_low ({e['goal_r_low']}) exceeds env.goal_r_high ({e['goal_r_high']})")
    if e["goal_phi_low"] > e["goal_phi_high"]:
        raise ConfigError(
            f"{source}: env.goal_phi_low ({e['goal_phi_low']}) exceeds env.goal_phi_high ({e['goal_phi_high']})"
        )
    check_sizes(cfg, source)
    check_numerics(cfg, source)
    check_goal_reach(cfg, source)


def check_structure(cfg: dict, source: str):
    """The experiment's name, the robot's table and the per-joint lists
    against the robot: the checks that read no :data:`COLUMN_KEYS`."""
    r, e = cfg["robot"], cfg["env"]
    name = cfg["experiment"]["name"]
    if not _NAME.fullmatch(name):
        raise ConfigError(
            f"{source}: experiment.name {name!r} becomes a file name; allowed: 1 to 100 "
            f"letters, digits, '.', '_' or '-', starting with a letter or digit"
        )
    J = build.n_joints(cfg)
    check_dh(r, J, source)
    for key in ("goal_q_low", "goal_q_high"):
        v = e[key]
        if isinstance(v, list) and len(v) != J:
            raise ConfigError(f"{source}: env.{key} has {len(v)} entries; the robot has {J} joints")
    if e["goal_q_low"] is not None and e["goal_q_high"] is not None:
        lo, hi = np.broadcast_to(e["goal_q_low"], (J,)), np.broadcast_to(e["goal_q_high"], (J,))
        if np.any(lo > hi):
            raise ConfigError(
                f"{source}: env.goal_q_low ({e['goal_q_low']}) exceeds env.goal_q_high ({e['goal_q_high']})"
            )
    bins = cfg["observation"]["joint_bins"]
    if isinstance(bins, list) and len(bins) != J:
        raise ConfigError(
            f"{source}: observation.joint_bins has {len(bins)} entries; the robot has {J} joints "
            f"(one count for every agent, or one per joint)"
        )
    step = cfg["actions"]["step"]
    if isinstance(step, list) and len(step) != J:
        raise ConfigError(f"{source}: actions.step has {len(step)} entries; the robot has {J} joints")
    if r["lengths"] is not None and not isinstance(r["lengths"], list):
        raise ConfigError(f"{source}: robot.lengths must be a list of {J} link lengths, got {short(r['lengths'])}")
    if isinstance(r["lengths"], list):
        if r["name"] not in ("planar_3link", "planar_chain"):
            raise ConfigError(f"{source}: robot.lengths applies to planar robots only, robot.name is {r['name']!r}")
        if len(r["lengths"]) != J:
            raise ConfigError(f"{source}: robot.lengths has {len(r['lengths'])} entries; the robot has {J} links")
        if any(x <= 0 for x in r["lengths"]):
            raise ConfigError(f"{source}: robot.lengths must be positive, got {r['lengths']}")
    if rewards.get(cfg["reward"]["kind"]).elbow and cfg["reward"]["elbow_joint"] >= J:
        raise ConfigError(
            f"{source}: reward.elbow_joint is {cfg['reward']['elbow_joint']}; allowed: 0 to {J - 1} for this robot"
        )


def check_dh(r: dict, J: int, source: str):
    """A ``dh`` robot's table: joint types, one row value per joint, limits
    in order, home within them; the table's keys refused for other robots."""
    keys = ("joint_types",) + build.DH_ROWS + build.DH_OPTIONAL
    if r["name"] != "dh":
        given = [k for k in keys if r[k] is not None]
        if given:
            raise ConfigError(
                f'{source}: robot.{given[0]} applies to robot.name = "dh" only, robot.name is {r["name"]!r}'
            )
        return
    types = r["joint_types"]
    if not types or any(c not in robots.JOINT_TYPES for c in types):
        raise ConfigError(
            f"{source}: robot.joint_types must be a string of at least one R (revolute) or P "
            f"(prismatic) per joint, got {short(types)}"
        )
    for k in build.DH_ROWS:
        if r[k] is None:
            raise ConfigError(
                f"{source}: robot.{k} is missing; a dh robot needs robot.a, robot.alpha, robot.d and "
                f"robot.theta, one number per joint ({J}: {types})"
            )
    for k in build.DH_ROWS + build.DH_OPTIONAL:
        if isinstance(r[k], list) and len(r[k]) != J:
            raise ConfigError(
                f"{source}: robot.{k} has {len(r[k])} entries; robot.joint_types {types!r} has {J} joints"
            )
    # The limits as robots.dh fills them in.
    default_lo, default_hi = robots.default_limits(types)
    lo = np.broadcast_to(np.asarray(default_lo if r["lower"] is None else r["lower"], float), (J,))
    hi = np.broadcast_to(np.asarray(default_hi if r["upper"] is None else r["upper"], float), (J,))
    if np.any(lo > hi):
        raise ConfigError(
            f"{source}: robot.lower {lo.tolist()} exceeds robot.upper {hi.tolist()} at joint {int(np.argmax(lo > hi))}"
        )
    if r["home"] is not None:
        home = np.broadcast_to(np.asarray(r["home"], np.float64), (J,))
        bad = (home < lo - 1e-12) | (home > hi + 1e-12)
        if np.any(bad):
            raise ConfigError(
                f"{source}: robot.home {home.tolist()} lies outside the limits at joint "
                f"{int(np.argmax(bad))} ([{lo[np.argmax(bad)]:g}, {hi[np.argmax(bad)]:g}])"
            )


def check_sizes(cfg: dict, source: str):
    """Steps per run and in all, and the bytes of one run's tables."""
    ex = cfg["experiment"]
    per_run = ex["episodes"] * cfg["env"]["max_steps"]
    if per_run > MAX_RUN_STEPS:
        raise ConfigError(
            f"{source}: experiment.episodes x env.max_steps = {per_run:,} steps per run "
            f"overflows the int32 step counter; allowed: at most {MAX_RUN_STEPS:,}"
        )
    total = _steps_requested(cfg)
    if total > MAX_TOTAL_STEPS:
        raise ConfigError(
            f"{source}: experiment.restarts x experiment.episodes x env.max_steps = "
            f"{total:.3g} environment steps; allowed: at most {MAX_TOTAL_STEPS:.0e}"
        )
    N, S, A = table_shape(cfg)
    copies = table_copies(cfg)
    entries = N * S * A
    nbytes = 4 * copies * entries  # table_bytes
    if nbytes > MAX_Q_TABLE_BYTES:
        arch = cfg["agent"]["architecture"]
        extra = f" (x{copies}: the {cfg['agent']['learner']} learner's extra table)" if copies > 1 else ""
        other = ""
        if arch != "per_joint":
            spec = build.env_spec(cfg)
            n_pj = math.prod(architectures.get("per_joint").table_shape(spec))
            other = f'; or agent.architecture = "per_joint": {n_pj:,} entries'
        raise ConfigError(
            f"{source}: agent.architecture = {arch!r} needs {N:,} float32 table(s) of {S:,} states x "
            f"{A:,} actions = {entries:.4g} entries, {nbytes:.4g} bytes ({nbytes / 2**30:.3g} GiB){extra}; "
            f"allowed: at most {MAX_Q_TABLE_BYTES / 2**30:.3g} GiB per run (fewer joints, "
            f"observation.joint_bins or actions.increments{other})"
        )


def table_shape(cfg: dict) -> tuple:
    """(agents, states, actions) of one run's Q tables, from the config
    alone: the architecture's shape in exact Python integers, however large
    (no array is made)."""
    return architectures.get(cfg["agent"]["architecture"]).table_shape(build.env_spec(cfg))


def table_entries(cfg: dict) -> int:
    """Q-table entries of one run (all agents)."""
    return math.prod(table_shape(cfg))


def table_copies(cfg: dict) -> int:
    """Tables of that shape one run carries: Q, and the learner's extra
    table if it has one (the lenient learner's temperatures)."""
    return 1 + (learners.get(cfg["agent"]["learner"]).init_extra is not None)


def table_bytes(cfg: dict) -> int:
    """Bytes of one run's float32 tables."""
    return 4 * table_copies(cfg) * table_entries(cfg)


# -- numerics ---------------------------------------------------------------------
#
# The bounds below take one config, or one whose traced scalars
# (:data:`COLUMN_KEYS`) are float64 arrays, one entry per setting of a
# sweep: numpy arithmetic either way, so both give the same numbers.


def _robot_key(cfg: dict) -> tuple:
    return tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in cfg["robot"].items())


@functools.lru_cache(maxsize=1024)
def _robot_of(key: tuple) -> robots.Robot:
    """The robot of a robot section (``_robot_key``), with numpy fields."""
    section = {k: list(v) if isinstance(v, tuple) else v for k, v in key}
    fields = (np.asarray(x) for x in build.make_robot({"robot": section}))
    return robots.Robot(*fields)  # type: ignore[arg-type]  # numpy fields: checks read, never trace, them


def _robot(cfg: dict) -> robots.Robot:
    """The config's robot (numpy fields; made once per robot section)."""
    return _robot_of(_robot_key(cfg))


@functools.lru_cache(maxsize=1024)
def _geometry_of(key: tuple) -> tuple[float, float, float]:
    robot = _robot_of(key)

    def f64(x):
        return np.asarray(x, np.float64)

    travel = np.where(robot.prismatic, np.maximum(np.abs(f64(robot.lower)), np.abs(f64(robot.upper))), 0.0)
    # Each twist alpha_i tilts the joint axes by at most (pi / 2) |sin alpha_i|
    # from the base's z axis, whatever the sign (alpha = pi flips it). The
    # float32 of 0 or pi (|sin| below 1e-7) is taken as exact: on 64 joints
    # at most, that leaks less than goal_gap's slack of 1e-5 of the reach.
    sin = np.abs(np.sin(f64(robot.alpha)))
    tilt = math.pi / 2 * float(np.sum(np.where(sin < 1e-7, 0.0, sin)))
    horizontal, height = float(np.sum(np.abs(f64(robot.a)))), float(np.sum(np.abs(f64(robot.d))) + np.sum(travel))
    return robots.reach_bound(robot), horizontal + tilt * height, height + tilt * horizontal


def reach_geometry(cfg: dict) -> tuple[float, float, float]:
    """Bounds on where the end effector can be, relative to the base frame:
    (distance from the base, distance from the base's z axis, |height|).

    The first is :func:`dmarl_jax.core.robots.reach_bound`. The others
    split it: the link lengths |a_i| lie along the joints' x axes, the
    offsets |d_i| and prismatic travels along their z axes, and twists
    alpha_i tilt those by at most (pi / 2) sum |sin alpha_i| from the
    base's z axis. For a chain whose axes are all parallel (planar arms,
    the SCARA) they are the sum of |a_i| and the sum of |d_i| and travels.
    """
    return _geometry_of(_robot_key(cfg))


def max_reach(cfg: dict) -> float:
    """An upper bound on the end effector's distance from the base
    (:func:`dmarl_jax.core.robots.reach_bound`)."""
    return reach_geometry(cfg)[0]


def _value(x):
    """A numpy result as a scalar for one config, as an array for columns."""
    return np.asarray(x)[()]


def max_distance(cfg: dict):
    """An upper bound on the distance d of the end effector to any goal:
    the reach plus the largest goal norm."""
    e, reach = cfg["env"], max_reach(cfg)
    if e["goal"] == "joints":
        # Goals are FK of a joint box, which may put a prismatic joint
        # beyond its limits.
        robot = _robot(cfg)
        J = robot.n_joints
        lo = None if e["goal_q_low"] is None else np.broadcast_to(e["goal_q_low"], (J,))
        hi = None if e["goal_q_high"] is None else np.broadcast_to(e["goal_q_high"], (J,))
        return reach + robots.reach_bound(robot, lo, hi)
    r = np.maximum(np.abs(e["goal_r_low"]), np.abs(e["goal_r_high"]))
    z = reach if isinstance(e["goal_z"], str) else np.abs(e["goal_z"])
    return _value(reach + np.sqrt(r * r + z * z))


def max_abs_reward(cfg: dict):
    """An upper bound on |r| of any transition: the reward kind's own bound
    (:attr:`dmarl_jax.core.reward_base.Reward.max_abs`) at
    :func:`max_distance`, plus the shaping's."""
    return _max_abs_reward(cfg, max_distance(cfg))


def _max_abs_reward(cfg: dict, distance):
    rw = cfg["reward"]
    d = np.maximum(distance, 1.0)  # d^n <= max(d_max, 1)^n for n >= 0
    return _value(rewards.get(rw["kind"]).max_abs(rw, d) + _shaping_bound(cfg, d))


def _shaping_bound(cfg: dict, d):
    """|gamma_s Phi(d') - Phi(d)| <= (1 + gamma_s) max |Phi| (0 unless
    reward.shaping), with the saturation of :func:`rewards.safe_power`;
    ``d`` is max(:func:`max_distance`, 1)."""
    rw = cfg["reward"]
    if not rw["shaping"]:
        return 0.0
    return 2.0 * reward_base.power_bound(rw["shaping_beta"], rw["shaping_n"], d)


def q_value_bound(cfg: dict):
    r"""An upper bound on |Q| over a run.

    One TD update gives Q' = (1 - a) Q + a (r + g Q_next) with a <= 1, so
    the largest |Q| of a table, M, grows by at most a R per update, and not
    past R / (1 - g) when g < 1:

    .. math:: M_T \le \min(|q_0| + a R T,\ \max(|q_0|, R / (1 - g)))

    with T = episodes x max_steps updates per table. With g = 1 and
    bootstrapping at truncation, Q can keep growing across episodes, so the
    bound is not one episode's return.
    """
    return _q_value_bound(cfg, max_abs_reward(cfg))


def _q_value_bound(cfg: dict, R):
    ag = cfg["agent"]
    alpha = functools.reduce(np.maximum, [ag[k] for k in learners.get(ag["learner"]).rate_keys], ag["alpha_min"])
    T = cfg["experiment"]["episodes"] * cfg["env"]["max_steps"]
    q0 = np.abs(ag["q_init"])
    bound = q0 + alpha * R * T
    gamma = ag["gamma"]
    discounted = np.minimum(bound, np.maximum(q0, R / np.where(gamma < 1, 1 - gamma, 1.0)))
    return _value(np.where(gamma < 1, discounted, bound))


def _numeric_terms(cfg: dict) -> dict:
    """What :func:`check_numerics` bounds, in its order: name -> (value,
    limit, relative slack of the column check); value None where it does
    not apply."""
    rw = cfg["reward"]
    limit = F32_MAX / 2
    d = max_distance(cfg)
    inc = float(np.max(np.abs(cfg["actions"]["increments"])))
    step = cfg["actions"]["step"]
    step = max(step) if isinstance(step, list) else step
    saturation = rewards.get(rw["kind"]).saturation
    scale = None if saturation is None else saturation(rw)[1]
    R = _max_abs_reward(cfg, d)
    M = _q_value_bound(cfg, R)
    return {
        "distance": (d, MAX_DISTANCE, 0.0),
        "increment": (inc * step, limit, 0.0),
        "scale": (scale, 2.0**rewards.LOG2_MAX_MAGNITUDE, 0.0),
        "reward": (R, limit, _SLACK),
        "return": (R * cfg["env"]["max_steps"], limit, _SLACK),
        "q": (R + 2 * M, limit, _SLACK),
    }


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
    terms = _numeric_terms(cfg)

    def fails(name):
        return terms[name][0] is not None and terms[name][0] > terms[name][1]

    if fails("distance"):
        raise ConfigError(
            f"{source}: distances up to {terms['distance'][0]:.3g} (robot reach plus "
            f"env.goal_r_high / env.goal_z) overflow float32 when squared; allowed: at most "
            f"{MAX_DISTANCE:.0e}"
        )
    if fails("increment"):
        raise ConfigError(
            f"{source}: actions.increments x actions.step reaches {terms['increment'][0]:.3g}, "
            f"beyond float32; allowed: at most {F32_MAX / 2:.3g}"
        )
    rw = cfg["reward"]
    kind = rewards.get(rw["kind"])
    if fails("scale"):
        # safe_power clips beta * d^n there: a larger scale would be clipped at every distance.
        key, value, formula = kind.saturation(rw)
        raise ConfigError(
            f"{source}: {key} is {value:.3g}; {formula} saturates at 2**115 = "
            f"{2.0**rewards.LOG2_MAX_MAGNITUDE:.3g}; allowed: at most that"
        )
    R = terms["reward"][0]
    keys = kind.magnitude_keys
    if fails("reward"):
        raise ConfigError(f"{source}: rewards could reach {R:.3g} ({keys}), beyond float32's {F32_MAX:.3g}")
    if fails("return"):
        raise ConfigError(
            f"{source}: an episode's return could reach {terms['return'][0]:.3g} (rewards up to "
            f"{R:.3g} from {keys}, times env.max_steps), beyond float32's {F32_MAX:.3g}"
        )
    if fails("q"):
        M = _q_value_bound(cfg, R)
        raise ConfigError(
            f"{source}: Q values could reach {M:.3g} (rewards up to {R:.3g} from {keys}, "
            f"over experiment.episodes x env.max_steps updates at agent.alpha, "
            f"with agent.gamma = {cfg['agent']['gamma']} and agent.q_init), beyond "
            f"float32's {F32_MAX:.3g}: lower one of them or set agent.gamma < 1"
        )


# -- goals within reach -----------------------------------------------------------


def goal_gap(cfg: dict):
    """(gap, allowed) of ``annulus`` goals, None for ``joints`` goals (the
    forward kinematics of a joint configuration: reachable by construction).

    gap: a lower bound on the distance from the farthest goal (radius
    env.goal_r_high, height env.goal_z) to anything the end effector can
    reach (:func:`reach_geometry`); allowed: env.tolerance, plus a slack
    of 1e-5 of the distances for float32 rounding. A gap beyond it is a
    goal never reached.
    """
    e = cfg["env"]
    if e["goal"] == "joints":
        return None
    reach, radial, height = reach_geometry(cfg)
    r = e["goal_r_high"]
    # A goal at the home pose's height is reachable in height.
    z = 0.0 if isinstance(e["goal_z"], str) else np.abs(e["goal_z"])
    from_base = np.sqrt(r * r + z * z) - reach
    out_r = np.maximum(r - radial, 0.0)
    out_z = 0.0 if isinstance(e["goal_z"], str) else np.maximum(z - height, 0.0)
    gap = np.maximum(np.maximum(from_base, np.sqrt(out_r * out_r + out_z * out_z)), 0.0)
    allowed = e["tolerance"] + 1e-5 * (r + z + reach)
    return _value(gap), _value(allowed)


def check_goal_reach(cfg: dict, source: str = "config"):
    """Refuses ``annulus`` goals that lie out of the robot's reach: a run
    would never reach them (and never converge).

    Raises:
      ConfigError: naming the goal keys, the reach and the largest
        env.goal_r_high within it.
    """
    gaps = goal_gap(cfg)
    if gaps is None or gaps[0] <= gaps[1]:
        return
    e = cfg["env"]
    reach, radial, height = reach_geometry(cfg)
    tol, r = e["tolerance"], e["goal_r_high"]
    z = None if isinstance(e["goal_z"], str) else abs(e["goal_z"])
    where = f"env.goal_r_high = {r:g}" + ("" if z is None else f", env.goal_z = {e['goal_z']:g}")
    # The largest radius within reach at this height, if any.
    zz = 0.0 if z is None else z
    out_z = 0.0 if z is None else max(zz - height, 0.0)
    if reach + tol > zz and tol > out_z:
        r_max = min(math.sqrt((reach + tol) ** 2 - zz * zz), radial + math.sqrt(tol * tol - out_z * out_z))
        allowed = f"env.goal_r_high <= {r_max:.6g}"
    else:
        allowed = f"|env.goal_z| <= {min(reach, height) + tol:.6g}"
    raise ConfigError(
        f"{source}: annulus goals out of reach: at {where} a goal lies {gaps[0]:.4g} from "
        f"anything the robot reaches (at most {reach:.6g} from its base, {radial:.6g} from its "
        f"base axis and {height:.6g} from its base plane), more than env.tolerance = {tol:g}; "
        f"allowed: {allowed}"
    )
