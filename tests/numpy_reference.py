"""An independent plain-NumPy training run, to check ``dmarl_jax.train``.

The reference is written from the paper's MA-SARSA pseudo-code (Fig. 4), the
learners' papers and the config schema, not from the library's functions:
it builds its own DH tables, multiplies 4x4 DH matrices for the forward
kinematics, and runs one Python loop over episodes, steps and agents, for
every learner (SARSA, Q-learning, expected SARSA, hysteretic SARSA and
Q-learning, lenient), both architectures (per joint, centralized), both
tie-breaks, bootstrapping at the goal or not, every reward kind and
potential-based shaping. It uses no JAX: the random words come from the
NumPy Threefry of ``bench/peers/common.py`` (the benchmark peers' own,
checked against the library's by tests/test_peers.py), so that both
programs see the same randomness.

Pose goals (``env.goal = "pose"``, a tool point ``robot.tool``) are
computed in float64 here: the tool frame from the 4x4 DH product, the
rotation angle from arccos of the trace, the rotation vector from the
antisymmetric part of R_tool^T R_goal (the tool frame).

Everything else the library keeps in float32 is float32 here too. XLA's float32
sin/cos/exp/log differ from NumPy's in the last ulps, so continuous outputs
agree to a tolerance while discrete ones (actions, episode lengths,
successes) agree exactly unless a comparison lands within an ulp of its
threshold (a sign of the goal error, the tolerance, a Q-value tie).

Draws: the goal of episode e comes from draw ``GOAL_DRAW + e`` (its
uniforms); the library's loop iterations use draws 0, 1, 2, ... in order,
one per iteration, and an iteration either starts an episode (its words
choose the first actions) or takes a step (its words choose a' at s', and a
lenient learner's next words are its uniforms).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from bench.peers.common import GOAL_DRAW, PLANAR_3LINK_LENGTHS, SCARA_LINK_LENGTHS, draw_words as _peer_words

F32 = np.float32
PI = F32(np.pi)
TWO_PI = F32(2.0 * np.pi)


def f32(x) -> np.ndarray:
    """``x`` as a float32 array (scalars become 0-d arrays)."""
    return np.asarray(x, dtype=F32)


# -- robot ---------------------------------------------------------------------


@dataclasses.dataclass
class DHRobot:
    """Standard DH table of a serial chain, one float32 entry per joint."""

    theta: np.ndarray
    d: np.ndarray
    a: np.ndarray
    alpha: np.ndarray
    prismatic: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    wrap: np.ndarray
    home: np.ndarray
    tool: np.ndarray | None = None  # [3] float32 tool point in the last link's frame

    @property
    def n_joints(self) -> int:
        """Number of joints J."""
        return len(self.a)


def robot_from_config(cfg: dict) -> DHRobot:
    """The chain a config names (paper Tables 1 and 2, SCARA limits of the
    authors' code)."""
    r = cfg["robot"]
    if r["name"] in ("dh", "puma560"):
        robot = dh_robot_from_config(r)
        robot.tool = None if r.get("tool") is None else f32(r["tool"])
        return robot
    if r["name"] == "scara":
        d4 = r["d4_max"]
        return DHRobot(
            theta=f32([0, 0, 0, 0]),
            d=f32([0, 0, 0, 0]),
            a=f32([SCARA_LINK_LENGTHS[0], SCARA_LINK_LENGTHS[1], 0, 0]),
            alpha=f32([0, np.pi, 0, 0]),
            prismatic=np.array([False, False, False, True]),
            lower=f32([-np.pi, -np.pi, -np.pi, 0]),
            upper=f32([np.pi, np.pi, np.pi, d4]),
            wrap=np.zeros(4, bool),
            home=f32([0, 0, 0, d4]),
        )
    n = 3 if r["name"] == "planar_3link" else r["n_links"]
    lengths = r["lengths"]
    if lengths is None:
        # Other chain lengths keep the paper arm's total reach.
        lengths = PLANAR_3LINK_LENGTHS if n == 3 else [sum(PLANAR_3LINK_LENGTHS) / n] * n
    zeros = f32(np.zeros(n))
    return DHRobot(
        theta=zeros,
        d=zeros,
        a=f32(lengths),
        alpha=zeros,
        prismatic=np.zeros(n, bool),
        lower=f32(np.full(n, -np.pi)),
        upper=f32(np.full(n, np.pi)),
        wrap=np.full(n, r["joints"] == "continuous"),
        home=zeros,
    )


# The PUMA 560 (standard DH, metres and radians) and its joint limits in degrees.
PUMA560 = {
    "d": (0.6718, 0.0, 0.15005, 0.4318, 0.0, 0.0),
    "a": (0.0, 0.4318, 0.0203, 0.0, 0.0, 0.0),
    "alpha": (np.pi / 2, 0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, 0.0),
    "limits_deg": ((-160, 160), (-45, 225), (-225, 45), (-110, 170), (-100, 100), (-266, 266)),
}


def dh_robot_from_config(r: dict) -> DHRobot:
    """A ``dh`` robot from its table in the config, or the PUMA 560."""
    if r["name"] == "puma560":
        lim = np.radians(np.asarray(PUMA560["limits_deg"], np.float64))
        return DHRobot(
            theta=f32(np.zeros(6)),
            d=f32(PUMA560["d"]),
            a=f32(PUMA560["a"]),
            alpha=f32(PUMA560["alpha"]),
            prismatic=np.zeros(6, bool),
            lower=f32(lim[:, 0]),
            upper=f32(lim[:, 1]),
            wrap=np.zeros(6, bool),
            home=f32(np.zeros(6)),
        )
    prismatic = np.asarray([c == "P" for c in r["joint_types"]])
    J = len(prismatic)
    row = lambda k: f32(np.broadcast_to(np.asarray(r[k], np.float64), (J,)))
    lower = row("lower") if r["lower"] is not None else f32(np.where(prismatic, 0.0, -np.pi))
    upper = row("upper") if r["upper"] is not None else f32(np.where(prismatic, 1.0, np.pi))
    home = row("home") if r["home"] is not None else f32(np.minimum(np.maximum(0.0, lower), upper))
    return DHRobot(
        theta=row("theta"),
        d=row("d"),
        a=row("a"),
        alpha=row("alpha"),
        prismatic=prismatic,
        lower=lower,
        upper=upper,
        wrap=~prismatic & (r["joints"] == "continuous"),
        home=home,
    )


def dh_product64(theta, d, a, alpha, prismatic, q):
    """float64 reference: product of Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    T = np.eye(4)
    for i in range(len(a)):
        th = theta[i] + (0.0 if prismatic[i] else q[i])
        di = d[i] + (q[i] if prismatic[i] else 0.0)
        Rz = np.array([[np.cos(th), -np.sin(th), 0, 0], [np.sin(th), np.cos(th), 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
        Tz = np.eye(4)
        Tz[2, 3] = di
        Tx = np.eye(4)
        Tx[0, 3] = a[i]
        ca, sa = np.cos(alpha[i]), np.sin(alpha[i])
        Rx = np.array([[1, 0, 0, 0], [0, ca, -sa, 0], [0, sa, ca, 0], [0, 0, 0, 1]])
        T = T @ Rz @ Tz @ Tx @ Rx
    return T


def tool_pose64(robot: DHRobot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """float64 (R [3, 3], p [3]) of the tool frame: the DH product of
    :func:`dh_product64` on the float32 table, then the tool's translation
    along the last frame's axes (the last frame's origin without a tool)."""
    T = dh_product64(
        np.float64(robot.theta),
        np.float64(robot.d),
        np.float64(robot.a),
        np.float64(robot.alpha),
        robot.prismatic,
        np.float64(q),
    )
    tool = np.zeros(3) if robot.tool is None else np.asarray(robot.tool, np.float64)
    return T[:3, :3], T[:3, 3] + T[:3, :3] @ tool


def rotation_error64(R_tool: np.ndarray, R_goal: np.ndarray) -> tuple[float, np.ndarray]:
    """float64 (angle, rotation vector [3] in the tool frame) of
    R_tool^T R_goal: the angle arccos((trace(R_tool^T R_goal) - 1) / 2), the
    axis from the antisymmetric part, the vector their product (0 at angle 0)."""
    angle = float(np.arccos(np.clip((np.trace(R_tool.T @ R_goal) - 1.0) / 2.0, -1.0, 1.0)))
    E = R_tool.T @ R_goal
    w = np.array([E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])
    n = np.linalg.norm(w)
    return angle, (w / n * angle if n > 0 else np.zeros(3))


def dh_matrix(theta, d, a, alpha) -> np.ndarray:
    """One standard DH link transform Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct, st = np.cos(F32(theta)), np.sin(F32(theta))
    ca, sa = np.cos(F32(alpha)), np.sin(F32(alpha))
    return f32(
        [
            [ct, -st * ca, st * sa, F32(a) * ct],
            [st, ct * ca, -ct * sa, F32(a) * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def end_effector(robot: DHRobot, q: np.ndarray) -> np.ndarray:
    """[3] tool position: the last column of A_1 A_2 ... A_J."""
    T = np.eye(4, dtype=F32)
    for i in range(robot.n_joints):
        theta = robot.theta[i] + (F32(0) if robot.prismatic[i] else q[i])
        d = robot.d[i] + (q[i] if robot.prismatic[i] else F32(0))
        T = T @ dh_matrix(theta, d, robot.a[i], robot.alpha[i])
    if robot.tool is not None:
        return f32(T[:3, 3] + T[:3, :3] @ robot.tool)
    return T[:3, 3].copy()


def wrap_pi(x):
    """Angle(s) mapped into [-pi, pi)."""
    return np.mod(f32(x) + PI, TWO_PI) - PI


def limit_joints(robot: DHRobot, q: np.ndarray) -> np.ndarray:
    """Continuous revolute joints wrap; every other joint is clipped."""
    out = np.empty_like(q)
    for i in range(robot.n_joints):
        if robot.wrap[i]:
            out[i] = wrap_pi(q[i])
        else:
            out[i] = min(max(q[i], robot.lower[i]), robot.upper[i])
    return out


def distance(goal: np.ndarray, pos: np.ndarray) -> np.float32:
    """Euclidean distance in float32."""
    e = f32(goal) - f32(pos)
    return F32(np.sqrt(F32(e[0] * e[0] + e[1] * e[1]) + e[2] * e[2]))


# -- notes on a run --------------------------------------------------------------


@dataclasses.dataclass
class Notes:
    """What a test needs to know about a run beyond its outputs.

    Attributes:
      margins: name -> the smallest distance of a discrete decision to its
        threshold seen so far.
      events: name -> how often a branch was taken.
    """

    margins: dict = dataclasses.field(default_factory=dict)
    events: dict = dataclasses.field(default_factory=dict)

    def margin(self, name: str, value: float):
        """Records a decision ``value`` away from its threshold."""
        self.margins[name] = min(self.margins.get(name, math.inf), float(value))

    def count(self, name: str, happened: bool = True):
        """Counts branch ``name`` when it ``happened``."""
        self.events[name] = self.events.get(name, 0) + int(bool(happened))


# -- observations ----------------------------------------------------------------


def reaching_index(pos, goal, dead_zone, notes: Notes | None = None) -> int:
    """Sign of the goal error per axis with a dead zone, as 9 cx + 3 cy + cz."""
    c = []
    for k in range(3):
        err = F32(goal[k]) - F32(pos[k])
        c.append(2 if err > dead_zone else (0 if err < -dead_zone else 1))
        # An exactly zero error (z of a planar arm) is exact in both programs
        # too; any other error carries the ulps of sin/cos.
        if notes is not None and err != 0:
            notes.margin("goal_index", abs(abs(float(err)) - float(dead_zone)))
    return 9 * c[0] + 3 * c[1] + c[2]


def joint_bin(robot: DHRobot, q: np.ndarray, j: int, n_bins: int, angle_mode: str) -> int:
    """Bin of agent j's joint feature: n_bins equal bins over [-pi, pi) for
    an angle (the joint's own, or the link's orientation: the wrapped sum of
    the revolute angles up to j) and over [lower, upper] for a prismatic
    joint."""
    if n_bins <= 1:
        return 0
    if robot.prismatic[j]:
        x, lo, hi = q[j], robot.lower[j], robot.upper[j]
    else:
        if angle_mode == "relative":
            x = wrap_pi(q[j])
        else:
            s = F32(0)
            for i in range(j + 1):
                if not robot.prismatic[i]:
                    s = F32(s + q[i])
            x = wrap_pi(s)
        lo, hi = -PI, PI
    frac = F32(x - lo) / max(F32(hi - lo), F32(1e-12))
    return int(min(max(math.floor(F32(frac * F32(n_bins))), 0), n_bins - 1))


def per_agent_bins(n_bins, J: int) -> list[int]:
    """One bin count per agent (a config gives one for all, or a list)."""
    return list(n_bins) if isinstance(n_bins, (list, tuple)) else [n_bins] * J


def observe(robot, q, pos, goal, dead_zone, n_bins, angle_mode, notes=None) -> list[int]:
    """Each agent's state: the shared reaching index and its own joint bin,
    the bins at a stride of the largest agent's count."""
    g = reaching_index(pos, goal, dead_zone, notes)
    bins = per_agent_bins(n_bins, robot.n_joints)
    stride = max(max(bins), 1)
    return [g * stride + joint_bin(robot, q, j, bins[j], angle_mode) for j in range(robot.n_joints)]


def pose_observe(robot, q, pos, goal, rotation, dead_zone, angle_scale, n_bins, angle_mode, notes=None) -> list[int]:
    """:func:`observe` towards a pose goal: 27 x 27 reaching indices, the
    position's signs then those of angle_scale times the rotation vector
    (float64), with the same dead zone."""
    c = []
    for k in range(3):
        err = angle_scale * rotation[k]
        c.append(2 if err > dead_zone else (0 if err < -dead_zone else 1))
        if notes is not None:
            notes.margin("goal_index", abs(abs(err) - float(dead_zone)))
    g = reaching_index(pos, goal[:3], dead_zone, notes) * 27 + 9 * c[0] + 3 * c[1] + c[2]
    bins = per_agent_bins(n_bins, robot.n_joints)
    stride = max(max(bins), 1)
    return [g * stride + joint_bin(robot, q, j, bins[j], angle_mode) for j in range(robot.n_joints)]


def n_states(n_bins) -> int:
    """States of one agent's table: 27 reaching indices times the largest
    agent's bins."""
    return 27 * max(max(per_agent_bins(n_bins, 1)), 1)


# -- rewards ---------------------------------------------------------------------


@dataclasses.dataclass
class RewardCfg:
    """The [reward] section in float32, the split betas and exponents
    resolved (each defaults to the shared ``beta`` / ``n``)."""

    kind: str
    goal_beta: np.float32
    goal_n: np.float32
    step_beta: np.float32
    step_n: np.float32
    step_eps: np.float32
    elbow_offset: np.float32
    elbow_gain: np.float32
    goal_value: np.float32
    step_value: np.float32
    fail_value: np.float32
    shaping: bool
    shaping_beta: np.float32
    shaping_n: np.float32
    shaping_gamma: np.float32


def reward_from_config(cfg: dict) -> RewardCfg:
    """The reward parameters of a validated config."""
    rw = cfg["reward"]
    pick = lambda k, fallback: F32(rw[k] if rw[k] is not None else rw[fallback])
    return RewardCfg(
        kind=rw["kind"],
        goal_beta=pick("goal_beta", "beta"),
        goal_n=pick("goal_n", "n"),
        step_beta=pick("step_beta", "beta"),
        step_n=pick("step_n", "n"),
        step_eps=F32(rw["epsilon"]),
        elbow_offset=F32(rw["elbow_offset"]),
        elbow_gain=F32(rw["elbow_gain"]),
        goal_value=F32(rw["goal_value"]),
        step_value=F32(rw["step_value"]),
        fail_value=F32(rw["fail_value"]),
        shaping=bool(rw["shaping"]),
        shaping_beta=F32(rw["shaping_beta"]),
        shaping_n=F32(rw["shaping_n"]),
        # Unset: the agent's gamma (Ng et al.'s policy-invariant shaping).
        shaping_gamma=F32(cfg["agent"]["gamma"] if rw["shaping_gamma"] is None else rw["shaping_gamma"]),
    )


def reward(p: RewardCfg, d, reached: bool, truncated: bool, q_elbow) -> np.float32:
    """Eq. (4) beta / (1 + d^n) at the goal, eq. (5) -beta d^n - eps elsewhere
    (times the elbow penalty for the authors' variant), or the discrete
    goal / step / fail values.

    The library computes d^n in log space and saturates it at exp(80); the
    test configs stay far below that, so the direct power is used here.
    """
    d = F32(d)
    if p.kind == "discrete":
        return p.goal_value if reached else (p.fail_value if truncated else p.step_value)
    if reached:
        return F32(p.goal_beta / F32(F32(1) + np.power(d, p.goal_n)))
    punish = F32(-F32(p.step_beta * np.power(d, p.step_n)) - p.step_eps)
    if p.kind == "continuous":
        return punish
    q_elbow = F32(q_elbow)
    if q_elbow < 0:
        deg = F32(q_elbow * F32(180.0 / np.pi))
        penalty = F32(p.elbow_offset + F32(p.elbow_gain * abs(deg)))
    else:
        penalty = F32(1)
    return F32(punish * penalty)


def potential(p: RewardCfg, d) -> np.float32:
    """Phi(d) = -beta_Phi d^n_Phi (direct power: the test configs stay far
    below the library's saturation)."""
    return F32(-F32(p.shaping_beta * np.power(F32(d), p.shaping_n)))


def shaping_term(p: RewardCfg, d_prev, d, reached: bool) -> np.float32:
    """F = gamma_s Phi(d') - Phi(d), with Phi = 0 at a reached goal
    (Ng, Harada and Russell 1999)."""
    phi_next = F32(0) if reached else potential(p, d)
    return F32(F32(p.shaping_gamma * phi_next) - potential(p, d_prev))


# -- agents ----------------------------------------------------------------------


def schedule(init, decay, floor, episode: int) -> np.float32:
    """max(init * decay**episode, floor) in float32."""
    v = F32(F32(init) * np.power(F32(decay), F32(episode)))
    return max(v, F32(floor))


def uniform(word) -> np.float32:
    """A uniform in [0, 1) from a word's 24 high bits."""
    return F32(F32(int(word) >> 8) * F32(2.0**-24))


def explores(word, eps, notes: Notes | None) -> bool:
    """The exploration test: the word's high 16 bits / 2^16 < eps."""
    hi = F32(int(word) >> 16) * F32(1.0 / 65536.0)
    if notes is not None:
        notes.margin("explore", abs(float(hi) - float(eps)))
        notes.count("explored", hi < eps)
    return bool(hi < eps)


def tied_maxima(row: np.ndarray, tie_break: str, notes: Notes | None, exact_q: bool) -> list[int]:
    """The maximal entries of a row, noting the margin to the next value."""
    best = max(row)
    ties = [a for a in range(len(row)) if row[a] == best]
    others = [float(best) - float(v) for v in row if v != best]
    if notes is not None:
        notes.count("informed_greedy", bool(others))
        notes.count("tie_to_first", tie_break == "first" and len(ties) > 1)
        if others and not exact_q:
            notes.margin("tie", min(others) / max(abs(float(best)), 1.0))
    return ties


def epsilon_greedy(
    row: np.ndarray,
    eps: np.float32,
    word: int,
    tie_break: str = "random",
    notes: Notes | None = None,
    exact_q: bool = False,
) -> int:
    """Explore when the high 16 bits / 2^16 < eps; the low 16 bits pick, by
    multiply-shift, the random action or which of the tied greedy actions
    (the first of them with ``tie_break == "first"``).

    ``exact_q``: the Q values carry no transcendental rounding, so near-ties
    are decided alike in both programs and are not noted.
    """
    lo = int(word) & 0xFFFF
    if explores(word, eps, notes):
        return (lo * len(row)) >> 16
    ties = tied_maxima(row, tie_break, notes, exact_q)
    return ties[0] if tie_break == "first" else ties[(lo * len(ties)) >> 16]


def joint_epsilon_greedy(
    row: np.ndarray,
    eps: np.float32,
    words,
    J: int,
    A: int,
    tie_break: str,
    notes: Notes | None = None,
    exact_q: bool = False,
) -> int:
    """The centralized agent's joint action from J + 1 words: word 0's high
    bits decide exploration; an exploring joint action takes each joint's
    digit from word j's low 16 bits; a greedy one picks among the tied
    maxima with word J's 24 high bits (or takes the first)."""
    if explores(words[0], eps, notes):
        return sum((((int(words[j]) & 0xFFFF) * A) >> 16) * A**j for j in range(J))
    ties = tied_maxima(row, tie_break, notes, exact_q)
    if tie_break == "first":
        return ties[0]
    return ties[min(int(F32(uniform(words[J]) * F32(len(ties)))), len(ties) - 1)]


def greedy_probabilities(row: np.ndarray, eps: np.float32, tie_break: str) -> np.ndarray:
    """pi(a) = eps / A + (1 - eps) g(a), g uniform over the maximal entries
    (random ties) or on the first of them, in float32."""
    A = len(row)
    best = max(row)
    ties = np.asarray([v == best for v in row], F32)
    if tie_break == "first":
        g = np.zeros(A, F32)
        g[int(np.argmax(ties))] = 1
    else:
        g = (ties / F32(ties.sum())).astype(F32)
    return (F32(eps / F32(A)) + F32(F32(1) - eps) * g).astype(F32)


LOG2_E = F32(1.4426950408889634)


def leniency(temperature, k) -> np.float32:
    """l = 1 - e^{-k T}, as 1 - 2^{-k T log2 e} in float32."""
    return F32(F32(1) - np.exp2(F32(F32(-F32(k) * F32(temperature)) * LOG2_E)))


# -- a run -----------------------------------------------------------------------


@dataclasses.dataclass
class ReferenceResult:
    """Per-episode logs of one run (K episodes), as the library reports them,
    plus what the library does not expose: the actions of every step.

    Attributes:
      steps, success, returns, final_distance, start_distance: [K].
      total_steps: steps over the run.
      q_tables: [N, S, A] final tables (N = J per-joint, 1 centralized).
      goals: [K, 3] each episode's goal.
      trajectories: K arrays [T_e + 1, J]: joints at the start and after
        each step.
      actions: K int arrays [T_e, J]: the per-joint increments taken.
      margins: the smallest distance of any discrete decision of the run to
        its threshold, for the decisions whose inputs carry transcendental
        rounding: ``goal_index`` (| |error| - dead_zone |), ``tolerance``
        (|distance - tolerance|, the position's distance for a pose goal),
        ``angle_tolerance`` (|angle - angle_tolerance|, pose goals),
        ``explore`` (|u - epsilon|, epsilon being
        a float32 power), ``tie`` (greedy gap to the next Q value, relative
        to max(|Q|, 1); not noted where the Q values are exact) and
        ``leniency`` (|u - l|). Where every margin is far above float32
        ulps, the library must take the same decisions.
      events: counts of branches a test may want to see taken:
        ``explored``, ``informed_greedy`` (greedy draws from a row not all
        tied), ``tie_to_first`` (a first-action tie-break among several
        maxima), ``limited`` (a joint wrapped or was clipped),
        ``elbow_blocked`` (within tolerance, but the elbow was negative),
        ``negative_rate`` (a hysteretic alpha_neg update), ``forgiven`` and
        ``applied_negative`` (lenient), ``goal_bootstrap`` (a goal
        transition that bootstrapped), ``shaped`` (a shaping term added).
    """

    steps: np.ndarray
    success: np.ndarray
    returns: np.ndarray
    final_distance: np.ndarray
    start_distance: np.ndarray
    total_steps: int
    q_tables: np.ndarray
    goals: np.ndarray
    trajectories: list
    actions: list
    margins: dict
    events: dict


def numpy_words(key_data, index: int, n_words: int) -> np.ndarray:
    """Draw ``index`` of a run with key data [2] (uint32), in NumPy."""
    return _peer_words(np.asarray(key_data, np.uint32)[None], int(index), int(n_words))[0]


EVENTS = (
    "explored",
    "informed_greedy",
    "tie_to_first",
    "limited",
    "elbow_blocked",
    "negative_rate",
    "forgiven",
    "applied_negative",
    "goal_bootstrap",
    "shaped",
)
MAX_TARGET = ("q_learning", "hysteretic_q", "lenient")


def run_reference(cfg: dict, key_data) -> ReferenceResult:
    """One training run of K episodes.

    Args:
      cfg: a validated config (``dmarl_jax.config.validate``).
      key_data: the run's key as two uint32 words
        (``jax.random.key_data(key)``).

    Returns:
      the run's :class:`ReferenceResult`.
    """
    robot = robot_from_config(cfg)
    J = robot.n_joints
    env, obs_cfg, ag = cfg["env"], cfg["observation"], cfg["agent"]
    increments = f32(np.atleast_1d(cfg["actions"]["increments"]))
    A = len(increments)
    step = f32(np.broadcast_to(f32(cfg["actions"]["step"]), (J,)))
    n_bins, angle_mode = obs_cfg["joint_bins"], obs_cfg["angle"]
    nb = n_states(n_bins) // 27
    dead_zone = F32(obs_cfg["dead_zone"])
    tolerance = F32(env["tolerance"])
    max_steps, K = env["max_steps"], cfg["experiment"]["episodes"]
    learner, tie_break = ag["learner"], ag["tie_break"]
    central = ag["architecture"] == "centralized"
    elbow = cfg["reward"]["elbow_joint"]
    rew = reward_from_config(cfg)
    authors = rew.kind == "authors"
    gamma, alpha_neg = F32(ag["gamma"]), F32(ag["alpha_neg"])
    lenient_k, lenient_decay = F32(ag["lenient_k"]), F32(ag["lenient_decay"])
    # Tables: J agents over 27 nb states and A actions, or one agent over
    # 27 nb^J product states and A^J joint actions.
    goal_mode = env["goal"]
    pose = goal_mode == "pose"
    n_goal = 27 * 27 if pose else 27  # reaching indices
    N, S, AA = (1, n_goal * nb**J, A**J) if central else (J, n_goal * nb, A)
    W = J + 1 if central else J  # words of a selection
    n_words = W + (N if learner == "lenient" else 0)

    n_goal_u = 2 if goal_mode == "annulus" else J
    angle_tol = float(F32(env["angle_tolerance"])) if pose else math.inf
    rho = float(F32(env["angle_scale"])) if pose else 0.0
    g_lo = robot.lower if env["goal_q_low"] is None else f32(np.broadcast_to(f32(env["goal_q_low"]), (J,)))
    g_hi = robot.upper if env["goal_q_high"] is None else f32(np.broadcast_to(f32(env["goal_q_high"]), (J,)))
    goal_z = end_effector(robot, robot.home)[2] if env["goal_z"] == "home" else F32(env["goal_z"])

    def sample_goal(words) -> np.ndarray:
        u = f32([uniform(w) for w in words])
        if goal_mode == "joints":
            return end_effector(robot, f32(g_lo + u * f32(g_hi - g_lo)))
        if pose:
            R, p = tool_pose64(robot, f32(g_lo + u * f32(g_hi - g_lo)))
            return f32(np.concatenate([p, R.reshape(9)]))
        r = F32(F32(env["goal_r_low"]) + u[0] * F32(F32(env["goal_r_high"]) - F32(env["goal_r_low"])))
        phi = F32(F32(env["goal_phi_low"]) + u[1] * F32(F32(env["goal_phi_high"]) - F32(env["goal_phi_low"])))
        x, y = F32(r * np.cos(phi)), F32(r * np.sin(phi))
        if env["first_quadrant"]:
            x, y = abs(x), abs(y)
        return f32([x, y, goal_z])

    notes = Notes()
    for name in EVENTS:
        notes.count(name, False)
    # Discrete rewards with a constant alpha, no shaping and a plain target
    # give Q values built from the same float32 adds and multiplies in both
    # programs.
    exact_q = rew.kind == "discrete" and ag["alpha_decay"] == 1.0 and not rew.shaping and learner != "expected_sarsa"

    def measure(q, goal):
        """(tool position [3], the distance the reward reads, the position's
        distance, the rotation angle, the rotation vector): a pose goal's
        from float64 kinematics, the combined sqrt(d^2 + (rho angle)^2)."""
        if not pose:
            pos = end_effector(robot, q)
            d = distance(goal, pos)
            return pos, d, d, 0.0, None
        R, p = tool_pose64(robot, q)
        d_pos = float(np.linalg.norm(np.float64(goal[:3]) - p))
        angle, rotation = rotation_error64(R, np.float64(goal[3:]).reshape(3, 3))
        return f32(p), F32(math.hypot(d_pos, rho * angle)), F32(d_pos), angle, rotation

    def see(q, pos, goal, rotation):
        if pose:
            return pose_observe(robot, q, pos, goal, rotation, dead_zone, rho, n_bins, angle_mode, notes)
        return observe(robot, q, pos, goal, dead_zone, n_bins, angle_mode, notes)

    def states(per_joint: list[int]) -> list[int]:
        """Each table's state: the agent's own, or the product state (the
        goal index once, then every joint's bin as a base-nb digit)."""
        if not central:
            return per_joint
        g = per_joint[0] // nb
        return [g * nb**J + sum((per_joint[j] % nb) * nb**j for j in range(J))]

    def joint_actions(a: list[int]) -> list[int]:
        return [(a[0] // A**j) % A for j in range(J)] if central else list(a)

    def select(Q, s, eps, words) -> list[int]:
        if central:
            return [joint_epsilon_greedy(Q[0, s[0]], eps, words[:W], J, A, tie_break, notes, exact_q)]
        return [epsilon_greedy(Q[j, s[j]], eps, words[j], tie_break, notes, exact_q) for j in range(J)]

    def target(row, a_next, eps) -> np.float32:
        if learner in MAX_TARGET:
            return max(row)
        if learner == "expected_sarsa":
            return F32(np.sum(greedy_probabilities(row, eps, tie_break) * row, dtype=F32))
        return row[a_next]

    def eps_of(e):
        return schedule(ag["epsilon"], ag["epsilon_decay"], ag["epsilon_min"], e)

    Q = np.full((N, S, AA), F32(ag["q_init"]), F32)
    T = np.full((N, S, AA), F32(ag["lenient_t0"]), F32)  # lenient temperatures
    out_steps = np.zeros(K, np.int32)
    out_success = np.zeros(K, bool)
    out_returns = np.zeros(K, F32)
    out_final = np.zeros(K, F32)
    out_start = np.zeros(K, F32)
    goals = np.zeros((K, 3), F32)  # positions
    trajectories, actions = [], []

    n = 0  # the library's iteration counter: one draw per iteration
    q = robot.home.copy()
    for e in range(K):
        goal = sample_goal(numpy_words(key_data, GOAL_DRAW + e, n_goal_u))
        if env["start"] == "home":
            q = robot.home.copy()
        # Initialise s; choose a from s with the policy derived from Q.
        w = numpy_words(key_data, n, n_words)
        n += 1
        pos, d_prev, _, _, rotation = measure(q, goal)
        out_start[e], goals[e] = d_prev, goal[:3]
        s = states(see(q, pos, goal, rotation))
        eps = eps_of(e)
        a = select(Q, s, eps, w)
        alpha = schedule(ag["alpha"], ag["alpha_decay"], ag["alpha_min"], e)
        ret, t = F32(0), 0
        traj, acts = [q.copy()], []
        while True:
            w = numpy_words(key_data, n, n_words)
            n += 1
            # Take action a, observe r, s'.
            ja = joint_actions(a)
            q_free = f32(q + f32(increments[ja] * step))
            q = limit_joints(robot, q_free)
            # Wrapping an angle already in range moves it by rounding only.
            notes.count("limited", np.max(np.abs(q - q_free)) > 1e-3)
            pos, dist, d_pos, angle, rotation = measure(q, goal)
            t += 1
            notes.margin("tolerance", abs(float(d_pos) - float(tolerance)))
            if pose:
                notes.margin("angle_tolerance", abs(angle - angle_tol))
            reached = bool(d_pos <= tolerance) and angle <= angle_tol and (not authors or q[elbow] >= 0)
            notes.count("elbow_blocked", d_pos <= tolerance and angle <= angle_tol and not reached)
            truncated = t >= max_steps and not reached
            r = reward(rew, dist, reached, truncated, q[elbow])
            if rew.shaping:
                r = F32(r + shaping_term(rew, d_prev, dist, reached))
                notes.count("shaped")
            d_prev = dist
            s2 = states(see(q, pos, goal, rotation))
            # Choose a' from s' with the policy derived from Q (before the update).
            a2 = select(Q, s2, eps, w)
            for i in range(N):
                # No bootstrap at termination (unless bootstrap_terminal);
                # truncation is not terminal.
                disc = F32(0) if (reached and not ag["bootstrap_terminal"]) else gamma
                notes.count("goal_bootstrap", reached and ag["bootstrap_terminal"])
                boot = target(Q[i, s2[i]], a2[i], eps)
                delta = F32(F32(r + F32(disc * boot)) - Q[i, s[i], a[i]])
                if learner in ("hysteretic", "hysteretic_q"):
                    rate = alpha_neg if delta < 0 else alpha
                    notes.count("negative_rate", delta < 0)
                    inc = F32(rate * delta)
                elif learner == "lenient":
                    u = uniform(w[W + i])
                    lenience = leniency(T[i, s[i], a[i]], lenient_k)
                    if delta < 0:
                        notes.margin("leniency", abs(float(u) - float(lenience)))
                    apply = delta >= 0 or u >= lenience
                    notes.count("forgiven", not apply)
                    notes.count("applied_negative", apply and delta < 0)
                    inc = F32(alpha * delta) if apply else F32(0)
                    T[i, s[i], a[i]] = F32(T[i, s[i], a[i]] * lenient_decay)
                else:
                    inc = F32(alpha * delta)
                Q[i, s[i], a[i]] = F32(Q[i, s[i], a[i]] + inc)
            ret = F32(ret + r)
            traj.append(q.copy())
            acts.append(ja)
            if reached or truncated:
                break
            s, a = s2, a2
        out_steps[e], out_success[e], out_returns[e], out_final[e] = t, reached, ret, dist
        trajectories.append(np.stack(traj))
        actions.append(np.asarray(acts, np.int32))

    return ReferenceResult(
        steps=out_steps,
        success=out_success,
        returns=out_returns,
        final_distance=out_final,
        start_distance=out_start,
        total_steps=int(out_steps.sum()),
        q_tables=Q,
        goals=goals,
        trajectories=trajectories,
        actions=actions,
        margins=notes.margins,
        events=notes.events,
    )
