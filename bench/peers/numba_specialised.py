"""MA-SARSA one run at a time in Numba, one kernel per benchmarked protocol.

``bench/peers/numba_loop.py`` is general: it reads the learner, the reward
kind and the robot at run time and loops over the Threefry rounds through a
table. A researcher who studies one protocol writes the loop for that
protocol only; these kernels are that peer, one per paper protocol the
throughput benchmark runs:

* ``planar``: the three-link planar arm of ``configs/paper_planar.toml``
  (continuous joints wrapped into [-pi, pi), annulus goals in the first
  quadrant, every episode from home, the goal reaching index as the state,
  eq. (4)/(5) with n = 2, SARSA);
* ``scara``: the SCARA of ``configs/paper_scara.toml`` (clipped joints, the
  prismatic d4 along -z, goal z of the home pose, the authors' reward with
  d^2 at the goal, d^5 elsewhere and the elbow penalty, success only with
  the elbow >= 0, SARSA).

Each kernel is compiled for one config: its numbers (link lengths, the
action increments, tolerance, step limit, reward constants, gamma, the
per-episode epsilon thresholds and learning rates, the episode count) are
compile-time constants, and nothing is decided at run time but the
learning itself. The joints, goal errors and actions are scalar locals; the
Threefry-2x32 rounds are written out with their rotation constants, both
blocks of a draw in one straight-line piece of code; powers of the distance
are products; every quantity the library keeps in float32 is float32 here
(the reward included, as the library computes it). The runs go one after
another on one core, or spread over the cores with ``prange``.

The decisions are the library's: the same words (draw n for the loop's
iteration n, draw GOAL_DRAW + e for episode e's goal), the same
epsilon-greedy test and tie-break, the same termination and truncation,
the same float32 joint path (the wrap is NumPy's ``mod`` bit for bit). The
TD update follows the library's order of operations, delta = (r + gamma Q')
- Q, then Q + alpha delta, each rounded to float32. What differs is the
last ulps of sin/cos (the compiler's math library against XLA's) and of the
rewards' powers (products against the library's exp2/log2), so continuous
values agree to float32 tolerance (tests/test_peers.py).

Importing this module needs numba (``pip install -e ".[bench]"``).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from bench.peers.common import F32, GOAL_DRAW, PI, TWO_PI, PeerResult, Problem, explore_threshold

_U32 = np.uint32
_PARITY = np.uint32(0x1BD11BDA)
_U24 = F32(2.0**-24)
_DEG = F32(180.0 / np.pi)  # as jnp.degrees

PROTOCOLS = ("planar", "scara")


# -- Threefry-2x32, 20 rounds, written out ---------------------------------------------


@njit(inline="always")
def _mix(x0, x1, r):
    """One round: x0 += x1; x1 = rotl(x1, r) ^ x0 (32-bit words)."""
    x0 = _U32(x0 + x1)
    x1 = _U32(_U32((x1 << r) | (x1 >> (32 - r))) ^ x0)
    return x0, x1


@njit(inline="always")
def _threefry(ks0, ks1, ks2, c0, c1):
    """Threefry-2x32 of the counter (c0, c1) under the key (ks0, ks1);
    ks2 = ks0 ^ ks1 ^ parity, computed once per run."""
    x0 = _U32(c0 + ks0)
    x1 = _U32(c1 + ks1)
    x0, x1 = _mix(x0, x1, 13)
    x0, x1 = _mix(x0, x1, 15)
    x0, x1 = _mix(x0, x1, 26)
    x0, x1 = _mix(x0, x1, 6)
    x0 = _U32(x0 + ks1)
    x1 = _U32(x1 + ks2 + _U32(1))
    x0, x1 = _mix(x0, x1, 17)
    x0, x1 = _mix(x0, x1, 29)
    x0, x1 = _mix(x0, x1, 16)
    x0, x1 = _mix(x0, x1, 24)
    x0 = _U32(x0 + ks2)
    x1 = _U32(x1 + ks0 + _U32(2))
    x0, x1 = _mix(x0, x1, 13)
    x0, x1 = _mix(x0, x1, 15)
    x0, x1 = _mix(x0, x1, 26)
    x0, x1 = _mix(x0, x1, 6)
    x0 = _U32(x0 + ks0)
    x1 = _U32(x1 + ks1 + _U32(3))
    x0, x1 = _mix(x0, x1, 17)
    x0, x1 = _mix(x0, x1, 29)
    x0, x1 = _mix(x0, x1, 16)
    x0, x1 = _mix(x0, x1, 24)
    x0 = _U32(x0 + ks1)
    x1 = _U32(x1 + ks2 + _U32(4))
    x0, x1 = _mix(x0, x1, 13)
    x0, x1 = _mix(x0, x1, 15)
    x0, x1 = _mix(x0, x1, 26)
    x0, x1 = _mix(x0, x1, 6)
    x0 = _U32(x0 + ks2)
    x1 = _U32(x1 + ks0 + _U32(5))
    return x0, x1


@njit(inline="always")
def _words4(ks0, ks1, ks2, index):
    """The four words of draw ``index``: block b = Threefry(index, b) gives
    words b and 2 + b (a three-word draw drops the last)."""
    c = _U32(index)
    a0, a1 = _threefry(ks0, ks1, ks2, c, _U32(0))
    b0, b1 = _threefry(ks0, ks1, ks2, c, _U32(1))
    return a0, b0, a1, b1


@njit(inline="always")
def _uniform(w):
    """float32 (w >> 8) / 2**24, as the library's goal uniforms."""
    return F32(w >> _U32(8)) * _U24


