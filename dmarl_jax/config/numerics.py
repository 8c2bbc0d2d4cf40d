"""Bounds on the magnitudes a run's float32 arithmetic meets (distances,
joint increments, rewards, returns, Q values) and the check that none
can overflow.

The bounds take one config, or one whose traced scalars
(:data:`~dmarl_jax.config.checks.COLUMN_KEYS`) are float64 arrays, one
entry per setting of a sweep: NumPy arithmetic either way, so both give
the same numbers.
"""

from __future__ import annotations

import functools

import numpy as np

from dmarl_jax.agents import learners
from dmarl_jax.config.reach import max_reach, robot_of, scalar_or_array
from dmarl_jax.config.schema import ConfigError
from dmarl_jax.config.values import F32_MAX
from dmarl_jax.core import reward_base, rewards, robots

# Distances are squared in float32: sqrt(F32_MAX) is about 1.8e19.
MAX_DISTANCE = 1e18
# Relative slack of the column check on bounds computed with logarithms
# and powers (numpy's vector and scalar results may differ in the last
# bits); a setting within it of a limit is checked again on its own.
_SLACK = 1e-9


def max_distance(cfg: dict):
    """An upper bound on the distance d of the end effector to any goal:
    the reach plus the largest goal norm."""
    e, reach = cfg["env"], max_reach(cfg)
    if e["goal"] in ("joints", "pose"):
        # Goals are FK of a joint box, which may put a prismatic joint
        # beyond its limits.
        robot = robot_of(cfg)
        J = robot.n_joints
        lo = None if e["goal_q_low"] is None else np.broadcast_to(e["goal_q_low"], (J,))
        hi = None if e["goal_q_high"] is None else np.broadcast_to(e["goal_q_high"], (J,))
        position = reach + robots.reach_bound(robot, lo, hi)
        if e["goal"] == "joints":
            return position
        # sqrt(d^2 + (rho angle)^2) <= d + rho pi.
        return scalar_or_array(position + np.abs(e["angle_scale"]) * np.pi)
    r = np.maximum(np.abs(e["goal_r_low"]), np.abs(e["goal_r_high"]))
    z = reach if isinstance(e["goal_z"], str) else np.abs(e["goal_z"])
    return scalar_or_array(reach + np.sqrt(r * r + z * z))


def max_abs_reward(cfg: dict):
    """An upper bound on |r| of any transition: the reward kind's own bound
    (:attr:`dmarl_jax.core.reward_base.Reward.max_abs`) at
    :func:`max_distance`, plus the shaping's."""
    return _max_abs_reward(cfg, max_distance(cfg))


def _max_abs_reward(cfg: dict, distance):
    rw = cfg["reward"]
    d = np.maximum(distance, 1.0)  # d^n <= max(d_max, 1)^n for n >= 0
    return scalar_or_array(rewards.get(rw["kind"]).max_abs(rw, d) + _shaping_bound(cfg, d))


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
    return scalar_or_array(np.where(gamma < 1, discounted, bound))


def numeric_terms(cfg: dict) -> dict:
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
    terms = numeric_terms(cfg)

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
