"""From a validated config to what a run is made of: the robot, the static
:class:`~dmarl_jax.train.spec.TrainSpec` (with the learner and architecture
values the config names) and the traced :class:`~dmarl_jax.train.spec.Params`."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from dmarl_jax.agents import architectures, learners
from dmarl_jax.agents.params import AgentParams
from dmarl_jax.config.schema import SCHEMA, ConfigError
from dmarl_jax.core import rewards, robots
from dmarl_jax.core.env import EnvParams, EnvSpec
from dmarl_jax.core.kinematics import position_single
from dmarl_jax.core.rewards import RewardParams
from dmarl_jax.train.spec import Params, TrainSpec

#: Joints of the robots whose count the config does not set.
FIXED_JOINTS = {"planar_3link": 3, "scara": 4, "puma560": 6}
#: The keys of a ``dh`` robot's table (and its optional limits and home).
DH_ROWS = ("a", "alpha", "d", "theta")
DH_OPTIONAL = ("lower", "upper", "home")


def n_joints(cfg: dict) -> int:
    """Joints of the config's robot."""
    r = cfg["robot"]
    if r["name"] in FIXED_JOINTS:
        return FIXED_JOINTS[r["name"]]
    if r["name"] == "dh":
        return len(r["joint_types"] or "")
    return r["n_links"]


def _listed(v, J):
    return None if v is None else list(np.broadcast_to(np.asarray(v, np.float64), (J,)))


def make_robot(cfg: dict) -> robots.Robot:
    """The config's robot."""
    r = cfg["robot"]
    continuous = r["joints"] == "continuous"
    if r["name"] == "scara":
        return robots.scara(d4_max=r["d4_max"])
    if r["name"] == "puma560":
        return robots.with_tool(robots.puma560(), r["tool"])
    if r["name"] == "dh":
        J = n_joints(cfg)
        robot = robots.dh(
            **{k: _listed(r[k], J) for k in DH_ROWS + DH_OPTIONAL}, joint_types=r["joint_types"], continuous=continuous
        )
        return robots.with_tool(robot, r["tool"])
    if r["name"] == "planar_3link":
        lengths = r["lengths"] or robots.PLANAR_3LINK_LENGTHS
        return robots.planar_chain(3, lengths, continuous=continuous)
    return robots.planar_chain(r["n_links"], r["lengths"], continuous=continuous)


def _bins(v):
    """joint_bins as EnvSpec holds it: an int, or a tuple (hashable)."""
    return tuple(v) if isinstance(v, list) else v


def env_spec(cfg: dict) -> EnvSpec:
    """The static structure of the config's task."""
    return EnvSpec(
        n_joints=n_joints(cfg),
        n_actions=len(np.atleast_1d(cfg["actions"]["increments"])),
        n_bins=_bins(cfg["observation"]["joint_bins"]),
        angle_mode=cfg["observation"]["angle"],
        goal_mode=cfg["env"]["goal"],
        first_quadrant=cfg["env"]["first_quadrant"],
        start=cfg["env"]["start"],
        reward_kind=cfg["reward"]["kind"],
        # Only a reward that reads the elbow joint needs it within the robot.
        elbow_joint=min(cfg["reward"]["elbow_joint"], n_joints(cfg) - 1),
        max_steps=cfg["env"]["max_steps"],
        kinematics=cfg["env"]["kinematics"],
        observation=cfg["observation"]["kind"],
        action_space=cfg["actions"]["space"],
    )