@njit
def threefry_words(k0, k1, index, n_words):
    """Test hook: [n_words] uint32 words of draw ``index`` (n_words <= 4)
    from the written-out cipher, laid out as the library's."""
    ks0, ks1 = _U32(k0), _U32(k1)
    ks2 = _U32(ks0 ^ ks1 ^ _PARITY)
    out = np.zeros(n_words, np.uint32)
    if n_words <= 2:
        y0, y1 = _threefry(ks0, ks1, ks2, _U32(index), _U32(0))
        out[0] = y0
        if n_words == 2:
            out[1] = y1
        return out
    w = _words4(ks0, ks1, ks2, index)
    for i in range(n_words):
        out[i] = w[i]
    return out


# -- shared pieces of a step -------------------------------------------------------------


@njit(inline="always")
def wrap(x):
    """``mod(x + pi, 2 pi) - pi`` in float32, bit for bit, for |x| below
    3 pi by a margin (tests/test_peers.py checks |x| < 2.9 pi; a wrapped
    joint plus an increment below pi stays under 2 pi): ``fmod`` of x + pi
    is then x + pi itself or x + pi - 2 pi (exact), and the sign fix-up the
    one rounded addition of 2 pi."""
    y = F32(x + PI)
    if y >= TWO_PI:
        y = F32(y - TWO_PI)
    elif y < F32(0.0):
        y = F32(y + TWO_PI)
    return F32(y - PI)


@njit
def wrap_many(x):
    """Test hook: :func:`wrap` of every float32 in x."""
    out = np.empty_like(x)
    for i in range(x.shape[0]):
        out[i] = wrap(x[i])
    return out


@njit(inline="always")
def _sign3(err):
    """0, 1 or 2: the goal error's sign (dead zone 0)."""
    return 2 if err > F32(0.0) else (0 if err < F32(0.0) else 1)


def _make_select(A: int):
    """Epsilon-greedy on one row Q[j, s] from one word with A actions baked
    in; returns (action, Q[j, s, action])."""

    @njit(inline="always")
    def select(Q, j, s, w, thr):
        lo = np.int64(w & _U32(0xFFFF))
        if np.int64(w) < thr:
            a = (lo * A) >> 16
            return a, Q[j, s, a]
        m = Q[j, s, 0]
        for i in range(1, A):
            m = max(m, Q[j, s, i])
        n_ties = 0
        for i in range(A):
            if Q[j, s, i] == m:
                n_ties += 1
        k = (lo * n_ties) >> 16
        seen = 0
        a = 0
        for i in range(A):
            if Q[j, s, i] == m:
                if seen == k:
                    a = i
                seen += 1
        return a, Q[j, s, a]

    return select


# -- the protocols -------------------------------------------------------------------


