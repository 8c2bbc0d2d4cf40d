"""What a config must satisfy beyond each key's own type and range: the
keys agree with each other and with the robot, the sizes fit (steps per
run, table bytes, total steps), and float32 cannot overflow (a bound on
rewards and Q values); every setting of a sweep likewise.
:func:`validate` is the entry point: raw TOML dict in, complete config out,
or one ConfigError before any work starts."""

from __future__ import annotations

import math
import re

import numpy as np

from dmarl_jax.agents import architectures, learners
from dmarl_jax.config import build, grids
from dmarl_jax.config.schema import F32_MAX, ConfigError, coerce_sections, short
from dmarl_jax.core import rewards, robots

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


def validate(raw: dict, source: str = "config") -> dict:
    """Checks a raw config dict and fills defaults.

    Besides each key's type and range (finite, within float32), it checks
    what would make a run fail or silently go wrong later: per-joint lists
    against the robot, sizes (steps per run, Q-table bytes, total steps),
    and a bound on the Q values against float32 overflow
    (:func:`check_numerics`). With a ``[sweep]``, every setting is checked
    the same way (:func:`check_settings`) before any work starts.

    Returns:
      a dict with every section of the schema (and ``sweep`` if given).
    Raises:
      ConfigError: one line naming ``source``, the key and what is allowed.
    """
    out = coerce_sections(raw, source)
    check_consistency(out, source)
    if "sweep" in raw:
        out["sweep"] = grids.validate_sweep(raw["sweep"], source)
        check_settings(out, source)
    return out

def check_settings(cfg: dict, source: str = "config"):
    """Checks every setting of ``cfg["sweep"]`` as a merged config, as
    :func:`validate` does for the config itself, and the steps the whole
    sweep asks for; call it again after changing a sweep by other means.

    Raises:
      ConfigError: naming the setting's index and values.
    """
    for dotted in grids.swept_keys(cfg.get("sweep")):
        if dotted.split(".")[0] == _UNSWEEPABLE:
            raise ConfigError(f"{source}: sweep over {dotted}: [experiment] keys (name, seed, restarts, "
                              f"episodes) are shared by every setting and cannot be swept; "
                              f"use one config per value")
    base = {s: v for s, v in cfg.items() if s != "sweep"}
    total = 0
    for i, overrides in enumerate(grids.expand(cfg)):
        merged = {s: dict(v) for s, v in base.items()}
        for dotted, value in overrides.items():
            section, key = dotted.split(".")
            merged[section][key] = value
        text = ", ".join(f"{k}={short(v, 40)}" for k, v in overrides.items())
        check_consistency(merged, f"{source}: sweep setting {i} ({text})")
        total += _steps_requested(merged)
        if total > MAX_TOTAL_STEPS:  # stops early on a huge grid
            raise ConfigError(f"{source}: the sweep asks for more than {MAX_TOTAL_STEPS:.0e} environment "
                              f"steps (settings x experiment.restarts x experiment.episodes x "
                              f"env.max_steps; {grids.count(cfg):,} settings); allowed: at most "
                              f"{MAX_TOTAL_STEPS:.0e}")


def _steps_requested(cfg: dict) -> int:
    ex = cfg["experiment"]
    return ex["restarts"] * ex["episodes"] * cfg["env"]["max_steps"]


def check_consistency(cfg: dict, source: str):
    r, e = cfg["robot"], cfg["env"]
    name = cfg["experiment"]["name"]
    if not _NAME.fullmatch(name):
        raise ConfigError(f"{source}: experiment.name {name!r} becomes a file name; allowed: 1 to 100 "
                          f"letters, digits, '.', '_' or '-', starting with a letter or digit")
    J = build.n_joints(cfg)
    check_dh(r, J, source)
    for key in ("goal_q_low", "goal_q_high"):
        v = e[key]
        if isinstance(v, list) and len(v) != J:
            raise ConfigError(f"{source}: env.{key} has {len(v)} entries; the robot has {J} joints")
    if e["goal_q_low"] is not None and e["goal_q_high"] is not None:
        lo, hi = np.broadcast_to(e["goal_q_low"], (J,)), np.broadcast_to(e["goal_q_high"], (J,))
        if np.any(lo > hi):
            raise ConfigError(f"{source}: env.goal_q_low ({e['goal_q_low']}) exceeds env.goal_q_high "
                              f"({e['goal_q_high']})")
    bins = cfg["observation"]["joint_bins"]
    if isinstance(bins, list) and len(bins) != J:
        raise ConfigError(f"{source}: observation.joint_bins has {len(bins)} entries; the robot has {J} joints "
                          f"(one count for every agent, or one per joint)")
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
    if cfg["reward"]["kind"] == "authors" and cfg["reward"]["elbow_joint"] >= J:
        raise ConfigError(f"{source}: reward.elbow_joint is {cfg['reward']['elbow_joint']}; "
                          f"allowed: 0 to {J - 1} for this robot")
    if e["goal_r_low"] > e["goal_r_high"]:
        raise ConfigError(f"{source}: env.goal_r_low ({e['goal_r_low']}) exceeds env.goal_r_high ({e['goal_r_high']})")
    if e["goal_phi_low"] > e["goal_phi_high"]:
        raise ConfigError(f"{source}: env.goal_phi_low ({e['goal_phi_low']}) exceeds env.goal_phi_high "
                          f"({e['goal_phi_high']})")
    check_sizes(cfg, source)
    check_numerics(cfg, source)


