"""MA-SARSA for B runs at once in plain NumPy: the strongest CPU peer.

One Python iteration advances every unfinished run by one iteration of the
library's ``while_loop``, each quantity held as a vector over the runs
(joint-major ``[J, n]`` arrays, so a joint's values over the runs are one
contiguous vector). The Q tables of all runs are one flat float32 array
indexed by ``((run * J + joint) * S + state) * A + action``, read and
written with ``take`` / ``put``.

The protocol is the library's (``dmarl_jax.train.make_train_batch``): an
iteration of a run is either a step (move, reward, TD update, a' chosen at
s') or, right after an episode ended, the reset of the next one (start pose,
its goal, first actions), and both share one kinematics, observation and
selection pass; iteration n draws the J words of draw n, episode e's goal
comes from draw GOAL_DRAW + e (Threefry-2x32, :mod:`bench.peers.common`);
a run with its K episodes is frozen and the loop stops when all are. Every
decision uses the library's float32 arithmetic, so per-episode results agree
with the library's up to float32 rounding of sin/cos.

What makes it fast, beyond vectorising over runs:

* only the runs still learning are stepped: finished runs are dropped from
  the working vectors (rare events, at most B), instead of being masked
  every step;
* the random words of many steps come from one Threefry evaluation
  (``draw_chunk``), so its ~110 array operations are paid once per chunk;
* every episode's goal is drawn and sampled up front for all runs at once;
  a reset costs a few index assignments on the runs that reset;
* tie-breaking among greedy actions is two table look-ups on a bit mask of
  the tied actions, rather than a cumulative sum;
* the joint wrap is NumPy's ``mod`` computed with compares and exact
  subtractions (``mod`` itself costs ~17 ns per element);
* integer powers of the distance are products, not ``exp2(n log2 d)``,
  where the config's distance bound shows they cannot reach the library's
  saturation point.
"""

from __future__ import annotations

import numpy as np

from bench.peers.common import (
    F32,
    GOAL_DRAW,
    LOG2_MAX_MAGNITUDE,
    PI,
    TWO_PI,
    PeerResult,
    Problem,
    draw_chunk,
    explore_threshold,
    n_blocks,
)

# Words per Threefry chunk: its arrays (a few of them) stay in the L2 cache.
_CHUNK_ELEMENTS = 1 << 15
_MAX_CHUNK_STEPS = 1024
# Tie-breaking by table needs 2**A entries per table.
_MAX_TABLE_ACTIONS = 12
_FOUR_PI = F32(2 * TWO_PI)  # exactly 2 * TWO_PI in float32
_DEG = F32(180.0 / np.pi)  # as jnp.degrees


def wrap_angle(x: np.ndarray, wide: bool = True) -> np.ndarray:
    """``np.mod(x + pi, 2 pi) - pi`` in float32, bit for bit, without ``mod``.

    NumPy's float ``mod`` is ``fmod`` (exact) followed by adding the divisor
    y = 2 pi once when the signs differ (rounded). For x + pi in (-2y, 3y)
    the ``fmod`` is at most two exact subtractions (Sterbenz: x + pi - y for
    [y, 2y), x + pi - 2y for [2y, 3y), x + pi + y for (-2y, -y)); the sign
    fix-up is then the same rounded addition.

    Args:
      x: float32 angles in (-5 pi, 5 pi) (``wide``) or (-3 pi, 3 pi).
      wide: also handle |x + pi| beyond one period (two more passes).

    Returns:
      a new float32 array.
    """
    xp = np.add(x, PI)
    if wide:
        np.subtract(xp, _FOUR_PI, out=xp, where=xp >= _FOUR_PI)
    np.subtract(xp, TWO_PI, out=xp, where=xp >= TWO_PI)
    if wide:
        np.add(xp, TWO_PI, out=xp, where=xp < -TWO_PI)
    np.add(xp, TWO_PI, out=xp, where=xp < 0)
    xp -= PI
    return xp


def _tie_tables(A: int):
    """Look-up tables of the greedy choice among tied actions.

    For a bit mask m of the actions tied at the maximum: ``popcount[m]`` is
    the number of ties, and ``kth[k * 2**A + m]`` the index of the k-th
    (0-based) tied action, 0 where there is none (a NaN row, as the
    library's action 0). int64, as the words the selection works on.
    """
    nt = 1 << A
    masks = np.arange(nt)
    bits = (masks[:, None] >> np.arange(A)) & 1  # [2**A, A]
    popcount = bits.sum(1).astype(np.int64)
    rank = np.cumsum(bits, 1) - 1  # rank of each set bit
    kth = np.zeros((A, nt), np.int64)
    for k in range(A):
        hit = (bits == 1) & (rank == k)
        kth[k] = np.where(hit.any(1), hit.argmax(1), 0)
    return popcount, kth.reshape(-1)