def _check(cfg: dict, p: Problem):
    """The structure the kernel of p's robot fixes: raises
    NotImplementedError where the config asks for another."""
    ag, obs = cfg["agent"], cfg["observation"]
    robot = p.robot
    reward_kind = "continuous" if robot == "planar" else "authors"
    wrong = []
    if robot == "planar" and (p.J != 3 or not p.wrap.all()):
        wrong.append("a planar arm other than three continuous joints")
    if (
        p.learner != "sarsa"
        or ag["architecture"] != "per_joint"
        or ag["tie_break"] != "random"
        or ag["bootstrap_terminal"]
    ):
        wrong.append("a learner other than per-joint SARSA with random ties")
    if p.reward_kind != reward_kind or cfg["reward"]["shaping"]:
        wrong.append(f"a reward other than {reward_kind} without shaping")
    if p.goal_mode != "annulus" or not p.first_quadrant or p.start != "home":
        wrong.append("goals other than first-quadrant annuli from home")
    if obs["joint_bins"] not in (0, 1) or float(p.dead_zone) != 0.0:
        wrong.append("states other than the goal reaching index with no dead zone")
    if robot == "planar" and float(p.goal_z) != 0.0:
        wrong.append("goals off the arm's plane")
    if float(p.goal_n) != 2.0:
        wrong.append("a goal exponent other than 2")
    if float(p.step_n) != (2.0 if robot == "planar" else 5.0):
        wrong.append(f"a step exponent other than {2 if robot == 'planar' else 5}")
    if robot == "scara" and p.elbow != 1:
        wrong.append("an elbow other than joint 1")
    if not p.direct_power_ok(p.step_beta, p.step_n) or not p.direct_power_ok(1.0, p.goal_n):
        wrong.append("powers that reach the library's saturation point")
    if robot == "planar" and float(np.max(np.abs(p.inc))) >= float(PI):
        wrong.append("increments of pi or more (the wrap's range)")
    if wrong:
        raise NotImplementedError(f"the {robot} kernel runs the paper's {robot} protocol, not: " + "; ".join(wrong))


