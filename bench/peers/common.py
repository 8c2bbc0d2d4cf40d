"""What both performance peers share: the library's random words in NumPy,
a config decoded into float32 constants, and the result type.

The peers are written from the config schema and the protocol that
``dmarl_jax.train`` documents, not from its functions, and use no JAX: JAX is
what they are timed against. Only plain NumPy and the standard library run
here.
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple

import numpy as np

F32 = np.float32
PI = F32(np.pi)
TWO_PI = F32(2.0 * np.pi)

# Paper Table 1 (three-link planar arm) and Table 2 (SCARA, a1 = a2).
PLANAR_3LINK_LENGTHS = (8.625, 8.625, 6.125)
SCARA_LINK_LENGTHS = (20.0, 20.0)

# Draw indices from here on hold the episodes' goals (episode e: draw
# GOAL_DRAW + e); the loop's iterations use draws 0, 1, 2, ...
# (dmarl_jax.train.GOAL_DRAW; tests/test_peers.py checks they agree).
GOAL_DRAW = 1 << 31

# The library's rewards compute beta * d**n as 2**(log2 beta + n log2 d) with
# the exponent clipped here (dmarl_jax.core.rewards.LOG2_MAX_MAGNITUDE), so huge
# magnitudes saturate rather than overflow.
LOG2_MAX_MAGNITUDE = 115.0

# Threefry-2x32 (Salmon et al., SC 2011), 20 rounds: rotation constants of
# the even and odd groups of four rounds, and the key-schedule parity word.
_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))
_PARITY = np.uint32(0x1BD11BDA)


# -- random words -------------------------------------------------------------------


def threefry2x32(k0, k1, x0, x1):
    """Threefry-2x32, 20 rounds, on uint32 arrays broadcast together.

    Works in place on two output buffers of the full broadcast shape, so its
    ~110 array operations allocate nothing after the first two; uint32
    arithmetic wraps modulo 2**32 as the cipher needs (NumPy raises no
    overflow warning for arrays).

    Args:
      k0, k1: the key words (any broadcastable uint32 arrays).
      x0, x1: the counter words of each block.

    Returns:
      (y0, y1): uint32 arrays of the broadcast shape.
    """
    k0, k1, x0, x1 = (np.asarray(v, np.uint32) for v in (k0, k1, x0, x1))
    shape = np.broadcast_shapes(k0.shape, k1.shape, x0.shape, x1.shape)
    ks = (k0, k1, k0 ^ k1 ^ _PARITY)
    # The injected key words plus the round number, once per injection.
    inject = [(ks[(i + 1) % 3], ks[(i + 2) % 3] + np.uint32(i + 1)) for i in range(5)]
    y0 = np.empty(shape, np.uint32)
    y1 = np.empty(shape, np.uint32)
    tmp = np.empty(shape, np.uint32)
    np.add(x0, ks[0], out=y0)
    np.add(x1, ks[1], out=y1)
    for i in range(5):
        for r in _ROTATIONS[i % 2]:
            y0 += y1
            # y1 = rotl(y1, r) ^ y0
            np.left_shift(y1, r, out=tmp)
            y1 >>= 32 - r
            y1 |= tmp
            y1 ^= y0
        y0 += inject[i][0]
        y1 += inject[i][1]
    return y0, y1


def n_blocks(n_words: int) -> int:
    """Threefry blocks (two words each) of one draw."""
    return (n_words + 1) // 2


def draw_words(key_data, index, n_words: int) -> np.ndarray:
    """The library's words of draw ``index`` for every run.

    Block b of draw ``index`` is Threefry-2x32 of the counter (index, b)
    under the run's key; its outputs are words b and n_blocks + b
    (``dmarl_jax.core.random.draw_words``).

    Args:
      key_data: [R, 2] uint32 key words of R runs.
      index: an int, or an int array broadcast against the runs ([R] or
        [T, 1] for T draws of every run).
      n_words: words per draw.

    Returns:
      uint32 [..., R, n_words] (leading axes those of ``index``).
    """
    kd = np.asarray(key_data, np.uint32)
    nb = n_blocks(n_words)
    idx = np.asarray(index, np.uint32)[..., None]  # [..., R or 1, 1]
    y0, y1 = threefry2x32(kd[:, 0:1], kd[:, 1:2], idx, np.arange(nb, dtype=np.uint32))
    return np.concatenate([y0, y1], axis=-1)[..., :n_words]


def draw_chunk(k0, k1, first: int, n_draws: int, n_words: int) -> np.ndarray:
    """Draws ``first`` .. ``first + n_draws - 1`` of R runs in one Threefry
    evaluation, laid out for a step loop over the runs' vectors.

    Args:
      k0, k1: [R] uint32 key words.
      first: the first draw index (shared: runs advance in lockstep).
      n_draws: how many consecutive draws.
      n_words: words per draw.

    Returns:
      uint32 [n_draws, n_words, R]: entry [t, w] is word w of draw
      first + t of every run, contiguous over the runs.
    """
    nb = n_blocks(n_words)
    counters = (np.uint32(first) + np.arange(n_draws, dtype=np.uint32))[:, None, None]
    blocks = np.arange(nb, dtype=np.uint32)[None, :, None]
    y0, y1 = threefry2x32(k0[None, None, :], k1[None, None, :], counters, blocks)
    return np.concatenate([y0, y1], axis=1)[:, :n_words]


# -- the config as constants ---------------------------------------------------------


def schedule_table(init, decay, floor, n: int) -> np.ndarray:
    """[n] float32 max(init * decay**e, floor) for e = 0 .. n - 1, each in
    float32 as the library's per-episode schedules."""
    e = np.arange(n, dtype=F32)
    return np.maximum(F32(init) * np.power(F32(decay), e), F32(floor))


