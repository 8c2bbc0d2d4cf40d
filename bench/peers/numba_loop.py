"""MA-SARSA one run at a time, compiled with Numba: the honest native peer.

What a researcher who writes a plain loop and ``@njit`` gets: one run after
another (``train_runs``), or the runs spread over the CPU's cores with
``prange`` (``train_runs(..., parallel=True)``), each run a scalar loop over
episodes, steps and agents. It does the library's work on the library's
random words: Threefry-2x32 of the run's key, evaluated inside the loop one
draw per iteration (as the library does, 20 rounds on 32-bit words), goals
from draw GOAL_DRAW + e, the same epsilon-greedy recipe and tie-break, the
same termination and truncation. Joint angles, Q tables and every TD
operation are float32, so the joint paths and decisions are the library's;
kinematics and rewards are float32 ``sin``/``cos`` and powers of the
compiler's math library, so continuous values differ from XLA's in the last
ulps (tests/test_peers.py compares on cases far from any threshold).

Supports what the throughput benchmark runs: planar chains and the SCARA,
one agent per joint, SARSA, Q-learning and hysteretic SARSA, every reward
kind, joint bins, goal boxes and annuli, home or continued starts.
Importing this module needs numba (``pip install -e ".[bench]"``).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from bench.peers.common import F32, GOAL_DRAW, LOG2_MAX_MAGNITUDE, PeerResult, Problem, explore_threshold

_M32 = np.uint64(0xFFFFFFFF)
_PARITY = np.uint64(0x1BD11BDA)
_ROT = np.asarray([[13, 15, 26, 6], [17, 29, 16, 24]], np.uint64)
LEARNERS = {"sarsa": 0, "q_learning": 1, "hysteretic": 2}
KINDS = {"continuous": 0, "discrete": 1, "authors": 2}


@njit(inline="always")
def _rotl(x, r):
    return ((x << r) | (x >> (np.uint64(32) - r))) & _M32


@njit
def _threefry(k0, k1, x0, x1):
    """Threefry-2x32, 20 rounds, on 32-bit values held in uint64."""
    k2 = k0 ^ k1 ^ _PARITY
    ks0, ks1, ks2 = k0, k1, k2
    x0 = (x0 + ks0) & _M32
    x1 = (x1 + ks1) & _M32
    for i in range(5):
        for j in range(4):
            x0 = (x0 + x1) & _M32
            x1 = _rotl(x1, _ROT[i % 2, j]) ^ x0
        m = (i + 1) % 3
        n = (i + 2) % 3
        a = ks0 if m == 0 else (ks1 if m == 1 else ks2)
        b = ks0 if n == 0 else (ks1 if n == 1 else ks2)
        x0 = (x0 + a) & _M32
        x1 = (x1 + b + np.uint64(i + 1)) & _M32
    return x0, x1


@njit
def _words(k0, k1, index, n_words, out):
    """Draw ``index``'s words into out[:n_words]: block b's two outputs are
    words b and n_blocks + b."""
    nb = (n_words + 1) // 2
    for b in range(nb):
        y0, y1 = _threefry(k0, k1, np.uint64(index), np.uint64(b))
        out[b] = y0
        if nb + b < n_words:
            out[nb + b] = y1


@njit
def _wrap(x):
    pi = np.float32(np.pi)
    y = np.float32(np.float32(x + pi) % np.float32(2.0 * np.pi))
    return np.float32(y - pi)


@njit
def _position(scara, lengths, q, pos):
    if scara:
        c12 = np.float32(q[0] + q[1])
        pos[0] = np.float32(lengths[0] * np.cos(q[0]) + lengths[1] * np.cos(c12))
        pos[1] = np.float32(lengths[0] * np.sin(q[0]) + lengths[1] * np.sin(c12))
        pos[2] = -q[3]
        return
    c = np.float32(0.0)
    x = np.float32(0.0)
    y = np.float32(0.0)
    for j in range(lengths.shape[0]):
        c = np.float32(c + q[j])
        x = np.float32(x + lengths[j] * np.cos(c))
        y = np.float32(y + lengths[j] * np.sin(c))
    pos[0], pos[1], pos[2] = x, y, np.float32(0.0)


@njit
def _power(d, n, log2_scale, direct):
    if direct:
        return d**n
    if d == 0.0 and n != 0.0:
        return 0.0
    e = log2_scale + (0.0 if n == 0.0 else n * np.log2(max(d, 1.1754943508222875e-38)))
    return 2.0 ** min(e, LOG2_MAX_MAGNITUDE)


@njit
def _states(q, pos, goal, dz, nb, n_bins, relative, prismatic, bin_lo, bin_span, s):
    g = 0
    for k in range(3):
        err = np.float32(goal[k] - pos[k])
        g = 3 * g + (2 if err > dz else (0 if err < -dz else 1))
    cum = np.float32(0.0)
    for j in range(q.shape[0]):
        if n_bins <= 1:
            s[j] = g
            continue
        if prismatic[j]:
            x = q[j]
        elif relative:
            x = _wrap(q[j])
        else:
            cum = np.float32(cum + q[j])
            x = _wrap(cum)
        frac = np.float32(np.float32(x - bin_lo[j]) / bin_span[j])
        b = int(np.floor(np.float32(frac * np.float32(n_bins))))
        s[j] = g * nb + min(max(b, 0), n_bins - 1)


@njit
def _select(Q, s, w, thr, A, a, best):
    for j in range(s.shape[0]):
        row = Q[j, s[j]]
        m = row[0]
        for i in range(1, A):
            if row[i] > m:
                m = row[i]
        best[j] = m
        lo = np.int64(w[j] & np.uint64(0xFFFF))
        if np.int64(w[j]) < thr:
            a[j] = (lo * A) >> 16
            continue
        n_ties = 0
        for i in range(A):
            if row[i] == m:
                n_ties += 1
        k = (lo * n_ties) >> 16
        seen = 0
        a[j] = 0
        for i in range(A):
            if row[i] == m:
                if seen == k:
                    a[j] = i
                seen += 1


@njit
def _run(
    k0,
    k1,
    scara,
    lengths,
    inc,
    lower,
    upper,
    wrap,
    prismatic,
    home,
    tol,
    dz,
    max_steps,
    start_home,
    goal_joints,
    goal_lo,
    goal_hi,
    r_low,
    r_span,
    phi_low,
    phi_span,
    first_quadrant,
    goal_z,
    kind,
    goal_beta,
    goal_n,
    step_beta,
    step_n,
    step_eps,
    elbow,
    elbow_offset,
    elbow_gain,
    goal_value,
    step_value,
    fail_value,
    step_direct,
    goal_direct,
    learner,
    gamma,
    alpha_neg,
    thr,
    alpha_t,
    q_init,
    n_bins,
    nb,
    relative,
    bin_lo,
    bin_span,
    S,
    K,
    n_goal_u,
    steps,
    success,
    returns,
    final_d,
    start_d,
    Q,
):
    J, A = inc.shape
    for j in range(J):
        for si in range(S):
            for i in range(A):
                Q[j, si, i] = q_init
    q = home.copy()
    pos = np.zeros(3, np.float32)
    goal = np.zeros(3, np.float32)
    w = np.zeros(max(J, n_goal_u), np.uint64)
    s = np.zeros(J, np.int64)
    s2 = np.zeros(J, np.int64)
    a = np.zeros(J, np.int64)
    a2 = np.zeros(J, np.int64)
    best2 = np.zeros(J, np.float32)
    log2_step_beta = np.log2(step_beta)
    n = 0
    for e in range(K):
        _words(k0, k1, GOAL_DRAW + e, n_goal_u, w)
        if goal_joints:
            qg = np.zeros(J, np.float32)
            for j in range(J):
                u = np.float32(np.float32(w[j] >> np.uint64(8)) * np.float32(2.0**-24))
                qg[j] = np.float32(goal_lo[j] + np.float32(u * np.float32(goal_hi[j] - goal_lo[j])))
            _position(scara, lengths, qg, goal)
        else:
            u0 = np.float32(np.float32(w[0] >> np.uint64(8)) * np.float32(2.0**-24))
            u1 = np.float32(np.float32(w[1] >> np.uint64(8)) * np.float32(2.0**-24))
            r = np.float32(r_low + np.float32(u0 * r_span))
            phi = np.float32(phi_low + np.float32(u1 * phi_span))
            gx = np.float32(r * np.cos(phi))
            gy = np.float32(r * np.sin(phi))
            if first_quadrant:
                gx, gy = abs(gx), abs(gy)
            goal[0], goal[1], goal[2] = gx, gy, goal_z
        if start_home:
            q[:] = home
        _words(k0, k1, n, J, w)
        n += 1
        _position(scara, lengths, q, pos)
        start_d[e] = np.float32(np.sqrt((goal[0] - pos[0]) ** 2 + (goal[1] - pos[1]) ** 2 + (goal[2] - pos[2]) ** 2))
        _states(q, pos, goal, dz, nb, n_bins, relative, prismatic, bin_lo, bin_span, s)
        _select(Q, s, w, thr[e], A, a, best2)
        alpha = alpha_t[e]
        ret = np.float32(0.0)
        t = 0
        d = np.float32(0.0)
        reached = False
        while True:
            _words(k0, k1, n, J, w)
            n += 1
            for j in range(J):
                q[j] = np.float32(q[j] + inc[j, a[j]])
                if wrap[j]:
                    q[j] = _wrap(q[j])
                else:
                    q[j] = min(max(q[j], lower[j]), upper[j])
            _position(scara, lengths, q, pos)
            d = np.float32(np.sqrt((goal[0] - pos[0]) ** 2 + (goal[1] - pos[1]) ** 2 + (goal[2] - pos[2]) ** 2))
            t += 1
            reached = d <= tol and (kind != 2 or q[elbow] >= 0)
            truncated = t >= max_steps and not reached
            if kind == 1:
                rr = goal_value if reached else (fail_value if truncated else step_value)
            elif reached:
                rr = goal_beta / (1.0 + _power(np.float64(d), goal_n, 0.0, goal_direct))
            else:
                dn = _power(np.float64(d), step_n, log2_step_beta, step_direct)
                rr = -(step_beta * dn if step_direct else dn) - step_eps
                if kind == 2 and q[elbow] < 0:
                    rr *= elbow_offset + elbow_gain * abs(np.float64(q[elbow]) * (180.0 / np.pi))
            r32 = np.float32(rr)
            ret = np.float32(ret + r32)
            _states(q, pos, goal, dz, nb, n_bins, relative, prismatic, bin_lo, bin_span, s2)
            _select(Q, s2, w, thr[e], A, a2, best2)
            disc = np.float32(0.0) if reached else gamma
            for j in range(J):
                q_sa = Q[j, s[j], a[j]]
                boot = best2[j] if learner == 1 else Q[j, s2[j], a2[j]]
                delta = np.float32(np.float32(r32 + np.float32(disc * boot)) - q_sa)
                rate = alpha_neg if (learner == 2 and delta < 0) else alpha
                Q[j, s[j], a[j]] = np.float32(q_sa + np.float32(rate * delta))
            if reached or truncated:
                break
            for j in range(J):
                s[j] = s2[j]
                a[j] = a2[j]
        steps[e] = t
        success[e] = reached
        returns[e] = ret
        final_d[e] = d


def _kernel(parallel: bool):
    def runs(key_data, *args):
        consts, outs = args[:-6], args[-6:]
        steps, success, returns, final_d, start_d, Q = outs
        for b in prange(key_data.shape[0]):
            _run(
                np.uint64(key_data[b, 0]),
                np.uint64(key_data[b, 1]),
                *consts,
                steps[b],
                success[b],
                returns[b],
                final_d[b],
                start_d[b],
                Q[b],
            )

    return njit(parallel=parallel)(runs)


_KERNELS = {False: _kernel(False), True: _kernel(True)}


class NumbaPeer:
    """A config's constants as arrays for the compiled loop.

    Args:
      cfg: a config validated by ``dmarl_jax.config.validate`` or ``load``.
    """

    def __init__(self, cfg: dict):
        p = self.p = Problem.from_config(cfg)
        if (
            p.learner not in LEARNERS
            or cfg["agent"]["architecture"] != "per_joint"
            or cfg["agent"]["tie_break"] != "random"
            or cfg["agent"]["bootstrap_terminal"]
            or cfg["reward"]["shaping"]
        ):
            raise NotImplementedError("the Numba peer runs the paper's per-joint SARSA family only")
        prismatic = p.prismatic
        bin_lo = np.where(prismatic, p.lower, F32(-np.pi)).astype(F32)
        bin_span = np.where(prismatic, np.maximum(p.upper - p.lower, F32(1e-12)), F32(2 * np.pi)).astype(F32)
        f = np.float32
        self.consts = (
            p.robot == "scara",
            p.lengths.astype(F32),
            p.inc.astype(F32),
            p.lower.astype(F32),
            p.upper.astype(F32),
            p.wrap.astype(np.bool_),
            prismatic.astype(np.bool_),
            p.home.astype(F32),
            f(p.tolerance),
            f(p.dead_zone),
            p.max_steps,
            p.start == "home",
            p.goal_mode == "joints",
            p.goal_q_low.astype(F32),
            p.goal_q_high.astype(F32),
            f(p.r_low),
            f(p.r_span),
            f(p.phi_low),
            f(p.phi_span),
            p.first_quadrant,
            f(p.goal_z),
            KINDS[p.reward_kind],
            float(p.goal_beta),
            float(p.goal_n),
            float(p.step_beta),
            float(p.step_n),
            float(p.step_eps),
            p.elbow,
            float(p.elbow_offset),
            float(p.elbow_gain),
            float(p.goal_value),
            float(p.step_value),
            float(p.fail_value),
            p.direct_power_ok(p.step_beta, p.step_n),
            p.direct_power_ok(1.0, p.goal_n),
            LEARNERS[p.learner],
            f(p.gamma),
            f(p.alpha_neg),
            explore_threshold(p.eps_table).astype(np.int64),
            p.alpha_table.astype(F32),
            f(p.q_init),
            p.n_bins,
            max(p.n_bins, 1),
            p.angle_mode == "relative",
            bin_lo,
            bin_span,
            p.S,
            p.K,
            p.n_goal_u,
        )

    def run(self, key_data, parallel: bool = False, return_q: bool = False) -> PeerResult:
        """Runs every row of ``key_data`` [B, 2]: one after another, or
        spread over the cores (``parallel``)."""
        p = self.p
        kd = np.ascontiguousarray(np.asarray(key_data, np.uint32).reshape(-1, 2)).astype(np.uint64)
        B = kd.shape[0]
        outs = (
            np.zeros((B, p.K), np.int32),
            np.zeros((B, p.K), np.bool_),
            np.zeros((B, p.K), F32),
            np.zeros((B, p.K), F32),
            np.zeros((B, p.K), F32),
            np.zeros((B, p.J, p.S, p.A), F32),
        )
        _KERNELS[parallel](kd, *self.consts, *outs)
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
    """B runs of ``cfg`` (one per row of ``key_data`` [B, 2] uint32); see
    :meth:`NumbaPeer.run`."""
    return NumbaPeer(cfg).run(key_data, parallel=parallel, return_q=return_q)