def _planar_kernels(p: Problem):
    """(one-core, every-core) kernels of the planar paper protocol with
    p's numbers baked in."""
    A, S, K = p.A, p.S, p.K
    L0, L1, L2 = (F32(v) for v in p.lengths)
    INC = np.ascontiguousarray(p.inc, F32)  # [3, A]
    TOL, GAMMA, Q_INIT = F32(p.tolerance), F32(p.gamma), F32(p.q_init)
    MAX_STEPS = int(p.max_steps)
    R_LOW, R_SPAN, PHI_LOW, PHI_SPAN = F32(p.r_low), F32(p.r_span), F32(p.phi_low), F32(p.phi_span)
    GOAL_BETA, STEP_BETA, STEP_EPS = F32(p.goal_beta), F32(p.step_beta), F32(p.step_eps)
    THR = explore_threshold(p.eps_table).astype(np.int64)
    ALPHA = p.alpha_table.astype(F32)
    ONE = F32(1.0)
    select = _make_select(A)

    @njit(inline="always")
    def position(q0, q1, q2):
        c = q0
        x = F32(L0 * np.cos(c))
        y = F32(L0 * np.sin(c))
        c = F32(c + q1)
        x = F32(x + F32(L1 * np.cos(c)))
        y = F32(y + F32(L1 * np.sin(c)))
        c = F32(c + q2)
        x = F32(x + F32(L2 * np.cos(c)))
        y = F32(y + F32(L2 * np.sin(c)))
        return x, y

    @njit(error_model="numpy")
    def run(k0, k1, steps, success, returns, final_d, start_d, Q):
        for j in range(3):
            for s in range(S):
                for i in range(A):
                    Q[j, s, i] = Q_INIT
        ks0, ks1 = _U32(k0), _U32(k1)
        ks2 = _U32(ks0 ^ ks1 ^ _PARITY)
        n = 0
        for e in range(K):
            g0, g1 = _threefry(ks0, ks1, ks2, _U32(GOAL_DRAW + e), _U32(0))
            r = F32(R_LOW + F32(_uniform(g0) * R_SPAN))
            phi = F32(PHI_LOW + F32(_uniform(g1) * PHI_SPAN))
            gx = abs(F32(r * np.cos(phi)))
            gy = abs(F32(r * np.sin(phi)))
            thr = THR[e]
            alpha = ALPHA[e]
            # The reset iteration: home pose, its state, the first actions.
            w0, w1, w2, _ = _words4(ks0, ks1, ks2, n)
            n += 1
            q0 = q1 = q2 = F32(0.0)
            x, y = position(q0, q1, q2)
            ex = F32(gx - x)
            ey = F32(gy - y)
            start_d[e] = np.sqrt(F32(F32(ex * ex) + F32(ey * ey)))
            s = 9 * _sign3(ex) + 3 * _sign3(ey) + 1  # z: goal and tool in the plane
            a0, _ = select(Q, 0, s, w0, thr)
            a1, _ = select(Q, 1, s, w1, thr)
            a2, _ = select(Q, 2, s, w2, thr)
            ret = F32(0.0)
            t = 0
            while True:
                w0, w1, w2, _ = _words4(ks0, ks1, ks2, n)
                n += 1
                q0 = wrap(F32(q0 + INC[0, a0]))
                q1 = wrap(F32(q1 + INC[1, a1]))
                q2 = wrap(F32(q2 + INC[2, a2]))
                x, y = position(q0, q1, q2)
                ex = F32(gx - x)
                ey = F32(gy - y)
                d2 = F32(F32(ex * ex) + F32(ey * ey))
                d = np.sqrt(d2)
                t += 1
                reached = d <= TOL
                dd = F32(d * d)
                if reached:
                    rw = F32(GOAL_BETA / F32(ONE + dd))
                else:
                    rw = F32(F32(-F32(STEP_BETA * dd)) - STEP_EPS)
                ret = F32(ret + rw)
                s2 = 9 * _sign3(ex) + 3 * _sign3(ey) + 1
                b0, v0 = select(Q, 0, s2, w0, thr)
                b1, v1 = select(Q, 1, s2, w1, thr)
                b2, v2 = select(Q, 2, s2, w2, thr)
                if reached:
                    t0 = t1 = t2 = rw
                else:
                    t0 = F32(rw + F32(GAMMA * v0))
                    t1 = F32(rw + F32(GAMMA * v1))
                    t2 = F32(rw + F32(GAMMA * v2))
                qa = Q[0, s, a0]
                Q[0, s, a0] = F32(qa + F32(alpha * F32(t0 - qa)))
                qa = Q[1, s, a1]
                Q[1, s, a1] = F32(qa + F32(alpha * F32(t1 - qa)))
                qa = Q[2, s, a2]
                Q[2, s, a2] = F32(qa + F32(alpha * F32(t2 - qa)))
                if reached or t >= MAX_STEPS:
                    break
                s = s2
                a0, a1, a2 = b0, b1, b2
            steps[e] = t
            success[e] = reached
            returns[e] = ret
            final_d[e] = d

    return _runs(run, False), _runs(run, True)