def check_dh(r: dict, J: int, source: str):
    """A ``dh`` robot's table: joint types, one row value per joint, limits
    in order, home within them; the table's keys refused for other robots."""
    keys = ("joint_types",) + build.DH_ROWS + build.DH_OPTIONAL
    if r["name"] != "dh":
        given = [k for k in keys if r[k] is not None]
        if given:
            raise ConfigError(f"{source}: robot.{given[0]} applies to robot.name = \"dh\" only, robot.name is "
                              f"{r['name']!r}")
        return
    types = r["joint_types"]
    if not types or any(c not in robots.JOINT_TYPES for c in types):
        raise ConfigError(f"{source}: robot.joint_types must be a string of at least one R (revolute) or P "
                          f"(prismatic) per joint, got {short(types)}")
    for k in build.DH_ROWS:
        if r[k] is None:
            raise ConfigError(f"{source}: robot.{k} is missing; a dh robot needs robot.a, robot.alpha, robot.d and "
                              f"robot.theta, one number per joint ({J}: {types})")
    for k in build.DH_ROWS + build.DH_OPTIONAL:
        if isinstance(r[k], list) and len(r[k]) != J:
            raise ConfigError(f"{source}: robot.{k} has {len(r[k])} entries; robot.joint_types {types!r} has {J} "
                              f"joints")
    # The limits as robots.dh fills them in.
    default_lo, default_hi = robots.default_limits(types)
    lo = np.broadcast_to(np.asarray(default_lo if r["lower"] is None else r["lower"], float), (J,))
    hi = np.broadcast_to(np.asarray(default_hi if r["upper"] is None else r["upper"], float), (J,))
    if np.any(lo > hi):
        raise ConfigError(f"{source}: robot.lower {lo.tolist()} exceeds robot.upper {hi.tolist()} at joint "
                          f"{int(np.argmax(lo > hi))}")
    if r["home"] is not None:
        home = np.broadcast_to(np.asarray(r["home"], np.float64), (J,))
        bad = (home < lo - 1e-12) | (home > hi + 1e-12)
        if np.any(bad):
            raise ConfigError(f"{source}: robot.home {home.tolist()} lies outside the limits at joint "
                              f"{int(np.argmax(bad))} ([{lo[np.argmax(bad)]:g}, {hi[np.argmax(bad)]:g}])")


def check_sizes(cfg: dict, source: str):
    ex = cfg["experiment"]
    per_run = ex["episodes"] * cfg["env"]["max_steps"]
    if per_run > MAX_RUN_STEPS:
        raise ConfigError(f"{source}: experiment.episodes x env.max_steps = {per_run:,} steps per run "
                          f"overflows the int32 step counter; allowed: at most {MAX_RUN_STEPS:,}")
    total = _steps_requested(cfg)
    if total > MAX_TOTAL_STEPS:
        raise ConfigError(f"{source}: experiment.restarts x experiment.episodes x env.max_steps = "
                          f"{total:.3g} environment steps; allowed: at most {MAX_TOTAL_STEPS:.0e}")
    N, S, A = table_shape(cfg)
    copies = table_copies(cfg)
    entries, nbytes = N * S * A, table_bytes(cfg)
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
            f"observation.joint_bins or actions.increments{other})")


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

def max_reach(cfg: dict) -> float:
    """An upper bound on the end effector's distance from the base
    (:func:`dmarl_jax.core.robots.reach_bound`)."""
    return robots.reach_bound(build.make_robot(cfg))


def max_distance(cfg: dict) -> float:
    """An upper bound on the distance d of the end effector to any goal:
    the reach plus the largest goal norm."""
    e, reach = cfg["env"], max_reach(cfg)
    if e["goal"] == "joints":
        # Goals are FK of a joint box, which may put a prismatic joint
        # beyond its limits.
        robot = build.make_robot(cfg)
        J = robot.n_joints
        lo = None if e["goal_q_low"] is None else np.broadcast_to(e["goal_q_low"], (J,))
        hi = None if e["goal_q_high"] is None else np.broadcast_to(e["goal_q_high"], (J,))
        goal = robots.reach_bound(robot, lo, hi)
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
    alpha = max([ag["alpha_min"]] + [ag[k] for k in learners.get(ag["learner"]).rate_keys])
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