def explore_threshold(eps) -> np.ndarray:
    """The epsilon-greedy test as one integer compare on the whole word.

    The library explores when (word >> 16) / 2**16 < eps (both exact in
    float32: the quotient is a multiple of 2**-16); for an integer h that is
    h < ceil(eps * 2**16), i.e. word < ceil(eps * 2**16) * 2**16. int64, as
    eps = 1 gives 2**32.
    """
    return (np.ceil(np.asarray(eps, np.float64) * 65536.0).astype(np.int64)) << 16


@dataclasses.dataclass
class Problem:
    """A validated config reduced to what a run computes with.

    Float fields are float32 (scalars as ``np.float32``), as the library
    keeps them.

    Attributes:
      robot: ``planar`` (any planar chain) or ``scara``.
      J, A, S, K, n_bins, max_steps: joints, actions, states per table,
        episodes, joint bins, step limit.
      lengths: [J] planar link lengths (a_i); unused for the SCARA.
      lower, upper, home: [J] joint limits and home pose.
      wrap: [J] bool, joints that wrap into [-pi, pi) (others are clipped).
      prismatic: [J] bool.
      inc: [J, A] joint increment of each action (increments x step).
      tolerance, dead_zone: success radius; half-width of the zero band.
      goal_mode, first_quadrant, start, angle_mode, reward_kind, learner:
        the static choices.
      goal_q_low, goal_q_high: [J] ``joints`` goal box.
      r_low, r_span, phi_low, phi_span, goal_z: ``annulus`` goals.
      goal_beta, goal_n, step_beta, step_n, step_eps, elbow_offset,
        elbow_gain, goal_value, step_value, fail_value: reward parameters.
      elbow: index of the elbow joint (``authors`` reward).
      gamma, alpha_neg: agent constants.
      eps_table, alpha_table: [K + 1] per-episode schedules.
      q_init: initial Q value.
      n_words, n_goal_u: random words per loop iteration (one per agent),
        words of one goal draw.
      max_distance: a bound on any distance of the tool to a goal.
    """

    robot: str
    J: int
    A: int
    S: int
    K: int
    n_bins: int
    max_steps: int
    lengths: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    home: np.ndarray
    wrap: np.ndarray
    prismatic: np.ndarray
    inc: np.ndarray
    tolerance: np.float32
    dead_zone: np.float32
    goal_mode: str
    first_quadrant: bool
    start: str
    angle_mode: str
    reward_kind: str
    learner: str
    goal_q_low: np.ndarray
    goal_q_high: np.ndarray
    r_low: np.float32
    r_span: np.float32
    phi_low: np.float32
    phi_span: np.float32
    goal_z: np.float32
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
    elbow: int
    gamma: np.float32
    alpha_neg: np.float32
    eps_table: np.ndarray
    alpha_table: np.ndarray
    q_init: np.float32
    n_words: int
    n_goal_u: int
    max_distance: float

    @classmethod
    def from_config(cls, cfg: dict) -> Problem:
        """Decodes a config validated by ``dmarl_jax.config.validate``."""
        rb, env, obs, ag = cfg["robot"], cfg["env"], cfg["observation"], cfg["agent"]
        rw = cfg["reward"]
        if rb["name"] == "scara":
            robot, J = "scara", 4
            d4 = F32(rb["d4_max"])
            lengths = np.asarray(SCARA_LINK_LENGTHS, F32)
            lower = np.asarray([-np.pi, -np.pi, -np.pi, 0.0], F32)
            upper = np.asarray([np.pi, np.pi, np.pi, d4], F32)
            home = np.asarray([0, 0, 0, d4], F32)
            wrap = np.zeros(4, bool)
            prismatic = np.asarray([False, False, False, True])
            reach = sum(SCARA_LINK_LENGTHS) + float(d4)
        elif rb["name"] in ("planar_3link", "planar_chain"):
            robot = "planar"
            J = 3 if rb["name"] == "planar_3link" else rb["n_links"]
            ls = rb["lengths"]
            if ls is None:
                # Other chain lengths keep the paper arm's total reach.
                ls = PLANAR_3LINK_LENGTHS if J == 3 else [sum(PLANAR_3LINK_LENGTHS) / J] * J
            lengths = np.asarray(ls, F32)
            lower, upper = np.full(J, -np.pi, F32), np.full(J, np.pi, F32)
            home = np.zeros(J, F32)
            wrap = np.full(J, rb["joints"] == "continuous")
            prismatic = np.zeros(J, bool)
            reach = float(np.sum(np.asarray(ls, np.float64)))
        else:
            raise NotImplementedError(f"peers support planar arms and the SCARA, not {rb['name']!r}")
        if isinstance(obs["joint_bins"], list):
            raise NotImplementedError("peers support one joint_bins count for every agent")
        increments = np.atleast_1d(np.asarray(cfg["actions"]["increments"], F32))
        A = increments.size
        step = np.broadcast_to(np.asarray(cfg["actions"]["step"], F32), (J,))
        # float32 product, as the library's increments[a] * step_size[j].
        inc = (increments[None, :] * step[:, None]).astype(F32)
        per_joint = lambda v, dflt: dflt if v is None else np.broadcast_to(np.asarray(v, F32), (J,)).copy()
        if env["goal_z"] == "home":
            # Tool z at home: 0 for a planar arm; for the SCARA the prismatic
            # d4 acts along z_2 = -z_0 (alpha_2 = pi; cos(float32 pi) is -1
            # exactly in float32).
            goal_z = F32(0.0) if robot == "planar" else F32(-home[3])
        else:
            goal_z = F32(env["goal_z"])
        pick = lambda k, fallback: F32(rw[k] if rw[k] is not None else rw[fallback])
        K = cfg["experiment"]["episodes"]
        n_bins = obs["joint_bins"]
        n_goal_u = J if env["goal"] == "joints" else 2
        r_lo, r_hi = F32(env["goal_r_low"]), F32(env["goal_r_high"])
        p_lo, p_hi = F32(env["goal_phi_low"]), F32(env["goal_phi_high"])
        # A bound on any end-effector-to-goal distance (as the config's own
        # numerics check): the reach plus the largest goal norm.
        if env["goal"] == "joints":
            goal_norm = reach + (
                max(
                    [
                        abs(float(x))
                        for k in ("goal_q_low", "goal_q_high")
                        if env[k] is not None
                        for x in np.broadcast_to(env[k], (J,))[3:]
                    ]
                    + [0.0]
                )
                if robot == "scara"
                else 0.0
            )
        else:
            goal_norm = math.hypot(max(abs(env["goal_r_low"]), abs(env["goal_r_high"])), abs(float(goal_z)))
        return cls(
            robot=robot,
            J=J,
            A=A,
            S=27 * max(n_bins, 1),
            K=K,
            n_bins=n_bins,
            max_steps=env["max_steps"],
            lengths=lengths,
            lower=lower,
            upper=upper,
            home=home,
            wrap=wrap,
            prismatic=prismatic,
            inc=inc,
            tolerance=F32(env["tolerance"]),
            dead_zone=F32(obs["dead_zone"]),
            goal_mode=env["goal"],
            first_quadrant=bool(env["first_quadrant"]),
            start=env["start"],
            angle_mode=obs["angle"],
            reward_kind=rw["kind"],
            learner=ag["learner"],
            goal_q_low=per_joint(env["goal_q_low"], lower),
            goal_q_high=per_joint(env["goal_q_high"], upper),
            r_low=r_lo,
            r_span=F32(r_hi - r_lo),
            phi_low=p_lo,
            phi_span=F32(p_hi - p_lo),
            goal_z=goal_z,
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
            elbow=rw["elbow_joint"],
            gamma=F32(ag["gamma"]),
            alpha_neg=F32(ag["alpha_neg"]),
            eps_table=schedule_table(ag["epsilon"], ag["epsilon_decay"], ag["epsilon_min"], K + 1),
            alpha_table=schedule_table(ag["alpha"], ag["alpha_decay"], ag["alpha_min"], K + 1),
            q_init=F32(ag["q_init"]),
            n_words=J,
            n_goal_u=n_goal_u,
            max_distance=reach + goal_norm,
        )

    def direct_power_ok(self, beta, n) -> bool:
        """Whether beta * d**n may be formed directly (d * d, repeated
        products) for every distance this config can produce: its log2
        stays below the library's saturation point (and far from float32's
        overflow), so the direct power is the library's value up to
        rounding. The power alone is bounded too: it is formed before the
        product."""
        d = max(self.max_distance, 1.0)
        return max(math.log2(float(beta)), 0.0) + float(n) * math.log2(d) < LOG2_MAX_MAGNITUDE - 1


class PeerResult(NamedTuple):
    """Per-episode outputs of B runs, as ``dmarl_jax.train.TrainResult``.

    steps [B, K] int32, success [B, K] bool, returns, final_distance,
    start_distance [B, K] float32, total_steps [B] int32, q_tables
    [B, J, S, A] float32 (the final tables).
    """

    steps: np.ndarray
    success: np.ndarray
    returns: np.ndarray
    final_distance: np.ndarray
    start_distance: np.ndarray
    total_steps: np.ndarray
    q_tables: np.ndarray