def _scara_kernels(p: Problem):
    """(one-core, every-core) kernels of the SCARA paper protocol with p's
    numbers baked in."""
    A, S, K = p.A, p.S, p.K
    L0, L1 = (F32(v) for v in p.lengths)
    INC = np.ascontiguousarray(p.inc, F32)  # [4, A]
    LO0, LO1, LO2, LO3 = (F32(v) for v in p.lower)
    HI0, HI1, HI2, HI3 = (F32(v) for v in p.upper)
    H0, H1, H2, H3 = (F32(v) for v in p.home)
    TOL, GAMMA, Q_INIT = F32(p.tolerance), F32(p.gamma), F32(p.q_init)
    MAX_STEPS = int(p.max_steps)
    R_LOW, R_SPAN, PHI_LOW, PHI_SPAN = F32(p.r_low), F32(p.r_span), F32(p.phi_low), F32(p.phi_span)
    GOAL_Z = F32(p.goal_z)
    GOAL_BETA, STEP_BETA, STEP_EPS = F32(p.goal_beta), F32(p.step_beta), F32(p.step_eps)
    ELBOW_OFFSET, ELBOW_GAIN = F32(p.elbow_offset), F32(p.elbow_gain)
    THR = explore_threshold(p.eps_table).astype(np.int64)
    ALPHA = p.alpha_table.astype(F32)
    ONE = F32(1.0)
    select = _make_select(A)

    @njit(inline="always")
    def clip(v, lo, hi):
        return min(max(v, lo), hi)

    @njit(inline="always")
    def position(q0, q1):
        c12 = F32(q0 + q1)
        x = F32(F32(L0 * np.cos(q0)) + F32(L1 * np.cos(c12)))
        y = F32(F32(L0 * np.sin(q0)) + F32(L1 * np.sin(c12)))
        return x, y

    @njit(error_model="numpy")
    def run(k0, k1, steps, success, returns, final_d, start_d, Q):
        for j in range(4):
            for s in range(S):
                for i in range(A):
                    Q[j, s, i] = Q_INIT
        ks0, ks1 = _U32(k0), _U32(k1)
        ks2 = _U32(ks0 ^ ks1 ^ _PARITY)
        n = 0
        for e in range(K):
            g0, g1 = _threefry(ks0, ks1, ks2, _U32(GOAL_DRAW + e), _U32(0))
            r = F32(R_LOW + F32(_uniform(g0) * R_SPAN))
            phi = F32(PHI_LOW + F32(_uniform(g1) * PHI_SPAN))
            gx = abs(F32(r * np.cos(phi)))
            gy = abs(F32(r * np.sin(phi)))
            thr = THR[e]
            alpha = ALPHA[e]
            w0, w1, w2, w3 = _words4(ks0, ks1, ks2, n)
            n += 1
            q0, q1, q2, q3 = H0, H1, H2, H3
            x, y = position(q0, q1)
            ex = F32(gx - x)
            ey = F32(gy - y)
            ez = F32(GOAL_Z + q3)  # goal z - tool z, the tool at -d4
            start_d[e] = np.sqrt(F32(F32(F32(ex * ex) + F32(ey * ey)) + F32(ez * ez)))
            s = 9 * _sign3(ex) + 3 * _sign3(ey) + _sign3(ez)
            a0, _ = select(Q, 0, s, w0, thr)
            a1, _ = select(Q, 1, s, w1, thr)
            a2, _ = select(Q, 2, s, w2, thr)
            a3, _ = select(Q, 3, s, w3, thr)
            ret = F32(0.0)
            t = 0
            while True:
                w0, w1, w2, w3 = _words4(ks0, ks1, ks2, n)
                n += 1
                q0 = clip(F32(q0 + INC[0, a0]), LO0, HI0)
                q1 = clip(F32(q1 + INC[1, a1]), LO1, HI1)
                q2 = clip(F32(q2 + INC[2, a2]), LO2, HI2)
                q3 = clip(F32(q3 + INC[3, a3]), LO3, HI3)
                x, y = position(q0, q1)
                ex = F32(gx - x)
                ey = F32(gy - y)
                ez = F32(GOAL_Z + q3)
                d = np.sqrt(F32(F32(F32(ex * ex) + F32(ey * ey)) + F32(ez * ez)))
                t += 1
                reached = d <= TOL and q1 >= F32(0.0)
                dd = F32(d * d)
                if reached:
                    rw = F32(GOAL_BETA / F32(ONE + dd))
                else:
                    d5 = F32(F32(dd * dd) * d)
                    rw = F32(F32(-F32(STEP_BETA * d5)) - STEP_EPS)
                    if q1 < F32(0.0):
                        rw = F32(rw * F32(ELBOW_OFFSET + F32(ELBOW_GAIN * abs(F32(q1 * _DEG)))))
                ret = F32(ret + rw)
                s2 = 9 * _sign3(ex) + 3 * _sign3(ey) + _sign3(ez)
                b0, v0 = select(Q, 0, s2, w0, thr)
                b1, v1 = select(Q, 1, s2, w1, thr)
                b2, v2 = select(Q, 2, s2, w2, thr)
                b3, v3 = select(Q, 3, s2, w3, thr)
                if reached:
                    t0 = t1 = t2 = t3 = rw
                else:
                    t0 = F32(rw + F32(GAMMA * v0))
                    t1 = F32(rw + F32(GAMMA * v1))
                    t2 = F32(rw + F32(GAMMA * v2))
                    t3 = F32(rw + F32(GAMMA * v3))
                qa = Q[0, s, a0]
                Q[0, s, a0] = F32(qa + F32(alpha * F32(t0 - qa)))
                qa = Q[1, s, a1]
                Q[1, s, a1] = F32(qa + F32(alpha * F32(t1 - qa)))
                qa = Q[2, s, a2]
                Q[2, s, a2] = F32(qa + F32(alpha * F32(t2 - qa)))
                qa = Q[3, s, a3]
                Q[3, s, a3] = F32(qa + F32(alpha * F32(t3 - qa)))
                if reached or t >= MAX_STEPS:
                    break
                s = s2
                a0, a1, a2, a3 = b0, b1, b2, b3
            steps[e] = t
            success[e] = reached
            returns[e] = ret
            final_d[e] = d

    return _runs(run, False), _runs(run, True)


