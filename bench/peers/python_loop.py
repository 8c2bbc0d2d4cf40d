"""MA-SARSA one run at a time in a plain Python loop: the authors' way.

The authors' MATLAB demo runs one restart after another, one step at a
time, with scalar arithmetic. This peer does the same in Python: Python
floats and the ``math`` module for the kinematics and rewards, a loop over
the agents for the selections and TD updates. Two things keep it on
the library's trajectory (``dmarl_jax.train``) rather than merely close to
it:

* joint angles and Q tables are *stored* in float32 (``array('f')``): each
  stored value is the double result rounded once to float32, which for a
  sum, difference or product is the float32 operation itself, so the joint
  path (increments, clipping, the wrap into [-pi, pi)) is the library's bit
  for bit and a Q value absorbs a tiny update exactly when the library's
  does;
* the random words are the library's (Threefry-2x32 on the run's key,
  :mod:`bench.peers.common`). They are generated in NumPy, a chunk of
  iterations at a time, as MATLAB's ``rand`` is a vectorised built-in too:
  a scalar loop over the cipher's rounds would time Python's integer
  arithmetic, not the learning loop.

The TD update and the return are rounded to float32 after every operation
too, as the library computes them, so exact rewards (the discrete ones) give
exactly the library's Q values and their ties. The kinematics and rewards
are double, so continuous rewards, returns and Q values differ from the
library's in the last bits; discrete decisions agree unless one lies within
that rounding of its threshold (tests/test_peers.py picks cases far from
any).
"""

from __future__ import annotations

import math
from array import array

import numpy as np

from bench.peers.common import F32, GOAL_DRAW, LOG2_MAX_MAGNITUDE, PeerResult, Problem, draw_chunk, explore_threshold

# Iterations whose words are generated at once (a [chunk, J] block).
_WORD_CHUNK = 4096
_PI = float(F32(np.pi))  # float32 pi, as the library's wrap uses
_TWO_PI = float(F32(2 * np.pi))
_DEG = float(F32(180.0 / np.pi))
_TINY = float(np.finfo(F32).tiny)


_SLOT = array("f", [0.0])  # one float32 slot: storing a double rounds it to float32


def wrap_angle(x: float) -> float:
    """The library's ``mod(x + pi, 2 pi) - pi`` in float32, for a float32
    value x. Python's float ``%`` is ``fmod`` with the same sign fix-up as
    NumPy's and XLA's; each intermediate is rounded to float32 as there."""
    f = _SLOT
    f[0] = x + _PI
    f[0] = f[0] % _TWO_PI
    f[0] = f[0] - _PI
    return f[0]