def train_spec(cfg: dict, trace_episodes=(), return_q=False) -> TrainSpec:
    """The static part of a config: shapes, learner, architecture, options.

    Raises:
      ConfigError: ``observation.kind`` is not ``indices`` (the tabular
        learners index their tables with it), or ``actions.space`` is not
        ``multidiscrete`` (each joint's learner picks its own increment).
    """
    if cfg["observation"]["kind"] != "indices":
        raise ConfigError(
            f"observation.kind is {cfg['observation']['kind']!r}; the tabular learners need "
            f"'indices' (a continuous observation is for dmarl_jax.make and the PPO baseline)"
        )
    if cfg["actions"]["space"] != "multidiscrete":
        raise ConfigError(
            f"actions.space is {cfg['actions']['space']!r}; the tabular learners need 'multidiscrete' "
            f"(one increment per joint; a discrete joint action is for single-agent code through dmarl_jax.make)"
        )
    ag = cfg["agent"]
    return TrainSpec(
        env=env_spec(cfg),
        episodes=cfg["experiment"]["episodes"],
        learner=learners.get(ag["learner"]),
        architecture=architectures.get(ag["architecture"]),
        tie_break=ag["tie_break"],
        bootstrap_terminal=ag["bootstrap_terminal"],
        shaping=cfg["reward"]["shaping"],
        trace_episodes=tuple(trace_episodes),
        return_q=return_q,
    )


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
    if cfg["robot"]["name"] != "dh":
        items = [(k, v) for k, v in items if k != "robot.joint_types"]
    if cfg["robot"]["tool"] is not None:
        # A tool adds a leaf to the robot and a step to its kinematics.
        items.append(("robot.tool", "set"))
    return tuple(items)


def _per_joint(value, J):
    return np.broadcast_to(np.asarray(value, np.float32), (J,)).copy()


#: Robots built for :func:`params`, with their home tool height, by robot
#: section (a sweep's settings mostly share one); cleared when full.
_ROBOTS: dict = {}
_ROBOTS_MAX = 1024


def _robot_and_home_z(cfg: dict) -> tuple[robots.Robot, np.ndarray]:
    key = repr(sorted(cfg["robot"].items()))
    hit = _ROBOTS.get(key)
    if hit is None:
        if len(_ROBOTS) >= _ROBOTS_MAX:
            _ROBOTS.clear()
        robot = make_robot(cfg)
        home_z = np.asarray(position_single(robot, robot.home)[2], np.float32)
        hit = _ROBOTS[key] = (jax.tree.map(np.asarray, robot), home_z)
    return hit


def params(cfg: dict, host: bool = False) -> Params:
    """The traced part of a config, as float32 arrays: JAX arrays, or with
    ``host`` NumPy arrays (the sweep planner stacks many settings' leaves;
    there the robot's are shared between configs of one robot section)."""
    robot, home_z = _robot_and_home_z(cfg)
    J = robot.n_joints
    e, rw, ag = cfg["env"], cfg["reward"], cfg["agent"]

    def f32(x):
        return np.asarray(x, np.float32)

    lo = robot.lower if e["goal_q_low"] is None else _per_joint(e["goal_q_low"], J)
    hi = robot.upper if e["goal_q_high"] is None else _per_joint(e["goal_q_high"], J)
    goal_z = home_z if e["goal_z"] == "home" else f32(e["goal_z"])
    # Every kind's fields (each from its own traced()), then the shaping's.
    kinds = {field: f32(v) for kind in rewards.KINDS for field, v in kind.traced(rw).items()}
    reward = RewardParams(
        **kinds,
        shaping_beta=f32(rw["shaping_beta"]),
        shaping_n=f32(rw["shaping_n"]),
        shaping_gamma=f32(ag["gamma"] if rw["shaping_gamma"] is None else rw["shaping_gamma"]),
    )
    env_params = EnvParams(
        robot=robot,
        increments=f32(np.atleast_1d(cfg["actions"]["increments"])),
        step_size=_per_joint(cfg["actions"]["step"], J),
        tolerance=f32(e["tolerance"]),
        dead_zone=f32(cfg["observation"]["dead_zone"]),
        goal_q_low=lo,
        goal_q_high=hi,
        goal_r_low=f32(e["goal_r_low"]),
        goal_r_high=f32(e["goal_r_high"]),
        goal_phi_low=f32(e["goal_phi_low"]),
        goal_phi_high=f32(e["goal_phi_high"]),
        goal_z=f32(goal_z),
        reward=reward,
        angle_tolerance=f32(e["angle_tolerance"]),
        angle_scale=f32(e["angle_scale"]),
    )
    # One field per traced [agent] key (the learners' own included), of its name.
    agent = AgentParams(**{field: f32(ag[field]) for field in AgentParams._fields})
    out = Params(env=env_params, agent=agent)
    return out if host else jax.tree.map(jnp.asarray, out)