def _runs(run, parallel: bool):
    """The loop over the runs: one after another, or over every core."""

    def runs(key_data, steps, success, returns, final_d, start_d, Q):
        for b in prange(key_data.shape[0]):
            run(key_data[b, 0], key_data[b, 1], steps[b], success[b], returns[b], final_d[b], start_d[b], Q[b])

    return njit(parallel=parallel, error_model="numpy")(runs)


_BUILDERS = {"planar": _planar_kernels, "scara": _scara_kernels}
_KERNELS: dict = {}


def _fingerprint(p: Problem) -> tuple:
    """What a kernel bakes in: configs that agree here share one."""
    arrays = (p.lengths, p.inc, p.lower, p.upper, p.home, p.eps_table, p.alpha_table)
    scalars = (
        p.robot,
        p.J,
        p.A,
        p.S,
        p.K,
        p.max_steps,
        p.tolerance,
        p.r_low,
        p.r_span,
        p.phi_low,
        p.phi_span,
        p.goal_z,
        p.goal_beta,
        p.goal_n,
        p.step_beta,
        p.step_n,
        p.step_eps,
        p.elbow_offset,
        p.elbow_gain,
        p.elbow,
        p.gamma,
        p.q_init,
    )
    return tuple(float(v) if isinstance(v, (np.floating, float)) else v for v in scalars) + tuple(
        np.asarray(a).tobytes() for a in arrays
    )


class SpecialisedPeer:
    """The specialised kernel of a config's protocol.

    Args:
      cfg: a config validated by ``dmarl_jax.config.validate`` or ``load``:
        the planar or SCARA paper protocol, any of its numbers.

    Raises:
      NotImplementedError: the config's structure is neither protocol's.
    """

    def __init__(self, cfg: dict):
        p = self.p = Problem.from_config(cfg)
        self.protocol = p.robot
        _check(cfg, p)
        key = _fingerprint(p)
        if key not in _KERNELS:
            _KERNELS[key] = _BUILDERS[p.robot](p)
        self._kernels = _KERNELS[key]

    def run(self, key_data, parallel: bool = False, return_q: bool = False) -> PeerResult:
        """Runs every row of ``key_data`` [B, 2] uint32: one after another,
        or spread over the cores (``parallel``)."""
        p = self.p
        kd = np.ascontiguousarray(np.asarray(key_data, np.uint32).reshape(-1, 2))
        B = kd.shape[0]
        outs = (
            np.zeros((B, p.K), np.int32),
            np.zeros((B, p.K), np.bool_),
            np.zeros((B, p.K), F32),
            np.zeros((B, p.K), F32),
            np.zeros((B, p.K), F32),
            np.zeros((B, p.J, p.S, p.A), F32),
        )
        self._kernels[bool(parallel)](kd, *outs)
        steps = outs[0]
        return PeerResult(
            steps=steps,
            success=outs[1],
            returns=outs[2],
            final_distance=outs[3],
            start_distance=outs[4],
            total_steps=steps.sum(axis=1, dtype=np.int32),
            q_tables=outs[5] if return_q else np.zeros((B, 0), F32),
        )


def train_runs(cfg: dict, key_data, parallel: bool = False, return_q: bool = False) -> PeerResult:
    """B runs of ``cfg`` (one per row of ``key_data`` [B, 2] uint32) with
    its protocol's kernel; see :meth:`SpecialisedPeer.run`."""
    return SpecialisedPeer(cfg).run(key_data, parallel=parallel, return_q=return_q)