class LoopPeer:
    """One config's constants as Python scalars and lists.

    Args:
      cfg: a config validated by ``dmarl_jax.config.validate`` or ``load``.
    """

    def __init__(self, cfg: dict):
        p = self.p = Problem.from_config(cfg)
        self.inc = p.inc.tolist()  # [J][A] float32 values
        self.lower, self.upper = p.lower.tolist(), p.upper.tolist()
        self.wrap = p.wrap.tolist()
        self.home = p.home.tolist()
        self.lengths = p.lengths.tolist()
        # Explore when word < thr (common.explore_threshold).
        self.thr = explore_threshold(p.eps_table).tolist()
        self.alpha = p.alpha_table.tolist()
        self.step_direct = p.direct_power_ok(p.step_beta, p.step_n)
        self.goal_direct = p.direct_power_ok(1.0, p.goal_n)

    # -- pieces of a step -------------------------------------------------------------

    def position(self, q):
        """(x, y, z) of the tool for joints q (a sequence of J floats)."""
        p = self.p
        if p.robot == "planar":
            c = x = y = 0.0
            for a, qj in zip(self.lengths, q):
                c += qj
                x += a * math.cos(c)
                y += a * math.sin(c)
            return x, y, 0.0
        # SCARA: two arm links in the plane, the prismatic d4 along -z.
        l1, l2 = self.lengths
        c12 = q[0] + q[1]
        return (l1 * math.cos(q[0]) + l2 * math.cos(c12), l1 * math.sin(q[0]) + l2 * math.sin(c12), -q[3])

    def goal(self, words):
        """[3] goal of an episode from its draw's words."""
        p = self.p
        u = [(w >> 8) * 2.0**-24 for w in words]
        if p.goal_mode == "joints":
            lo, hi = p.goal_q_low.tolist(), p.goal_q_high.tolist()
            return self.position([lo[j] + u[j] * (hi[j] - lo[j]) for j in range(p.J)])
        r = float(p.r_low) + u[0] * float(p.r_span)
        phi = float(p.phi_low) + u[1] * float(p.phi_span)
        x, y = r * math.cos(phi), r * math.sin(phi)
        if p.first_quadrant:
            x, y = abs(x), abs(y)
        return x, y, float(p.goal_z)

    def power(self, d, n, log2_scale, direct):
        """d**n (times 2**log2_scale unless ``direct``), as the library's
        safe_power (log space, saturating) where a direct power could not be
        trusted."""
        if direct:
            return d**n
        if d == 0 and n != 0:
            return 0.0
        e = log2_scale + (0.0 if n == 0 else n * math.log2(max(d, _TINY)))
        return 2.0 ** min(e, LOG2_MAX_MAGNITUDE)

    # -- a run ------------------------------------------------------------------------

    def run_one(self, key_data) -> dict:
        """One run of K episodes.

        Args:
          key_data: the run's two uint32 key words.

        Returns:
          dict of per-episode lists ``steps``, ``success``, ``returns``,
          ``final_distance``, ``start_distance`` and the final ``q_table``
          (an ``array('f')`` [J * S * A]).
        """
        p = self.p
        J, A, S, K = p.J, p.A, p.S, p.K
        nb = max(p.n_bins, 1)
        kd = np.asarray(key_data, np.uint32).reshape(1, 2)
        k0, k1 = kd[:, 0], kd[:, 1]
        goal_words = draw_chunk(k0, k1, GOAL_DRAW, K, p.n_goal_u)[:, :, 0].tolist()
        Q = array("f", [float(p.q_init)]) * (J * S * A)
        row_base = [j * S * A for j in range(J)]
        inc, lower, upper, wrap, home = self.inc, self.lower, self.upper, self.wrap, self.home
        tol, dz, max_steps = float(p.tolerance), float(p.dead_zone), p.max_steps
        gamma, alpha_neg = float(p.gamma), float(p.alpha_neg)
        kind, learner, elbow = p.reward_kind, p.learner, p.elbow
        step_beta, step_n, step_eps = float(p.step_beta), float(p.step_n), float(p.step_eps)
        log2_step_beta = math.log2(step_beta)
        goal_beta, goal_n = float(p.goal_beta), float(p.goal_n)
        goal_value, step_value, fail_value = float(p.goal_value), float(p.step_value), float(p.fail_value)
        elbow_offset, elbow_gain = float(p.elbow_offset), float(p.elbow_gain)
        step_direct, goal_direct = self.step_direct, self.goal_direct
        power, position = self.power, self.position
        binned, relative = p.n_bins > 1, p.angle_mode == "relative"
        prismatic = p.prismatic.tolist()
        bin_lo = [lower[j] if prismatic[j] else -_PI for j in range(J)]
        bin_span = [
            float(max(F32(F32(upper[j]) - F32(lower[j])), F32(1e-12))) if prismatic[j] else _TWO_PI for j in range(J)
        ]
        n_bins_f = float(p.n_bins)
        f32 = array("f", [0.0])  # one float32 slot: storing rounds to float32

        def states(q, pos, goal):
            """Each agent's state index."""
            g = 0
            for k in range(3):
                err = goal[k] - pos[k]
                g = 3 * g + (2 if err > dz else (0 if err < -dz else 1))
            if not binned:
                return [g] * J
            out, cum = [], 0.0
            for j in range(J):
                if prismatic[j]:
                    x = q[j]
                elif relative:
                    x = wrap_angle(q[j])
                else:
                    f32[0] = cum + q[j]
                    cum = f32[0]
                    x = wrap_angle(cum)
                f32[0] = x - bin_lo[j]
                f32[0] = f32[0] / bin_span[j]
                f32[0] = f32[0] * n_bins_f
                b = min(max(math.floor(f32[0]), 0), p.n_bins - 1)
                out.append(g * nb + b)
            return out

        def select(s, words, thr):
            """(actions, flat cells, row maxima) of the agents at states s."""
            acts, cells, bests = [], [], []
            for rb, sj, w in zip(row_base, s, words):
                base = rb + sj * A
                row = Q[base : base + A]
                best = max(row)
                if w < thr:
                    a = ((w & 0xFFFF) * A) >> 16
                elif row.count(best) == 1:
                    a = row.index(best)
                else:
                    ties = [i for i in range(A) if row[i] == best]
                    a = ties[((w & 0xFFFF) * len(ties)) >> 16] if ties else 0
                acts.append(a)
                cells.append(base + a)
                bests.append(best)
            return acts, cells, bests

        steps, success, returns, final_d, start_d = [], [], [], [], []
        words, wi, n = [], 0, 0  # the chunk of iteration words, its cursor, the iteration
        q = array("f", home)
        for e in range(K):
            goal = self.goal(goal_words[e])
            thr, alpha = self.thr[e], self.alpha[e]
            # The reset iteration: start pose, s, first actions.
            if wi == len(words):
                words, wi = draw_chunk(k0, k1, n, _WORD_CHUNK, J)[:, :, 0].tolist(), 0
            w = words[wi]
            wi += 1
            n += 1
            if p.start == "home":
                q = array("f", home)
            pos = position(q)
            start_d.append(math.dist(goal, pos))
            s = states(q, pos, goal)
            a, cell, _ = select(s, w, thr)
            ret, t = 0.0, 0
            while True:
                if wi == len(words):
                    words, wi = draw_chunk(k0, k1, n, _WORD_CHUNK, J)[:, :, 0].tolist(), 0
                w = words[wi]
                wi += 1
                n += 1
                # Take action a, observe r, s'.
                for j in range(J):
                    q[j] = q[j] + inc[j][a[j]]
                    if wrap[j]:
                        q[j] = wrap_angle(q[j])
                    else:
                        q[j] = min(max(q[j], lower[j]), upper[j])
                pos = position(q)
                d = math.dist(goal, pos)
                t += 1
                reached = d <= tol and (kind != "authors" or q[elbow] >= 0)
                truncated = t >= max_steps and not reached
                if kind == "discrete":
                    r = goal_value if reached else (fail_value if truncated else step_value)
                elif reached:
                    r = goal_beta / (1.0 + power(d, goal_n, 0.0, goal_direct))
                else:
                    dn = power(d, step_n, log2_step_beta, step_direct)
                    r = -(step_beta * dn if step_direct else dn) - step_eps
                    if kind == "authors" and q[elbow] < 0:
                        r *= elbow_offset + elbow_gain * abs(q[elbow] * _DEG)
                # The TD update in float32, one rounding per operation as the
                # library's: with exact rewards (discrete ones) equal Q values
                # then stay equal, and ties are broken alike.
                f32[0] = r
                r = f32[0]
                f32[0] = ret + r
                ret = f32[0]
                s2 = states(q, pos, goal)
                # Choose a' from s' with the tables before the update.
                a2, cell2, best2 = select(s2, w, thr)
                disc = 0.0 if reached else gamma
                for j in range(J):
                    q_sa = Q[cell[j]]
                    boot = best2[j] if learner == "q_learning" else Q[cell2[j]]
                    f32[0] = disc * boot
                    f32[0] = r + f32[0]
                    f32[0] = f32[0] - q_sa
                    delta = f32[0]
                    f32[0] = (alpha_neg if (learner == "hysteretic" and delta < 0) else alpha) * delta
                    Q[cell[j]] = q_sa + f32[0]
                if reached or truncated:
                    break
                a, cell = a2, cell2
            steps.append(t)
            success.append(reached)
            returns.append(ret)
            final_d.append(d)
        return {
            "steps": steps,
            "success": success,
            "returns": returns,
            "final_distance": final_d,
            "start_distance": start_d,
            "q_table": Q,
        }

    def run(self, key_data, return_q: bool = False) -> PeerResult:
        """Runs every row of ``key_data`` [B, 2], one after another."""
        p = self.p
        outs = [self.run_one(k) for k in np.asarray(key_data, np.uint32).reshape(-1, 2)]
        stack = lambda name, dt: np.asarray([o[name] for o in outs], dt).reshape(len(outs), p.K)
        steps = stack("steps", np.int32)
        q = (
            np.stack([np.frombuffer(o["q_table"], F32) for o in outs]).reshape(len(outs), p.J, p.S, p.A)
            if return_q
            else np.zeros((len(outs), 0), F32)
        )
        return PeerResult(
            steps=steps,
            success=stack("success", bool),
            returns=stack("returns", F32),
            final_distance=stack("final_distance", F32),
            start_distance=stack("start_distance", F32),
            total_steps=steps.sum(axis=1, dtype=np.int32),
            q_tables=q,
        )


def train_runs(cfg: dict, key_data, return_q: bool = False) -> PeerResult:
    """B runs of ``cfg`` one at a time, one per row of ``key_data`` [B, 2]
    uint32; see :meth:`LoopPeer.run`."""
    return LoopPeer(cfg).run(key_data, return_q)