class BatchPeer:
    """MA-SARSA (or Q-learning, hysteretic) of one config over B runs.

    Args:
      cfg: a config validated by ``dmarl_jax.config.validate`` or ``load``.
    """

    def __init__(self, cfg: dict):
        p = self.p = Problem.from_config(cfg)
        J, A = p.J, p.A
        if p.robot == "scara" and not (p.wrap == 0).all():  # pragma: no cover - schema has no such option
            raise NotImplementedError("wrapping SCARA joints")
        self.inc_flat = np.ascontiguousarray(p.inc.reshape(-1))
        self.jA = (np.arange(J, dtype=np.intp) * A)[:, None]
        self.arA = np.arange(A, dtype=np.intp)[:, None, None]
        self.all_wrap = bool(p.wrap.all())
        self.any_wrap = bool(p.wrap.any())
        # Wrapped joints stay in [-pi, pi], so q + inc is in the fast wrap's
        # narrow range while no increment reaches pi, in its wide range
        # below 3 pi; beyond that only np.mod will do.
        big = float(np.abs(p.inc).max())
        self.wrap_kind = "narrow" if big < np.pi else ("wide" if big < 3 * np.pi else "mod")
        self.lower = p.lower[:, None]
        self.upper = p.upper[:, None]
        self.wrap_col = p.wrap[:, None]
        self.table_ties = A <= _MAX_TABLE_ACTIONS
        if self.table_ties:
            self.popcount, self.kth = _tie_tables(A)
            dt = np.uint8 if A <= 8 else np.uint16
            self.tie_dtype = dt
            self.bit_weights = (np.ones(A, dt) << np.arange(A, dtype=dt))[:, None, None]
            # The bit mask as int64, by look-up (cheaper than a mixed-type add).
            self.mask_int = np.arange(1 << A, dtype=np.int64)
        self.thr_table = explore_threshold(p.eps_table)
        # Bins: lo and span per joint, as the library's joint_bins.
        if p.n_bins > 1:
            lo = np.where(p.prismatic, p.lower, -PI).astype(F32)
            hi = np.where(p.prismatic, p.upper, PI).astype(F32)
            self.bin_lo = lo[:, None]
            self.bin_span = np.maximum(hi - lo, F32(1e-12))[:, None]
            self.n_bins_f = F32(p.n_bins)
        # The tool's z on a planar arm is 0, so its goal error in z is the
        # goal's z: constant over a run (goal_z), or 0 for joint goals.
        if p.robot == "planar":
            ez = F32(p.goal_z) if p.goal_mode == "annulus" else F32(0)
            self.planar_ez2 = F32(ez * ez)
            self.planar_sz = int(ez > p.dead_zone) - int(ez < -p.dead_zone)
        self.step_direct = p.direct_power_ok(p.step_beta, p.step_n)
        self.goal_direct = p.direct_power_ok(1.0, p.goal_n)
        self.log2_step_beta = F32(np.log2(p.step_beta))

    # -- kinematics and observations ---------------------------------------------

    def _fk(self, q):
        """Tool positions of joint columns q [J, m]: (xy [2, m], z [m] or
        None on a planar arm (0), cum: the cumulative revolute angles of a
        planar arm, for absolute bins, or None)."""
        p = self.p
        if p.robot == "planar":
            cum = np.empty_like(q)
            cum[0] = q[0]
            for j in range(1, p.J):
                np.add(cum[j - 1], q[j], out=cum[j])
            trig = np.empty((2,) + cum.shape, F32)
            np.cos(cum, out=trig[0])
            np.sin(cum, out=trig[1])
            return p.lengths @ trig, None, cum  # x = sum a_i cos, y = sum a_i sin
        # SCARA (standard DH, alpha_2 = pi): the two arm links in the plane,
        # the prismatic d4 along -z; joint 3 turns the tool about z only.
        cum = np.empty((2, q.shape[1]), F32)
        cum[0] = q[0]
        np.add(q[0], q[1], out=cum[1])
        trig = np.empty((2, 2, q.shape[1]), F32)
        np.cos(cum, out=trig[0])
        np.sin(cum, out=trig[1])
        return p.lengths @ trig, -q[3], None

    def _wrap_joints(self, x):
        """The library's wrap of joints after an increment."""
        if self.wrap_kind == "mod":
            return np.mod(x + PI, TWO_PI) - PI
        return wrap_angle(x, wide=self.wrap_kind == "wide")

    def _sign(self, e):
        """float32 -1, 0, 1 for an error below, within, above the dead zone
        (the reaching index's c - 1)."""
        dz = self.p.dead_zone
        if dz == 0:
            return np.sign(e)
        return np.where(np.abs(e) > dz, np.sign(e), F32(0))

    def _row_offsets(self, exy, ez, q, cum):
        """Offset ``state * A`` of each agent's current row within its
        table: int64 [m] (the reaching index alone, shared by the agents)
        or [J, m] (with joint bins).

        The reaching index 9 cx + 3 cy + cz is formed in float32 from the
        signs (small integers, exact) and cast once: mixed-type integer
        operations cost NumPy a casting pass each. exy: [2, m] goal errors
        in x and y; ez: in z, None for the planar arm's constant.
        """
        p = self.p
        binned = p.n_bins > 1
        scale = 1 if binned else p.A  # no bins: fold the row length in
        g = np.asarray([9 * scale, 3 * scale], F32) @ self._sign(exy)
        if ez is None:
            g += F32((13 + self.planar_sz) * scale)
        else:
            g += self._sign(ez) * F32(scale)
            g += F32(13 * scale)
        g = g.astype(np.int64)
        if not binned:
            return g
        if p.angle_mode == "relative":
            feat = wrap_angle(q, wide=False)
        else:
            if cum is None:  # the SCARA: revolute joints 0..2 summed (row 3 unused)
                cum = np.zeros((p.J, q.shape[1]), F32)
                cum[0] = q[0]
                for j in range(1, 3):
                    np.add(cum[j - 1], q[j], out=cum[j])
            # A sum of J wrapped angles; beyond five half-turns the exact
            # fast wrap does not apply.
            feat = wrap_angle(cum) if p.J <= 4 else np.mod(cum + PI, TWO_PI) - PI
        if p.prismatic.any():
            feat = np.where(p.prismatic[:, None], q, feat)
        frac = (feat - self.bin_lo) / self.bin_span
        b = np.floor(frac * self.n_bins_f)
        np.clip(b, 0, p.n_bins - 1, out=b)
        g *= p.n_bins * p.A
        return b.astype(np.int64) * p.A + g

    # -- the run -----------------------------------------------------------------

    def run(self, key_data, return_q: bool = False) -> PeerResult:
        """Trains B runs to K episodes each.

        Args:
          key_data: [B, 2] uint32, the key data of each run's key
            (``jax.random.key_data``).
          return_q: return the final Q tables (otherwise an empty array).

        Returns:
          :class:`PeerResult` with a leading batch axis.
        """
        p = self.p
        J, A, S, K, W = p.J, p.A, p.S, p.K, p.n_words
        kd = np.asarray(key_data, np.uint32).reshape(-1, 2)
        B = kd.shape[0]
        nb = n_blocks(W)
        # One spare cell at the end: the TD write of a run in its reset
        # iteration goes there (it has no transition to learn from).
        spare = B * J * S * A
        Qf = np.full(spare + 1, p.q_init, F32)
        out_steps = np.zeros((B, K), np.int32)
        out_success = np.zeros((B, K), bool)
        out_returns = np.zeros((B, K), F32)
        out_final = np.zeros((B, K), F32)
        out_start = np.zeros((B, K), F32)
        flat = lambda a: a.reshape(-1)

        inc_flat, jA, arA = self.inc_flat, self.jA, self.arA
        tol, max_steps, gamma = p.tolerance, p.max_steps, p.gamma
        planar, home_start = p.robot == "planar", p.start == "home"
        learner, kind = p.learner, p.reward_kind
        popcount, kth, bit_weights, mask_int = (
            (self.popcount, self.kth, self.bit_weights, self.mask_int) if self.table_ties else (None,) * 4
        )
        NT = 1 << A
        tiny = F32(np.finfo(F32).tiny)

        def select(rowoff, rel, w, thr):
            """Epsilon-greedy actions of the agents' rows at ``rowoff + rel``
            from their words w (int64).

            Returns (actions int64 [J, m], their flat Q indices, row maxima).
            """
            base = rowoff + rel
            rows = Qf.take(base[None] + arA)  # [A, J, m]
            best = rows.max(axis=0)
            ties = rows == best
            lo = w & 0xFFFF
            if popcount is not None:
                mask = mask_int.take((ties * bit_weights).sum(axis=0, dtype=self.tie_dtype))
                k = lo * popcount.take(mask)
                k >>= 16
                k *= NT
                k += mask
                greedy = kth.take(k)
            else:
                k = (lo * ties.sum(axis=0)) >> 16
                greedy = (np.cumsum(ties, axis=0) <= k).sum(axis=0)
            lo *= A
            lo >>= 16
            act = np.where(w < thr, lo, greedy)
            return act, base + act, best

        def dist_of(exy, ez):
            sq = exy * exy
            d2 = sq[0] + sq[1]
            if ez is None:
                if self.planar_ez2:
                    d2 += self.planar_ez2
            else:
                d2 += ez * ez
            return np.sqrt(d2), d2

        def power(d, d2, n, direct, log2_scale):
            """d**n (times the scale 2**log2_scale unless ``direct``), as the
            library's safe_power."""
            if direct:
                if n == 2:
                    return d2
                if n == 1:
                    return d
                if n == 0:
                    return np.ones_like(d)
                if float(n).is_integer() and n <= 16:
                    e, acc, sq = int(n), None, d
                    while e:
                        if e & 1:
                            acc = sq if acc is None else acc * sq
                        e >>= 1
                        if e:
                            sq = sq * sq
                    return acc
                return d**n
            nlog = np.zeros_like(d) if n == 0 else n * np.log2(np.maximum(d, tiny))
            mag = np.exp2(np.minimum(log2_scale + nlog, F32(LOG2_MAX_MAGNITUDE)))
            if n != 0:
                mag[d == 0] = 0
            return mag

        def reward(d, d2, reached, trunc, q_elbow):
            if kind == "discrete":
                r = np.where(reached, p.goal_value, np.where(trunc, p.fail_value, p.step_value))
                return r.astype(F32, copy=False)
            dn = power(d, d2, p.step_n, self.step_direct, self.log2_step_beta)
            r = -(dn * p.step_beta) if (self.step_direct and p.step_beta != 1) else -dn
            if p.step_eps:
                r -= p.step_eps
            if kind == "authors":
                neg = q_elbow < 0
                if neg.any():
                    pen = p.elbow_offset + p.elbow_gain * np.abs(q_elbow[neg] * _DEG)
                    r[neg] *= pen
            if reached.any():
                dr = d[reached]
                gn = power(dr, dr * dr, p.goal_n, self.goal_direct, F32(0))
                r[reached] = p.goal_beta / (F32(1) + gn)
            return r

        # Every episode's goal, from its own draw GOAL_DRAW + e: [K * B].
        ids = np.arange(B, dtype=np.intp)
        k0, k1 = kd[:, 0].copy(), kd[:, 1].copy()
        gw = draw_chunk(k0, k1, GOAL_DRAW, K, p.n_goal_u)  # [K, G, B]
        goal_xy, goal_z = self.goals(gw.transpose(1, 0, 2).reshape(p.n_goal_u, K * B) >> 8)

        # The first iteration of every run is the reset of episode 0.
        q = np.repeat(p.home[:, None], B, axis=1)
        act = np.zeros((J, B), np.int64)
        rowoff = (ids[None, :] * J + np.arange(J, dtype=np.intp)[:, None]) * (S * A)
        cell = np.full((J, B), spare, np.intp)
        thr = np.full(B, self.thr_table[0], np.int64)
        alpha = np.full(B, p.alpha_table[0], F32)
        gxy = goal_xy[:, :B].copy()
        gz = None if planar else goal_z[:B].copy()
        t = np.zeros(B, np.int32)
        ep = np.zeros(B, np.intp)
        ret = np.zeros(B, F32)
        fresh = ids.copy()  # runs whose iteration is a reset

        n_act = B
        it = 0
        chunk, tl = None, 0
        while n_act:
            if chunk is None or tl == chunk.shape[0]:
                T = int(min(_MAX_CHUNK_STEPS, max(1, _CHUNK_ELEMENTS // (nb * n_act))))
                # int64 words: every integer operation of the selection is
                # then one dtype (the cast is paid once per chunk).
                chunk, tl = draw_chunk(k0, k1, it, T, W).astype(np.int64), 0
            w = chunk[tl]
            tl += 1

            # Take action a (or, in a reset, go to the start pose): joints,
            # tool, distance, reward.
            qn = q + inc_flat.take(act + jA)
            if self.all_wrap:
                qn = self._wrap_joints(qn)
            elif self.any_wrap:
                qn = np.where(self.wrap_col, self._wrap_joints(qn), np.minimum(np.maximum(qn, self.lower), self.upper))
            else:
                np.maximum(qn, self.lower, out=qn)
                np.minimum(qn, self.upper, out=qn)
            if fresh.size:
                qn[:, fresh] = p.home[:, None] if home_start else q[:, fresh]
            xy, z, cum = self._fk(qn)
            exy = gxy - xy
            ez = None if planar else gz - z
            d, d2 = dist_of(exy, ez)
            reached = d <= tol
            q_elbow = qn[p.elbow]
            if kind == "authors":
                reached &= q_elbow >= 0
            t += 1
            if fresh.size:
                t[fresh] = 0
            trunc = t >= max_steps
            trunc &= ~reached
            r = reward(d, d2, reached, trunc, q_elbow)

            # Observe s', choose a' from the tables before the update.
            rel2 = self._row_offsets(exy, ez, qn, cum)
            act2, cell2, best2 = select(rowoff, rel2, w, thr)

            # TD update of every agent with the shared reward: no bootstrap
            # at termination, bootstrap at truncation (a reset's write goes
            # to the spare cell).
            q_sa = Qf.take(cell)
            boot = best2 if learner == "q_learning" else Qf.take(cell2)
            delta = boot * np.where(reached, F32(0), gamma)
            delta += r
            delta -= q_sa
            if learner == "hysteretic":
                delta *= np.where(delta >= 0, alpha, p.alpha_neg)
            else:
                delta *= alpha
            delta += q_sa
            Qf.put(cell, delta)
            q, act, cell = qn, act2, cell2
            ret += r
            if fresh.size:
                # A reset logs where the episode starts and takes no step.
                flat(out_start)[ids[fresh] * K + ep[fresh]] = d[fresh]
                ret[fresh] = 0
                reached[fresh] = False
                trunc[fresh] = False
                fresh = fresh[:0]
            it += 1

            ended = reached | trunc
            if not ended.any():
                continue
            e = np.flatnonzero(ended)
            rid, epi = ids[e], ep[e]
            at = rid * K + epi
            flat(out_steps)[at] = t[e]
            flat(out_success)[at] = reached[e]
            flat(out_returns)[at] = ret[e]
            flat(out_final)[at] = d[e]
            epi = epi + 1
            ep[e] = epi
            ret[e] = 0
            done = epi >= K
            c = e[~done]
            if c.size:
                # The next iteration resets these for their next episode.
                epc = epi[~done]
                g_at = epc * B + rid[~done]
                gxy[:, c] = goal_xy[:, g_at]
                if not planar:
                    gz[c] = goal_z[g_at]
                thr[c] = self.thr_table[epc]
                alpha[c] = p.alpha_table[epc]
                cell[:, c] = spare
                fresh = c
            if done.any():
                # Finished runs leave the working vectors.
                keep = np.ones(n_act, bool)
                keep[e[done]] = False
                fresh = (np.cumsum(keep) - 1)[fresh]
                ids, k0, k1, t, ep, ret, thr, alpha = (a[keep] for a in (ids, k0, k1, t, ep, ret, thr, alpha))
                if not planar:
                    gz = gz[keep]
                q, act, cell, rowoff, gxy = (a[:, keep] for a in (q, act, cell, rowoff, gxy))
                chunk = chunk[:, :, keep]
                n_act = int(ids.size)

        q_tables = Qf[:spare].reshape(B, J, S, A) if return_q else np.zeros((B, 0), F32)
        return PeerResult(
            steps=out_steps,
            success=out_success,
            returns=out_returns,
            final_distance=out_final,
            start_distance=out_start,
            total_steps=out_steps.sum(axis=1, dtype=np.int32),
            q_tables=q_tables,
        )

    def goals(self, bits):
        """Goals (xy [2, m], z [m] or None on a planar arm) from the high 24
        bits ``bits`` [G, m] of their draws' words."""
        p = self.p
        u = bits.astype(F32) * F32(2.0**-24)
        if p.goal_mode == "joints":
            qg = p.goal_q_low[:, None] + u * (p.goal_q_high - p.goal_q_low)[:, None]
            xy, z, _ = self._fk(qg)
            return xy, z
        r = p.r_low + u[0] * p.r_span
        phi = p.phi_low + u[1] * p.phi_span
        xy = np.stack([r * np.cos(phi), r * np.sin(phi)])
        if p.first_quadrant:
            np.abs(xy, out=xy)
        return xy, (None if p.robot == "planar" else np.full(r.shape, p.goal_z, F32))


def train_batch(cfg: dict, key_data, return_q: bool = False) -> PeerResult:
    """B runs of ``cfg``, one per row of ``key_data`` [B, 2] uint32; see
    :meth:`BatchPeer.run`."""
    return BatchPeer(cfg).run(key_data, return_q)
