"""An independent plain-NumPy MA-SARSA run, to check ``dmarl_jax.train``.

The reference is written from the paper's MA-SARSA pseudo-code (Fig. 4) and
the config schema, not from the library's functions: it builds its own DH
tables, multiplies 4x4 DH matrices for the forward kinematics, and runs one
Python loop over episodes and steps. Only the random words come from the
library (:func:`dmarl_jax.train.draw_words`), so that both programs see the
same randomness; :class:`LibraryWords` is the one place JAX is used.

Everything the library keeps in float32 is float32 here too. XLA's float32
sin/cos/exp/log differ from NumPy's in the last ulps, so continuous outputs
agree to a tolerance while discrete ones (actions, episode lengths,
successes) agree exactly unless a comparison lands within an ulp of its
threshold (a sign of the goal error, the tolerance, a Q-value tie).

Draws: the goal of episode e comes from draw ``GOAL_DRAW + e`` (its
uniforms); the library's loop iterations use draws 0, 1, 2, ... in order,
one per iteration, and an iteration either starts an episode (its J words
choose the first actions) or takes a step (its J words choose a' at s').
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

F32 = np.float32
PI = F32(np.pi)
TWO_PI = F32(2.0 * np.pi)

# Paper Table 1 and Table 2.
PLANAR_3LINK_LENGTHS = (8.625, 8.625, 6.125)
SCARA_LINK_LENGTHS = (20.0, 20.0)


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

    @property
    def n_joints(self) -> int:
        """Number of joints J."""
        return len(self.a)


def robot_from_config(cfg: dict) -> DHRobot:
    """The chain a config names (paper Tables 1 and 2, SCARA limits of the
    authors' code)."""
    r = cfg["robot"]
    if r["name"] == "scara":
        d4 = r["d4_max"]
        return DHRobot(
            theta=f32([0, 0, 0, 0]), d=f32([0, 0, 0, 0]),
            a=f32([SCARA_LINK_LENGTHS[0], SCARA_LINK_LENGTHS[1], 0, 0]),
            alpha=f32([0, np.pi, 0, 0]),
            prismatic=np.array([False, False, False, True]),
            lower=f32([-np.pi, -np.pi, -np.pi, 0]), upper=f32([np.pi, np.pi, np.pi, d4]),
            wrap=np.zeros(4, bool), home=f32([0, 0, 0, d4]),
        )
    n = 3 if r["name"] == "planar_3link" else r["n_links"]
    lengths = r["lengths"]
    if lengths is None:
        # Other chain lengths keep the paper arm's total reach.
        lengths = PLANAR_3LINK_LENGTHS if n == 3 else [sum(PLANAR_3LINK_LENGTHS) / n] * n
    zeros = f32(np.zeros(n))
    return DHRobot(
        theta=zeros, d=zeros, a=f32(lengths), alpha=zeros,
        prismatic=np.zeros(n, bool),
        lower=f32(np.full(n, -np.pi)), upper=f32(np.full(n, np.pi)),
        wrap=np.full(n, r["joints"] == "continuous"), home=zeros,
    )


def dh_product64(theta, d, a, alpha, prismatic, q):
    """float64 reference: product of Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    T = np.eye(4)
    for i in range(len(a)):
        th = theta[i] + (0.0 if prismatic[i] else q[i])
        di = d[i] + (q[i] if prismatic[i] else 0.0)
        Rz = np.array([[np.cos(th), -np.sin(th), 0, 0], [np.sin(th), np.cos(th), 0, 0],
                       [0, 0, 1, 0], [0, 0, 0, 1]])
        Tz = np.eye(4); Tz[2, 3] = di
        Tx = np.eye(4); Tx[0, 3] = a[i]
        ca, sa = np.cos(alpha[i]), np.sin(alpha[i])
        Rx = np.array([[1, 0, 0, 0], [0, ca, -sa, 0], [0, sa, ca, 0], [0, 0, 0, 1]])
        T = T @ Rz @ Tz @ Tx @ Rx
    return T


def dh_matrix(theta, d, a, alpha) -> np.ndarray:
    """One standard DH link transform Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct, st = np.cos(F32(theta)), np.sin(F32(theta))
    ca, sa = np.cos(F32(alpha)), np.sin(F32(alpha))
    return f32([
        [ct, -st * ca, st * sa, F32(a) * ct],
        [st, ct * ca, -ct * sa, F32(a) * st],
        [0.0, sa, ca, d],
        [0.0, 0.0, 0.0, 1.0],
    ])


def end_effector(robot: DHRobot, q: np.ndarray) -> np.ndarray:
    """[3] tool position: the last column of A_1 A_2 ... A_J."""
    T = np.eye(4, dtype=F32)
    for i in range(robot.n_joints):
        theta = robot.theta[i] + (F32(0) if robot.prismatic[i] else q[i])
        d = robot.d[i] + (q[i] if robot.prismatic[i] else F32(0))
        T = T @ dh_matrix(theta, d, robot.a[i], robot.alpha[i])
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


def observe(robot, q, pos, goal, dead_zone, n_bins, angle_mode, notes=None) -> list[int]:
    """Each agent's state: the shared reaching index and its own joint bin."""
    g = reaching_index(pos, goal, dead_zone, notes)
    return [g * max(n_bins, 1) + joint_bin(robot, q, j, n_bins, angle_mode)
            for j in range(robot.n_joints)]


def n_states(n_bins: int) -> int:
    """States of one agent's table: 27 reaching indices times its bins."""
    return 27 * max(n_bins, 1)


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


def reward_from_config(cfg: dict) -> RewardCfg:
    """The reward parameters of a validated config."""
    rw = cfg["reward"]
    pick = lambda k, fallback: F32(rw[k] if rw[k] is not None else rw[fallback])
    return RewardCfg(
        kind=rw["kind"], goal_beta=pick("goal_beta", "beta"), goal_n=pick("goal_n", "n"),
        step_beta=pick("step_beta", "beta"), step_n=pick("step_n", "n"),
        step_eps=F32(rw["epsilon"]), elbow_offset=F32(rw["elbow_offset"]),
        elbow_gain=F32(rw["elbow_gain"]), goal_value=F32(rw["goal_value"]),
        step_value=F32(rw["step_value"]), fail_value=F32(rw["fail_value"]),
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


# -- agents ----------------------------------------------------------------------

def schedule(init, decay, floor, episode: int) -> np.float32:
    """max(init * decay**episode, floor) in float32."""
    v = F32(F32(init) * np.power(F32(decay), F32(episode)))
    return max(v, F32(floor))


def epsilon_greedy(row: np.ndarray, eps: np.float32, word: int,
                   notes: Notes | None = None, exact_q: bool = False) -> int:
    """Explore when the high 16 bits / 2^16 < eps; the low 16 bits pick, by
    multiply-shift, the random action or which of the tied greedy actions.

    ``exact_q``: the Q values carry no transcendental rounding, so near-ties
    are decided alike in both programs and are not noted.
    """
    word = int(word)
    hi = F32(word >> 16) * F32(1.0 / 65536.0)
    lo = word & 0xFFFF
    n_actions = len(row)
    if notes is not None:
        notes.margin("explore", abs(float(hi) - float(eps)))
        notes.count("explored", hi < eps)
    if hi < eps:
        return (lo * n_actions) >> 16
    best = max(row)
    ties = [a for a in range(n_actions) if row[a] == best]
    others = [float(best) - float(v) for v in row if v != best]
    if notes is not None:
        notes.count("informed_greedy", bool(others))
        if others and not exact_q:
            notes.margin("tie", min(others) / max(abs(float(best)), 1.0))
    return ties[(lo * len(ties)) >> 16]


# -- a run -----------------------------------------------------------------------

@dataclasses.dataclass
class ReferenceResult:
    """Per-episode logs of one run (K episodes), as the library reports them,
    plus what the library does not expose: the actions of every step.

    Attributes:
      steps, success, returns, final_distance, start_distance: [K].
      total_steps: steps over the run.
      q_tables: [J, S, A] final tables.
      goals: [K, 3] each episode's goal.
      trajectories: K arrays [T_e + 1, J]: joints at the start and after
        each step.
      actions: K int arrays [T_e, J]: the joint actions taken.
      margins: the smallest distance of any discrete decision of the run to
        its threshold, for the decisions whose inputs carry transcendental
        rounding: ``goal_index`` (| |error| - dead_zone |), ``tolerance``
        (|distance - tolerance|), ``explore`` (|u - epsilon|, epsilon being
        a float32 power) and ``tie`` (greedy gap to the next Q value,
        relative to max(|Q|, 1); not noted where the Q values are exact).
        Where every margin is far above float32 ulps, the library must take
        the same decisions.
      events: counts of branches a test may want to see taken:
        ``explored`` (epsilon-greedy draws that explored),
        ``informed_greedy`` (greedy draws from a row not all tied), ``limited``
        (steps where a joint wrapped or was clipped), ``elbow_blocked``
        (steps within tolerance that did not end the episode because the
        elbow was negative, authors reward).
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


class LibraryWords:
    """``words_fn(key, index, n_words)``: the library's random words of draw
    ``index`` as a NumPy uint32 array, through one jitted
    :func:`dmarl_jax.train.draw_words` per word count (an eager call costs
    far more than the rest of a reference step)."""

    def __init__(self):
        import jax  # noqa: PLC0415 (JAX only for the random words)
        from dmarl_jax.train import draw_words  # noqa: PLC0415

        self._draw = jax.jit(draw_words, static_argnums=2)

    def __call__(self, key, index: int, n_words: int) -> np.ndarray:
        return np.asarray(self._draw(key, np.uint32(index), int(n_words)), dtype=np.uint32)


def run_reference(cfg: dict, key, words_fn=None) -> ReferenceResult:
    """One MA-SARSA (or Q-learning / hysteretic) run of K episodes.

    Args:
      cfg: a validated config (``dmarl_jax.config.validate``).
      key: the run's key, passed through to ``words_fn`` only.
      words_fn: ``(key, index, n_words) -> uint32 [n_words]``; defaults to
        the library's draws (:class:`LibraryWords`).

    Returns:
      the run's :class:`ReferenceResult`.
    """
    words_fn = LibraryWords() if words_fn is None else words_fn
    robot = robot_from_config(cfg)
    J = robot.n_joints
    env, obs_cfg, ag = cfg["env"], cfg["observation"], cfg["agent"]
    increments = f32(np.atleast_1d(cfg["actions"]["increments"]))
    A = len(increments)
    step = f32(np.broadcast_to(f32(cfg["actions"]["step"]), (J,)))
    n_bins, angle_mode = obs_cfg["joint_bins"], obs_cfg["angle"]
    dead_zone = F32(obs_cfg["dead_zone"])
    tolerance = F32(env["tolerance"])
    max_steps, K = env["max_steps"], cfg["experiment"]["episodes"]
    learner = ag["learner"]
    elbow = cfg["reward"]["elbow_joint"]
    rew = reward_from_config(cfg)
    authors = rew.kind == "authors"
    gamma, alpha_neg = F32(ag["gamma"]), F32(ag["alpha_neg"])
    S = n_states(n_bins)

    goal_mode = env["goal"]
    n_goal_u = J if goal_mode == "joints" else 2
    n_words = J
    g_lo = robot.lower if env["goal_q_low"] is None else f32(np.broadcast_to(f32(env["goal_q_low"]), (J,)))
    g_hi = robot.upper if env["goal_q_high"] is None else f32(np.broadcast_to(f32(env["goal_q_high"]), (J,)))
    goal_z = end_effector(robot, robot.home)[2] if env["goal_z"] == "home" else F32(env["goal_z"])

    def sample_goal(words) -> np.ndarray:
        u = f32([F32(int(w) >> 8) * F32(2.0 ** -24) for w in words])
        if goal_mode == "joints":
            return end_effector(robot, f32(g_lo + u * f32(g_hi - g_lo)))
        r = F32(F32(env["goal_r_low"]) + u[0] * F32(F32(env["goal_r_high"]) - F32(env["goal_r_low"])))
        phi = F32(F32(env["goal_phi_low"])
                  + u[1] * F32(F32(env["goal_phi_high"]) - F32(env["goal_phi_low"])))
        x, y = F32(r * np.cos(phi)), F32(r * np.sin(phi))
        if env["first_quadrant"]:
            x, y = abs(x), abs(y)
        return f32([x, y, goal_z])

    notes = Notes()
    for name in ("explored", "informed_greedy", "limited", "elbow_blocked"):
        notes.count(name, False)
    # Discrete rewards with a constant alpha give Q values built from the
    # same float32 adds and multiplies in both programs.
    exact_q = rew.kind == "discrete" and ag["alpha_decay"] == 1.0

    def select(Q, s, eps, words) -> list[int]:
        return [epsilon_greedy(Q[j, s[j]], eps, words[j], notes, exact_q) for j in range(J)]

    def eps_of(e):
        return schedule(ag["epsilon"], ag["epsilon_decay"], ag["epsilon_min"], e)

    Q = np.full((J, S, A), F32(ag["q_init"]), F32)
    out_steps = np.zeros(K, np.int32)
    out_success = np.zeros(K, bool)
    out_returns = np.zeros(K, F32)
    out_final = np.zeros(K, F32)
    out_start = np.zeros(K, F32)
    goals = np.zeros((K, 3), F32)
    trajectories, actions = [], []

    from dmarl_jax.train import GOAL_DRAW  # noqa: PLC0415 (a constant, not logic)

    n = 0  # the library's iteration counter: one draw per iteration
    q = robot.home.copy()
    for e in range(K):
        goal = sample_goal(words_fn(key, GOAL_DRAW + e, n_goal_u))
        if env["start"] == "home":
            q = robot.home.copy()
        # Initialise s; choose a from s with the policy derived from Q.
        w = words_fn(key, n, n_words)
        n += 1
        pos = end_effector(robot, q)
        out_start[e], goals[e] = distance(goal, pos), goal
        s = observe(robot, q, pos, goal, dead_zone, n_bins, angle_mode, notes)
        a = select(Q, s, eps_of(e), w[:J])
        alpha = schedule(ag["alpha"], ag["alpha_decay"], ag["alpha_min"], e)
        eps = eps_of(e)
        ret, t = F32(0), 0
        traj, acts = [q.copy()], []
        while True:
            w = words_fn(key, n, n_words)
            n += 1
            # Take action a, observe r, s'.
            q_free = f32(q + f32(increments[a] * step))
            q = limit_joints(robot, q_free)
            # Wrapping an angle already in range moves it by rounding only.
            notes.count("limited", np.max(np.abs(q - q_free)) > 1e-3)
            pos = end_effector(robot, q)
            dist = distance(goal, pos)
            t += 1
            notes.margin("tolerance", abs(float(dist) - float(tolerance)))
            reached = bool(dist <= tolerance) and (not authors or q[elbow] >= 0)
            notes.count("elbow_blocked", dist <= tolerance and not reached)
            truncated = t >= max_steps and not reached
            r = reward(rew, dist, reached, truncated, q[elbow])
            s2 = observe(robot, q, pos, goal, dead_zone, n_bins, angle_mode, notes)
            # Choose a' from s' with the policy derived from Q (before the update).
            a2 = select(Q, s2, eps, w[:J])
            for j in range(J):
                # No bootstrap at termination; truncation is not terminal.
                if learner == "q_learning":
                    boot = max(Q[j, s2[j]])
                else:
                    boot = Q[j, s2[j], a2[j]]
                disc = F32(0) if reached else gamma
                delta = F32(F32(r + F32(disc * boot)) - Q[j, s[j], a[j]])
                rate = alpha_neg if (learner == "hysteretic" and delta < 0) else alpha
                Q[j, s[j], a[j]] = F32(Q[j, s[j], a[j]] + F32(rate * delta))
            ret = F32(ret + r)
            traj.append(q.copy())
            acts.append(list(a))
            if reached or truncated:
                break
            s, a = s2, a2
        out_steps[e], out_success[e], out_returns[e], out_final[e] = t, reached, ret, dist
        trajectories.append(np.stack(traj))
        actions.append(np.asarray(acts, np.int32))

    return ReferenceResult(
        steps=out_steps, success=out_success, returns=out_returns, final_distance=out_final,
        start_distance=out_start, total_steps=int(out_steps.sum()), q_tables=Q, goals=goals,
        trajectories=trajectories, actions=actions,
        margins=notes.margins, events=notes.events,
    )
