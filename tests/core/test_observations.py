"""The goal reaching index and the joint bins at hand-computed points."""

import jax.numpy as jnp
import numpy as np

from dmarl_jax.core import observations as O, robots


def test_goal_index_hand_computed():
    pos = jnp.zeros(3)
    # x error +1 -> 2, y error -1 -> 0, z error 0 -> 1: 9 * 2 + 3 * 0 + 1 = 19.
    assert int(O.goal_index(pos, jnp.asarray([1.0, -1.0, 0.0]), 0.0)) == 19
    # Inside a dead zone of 1.5 every axis counts as 1: 9 + 3 + 1 = 13.
    assert int(O.goal_index(pos, jnp.asarray([1.0, -1.0, 0.0]), 1.5)) == 13
    # The band is closed: an error of exactly the dead zone is "zero".
    assert int(O.goal_index(pos, jnp.asarray([0.5, 0.5, -0.5]), 0.5)) == 13
    assert int(O.goal_index(pos, jnp.asarray([0.6, 0.6, -0.6]), 0.5)) == 9 * 2 + 3 * 2 + 0


def test_joint_bins_relative_absolute_and_prismatic():
    r = robots.planar_3link()
    q = jnp.asarray([-3.0, 0.1, 3.0])
    # (x + pi) / 2pi * 4: -3 -> 0.09 -> 0; 0.1 -> 2.06 -> 2; 3 -> 3.9 -> 3.
    assert O.joint_bins(r, q, 4, "relative").tolist() == [0, 2, 3]
    # Link orientations -3, -2.9, 0.1 -> 0.09, 0.15, 2.06: bins 0, 0, 2.
    assert O.joint_bins(r, q, 4, "absolute").tolist() == [0, 0, 2]
    # No bins: every agent is in bin 0.
    assert O.joint_bins(r, q, 0, "relative").tolist() == [0, 0, 0]
    s = robots.scara()
    # d4 = 1.2 over [0, 2] in 4 bins: 2.4 -> bin 2; angles over [-pi, pi).
    assert O.joint_bins(s, jnp.asarray([0.0, 0.0, 0.0, 1.2]), 4, "relative").tolist() == [2, 2, 2, 2]


def test_observe_combines_index_and_bin():
    r = robots.planar_3link()
    q = jnp.asarray([-3.0, 0.1, 3.0])
    obs = O.observe(r, q, jnp.zeros(3), jnp.asarray([1.0, -1.0, 0.0]), 0.0, 4, "relative")
    assert obs.tolist() == [19 * 4 + 0, 19 * 4 + 2, 19 * 4 + 3]
    assert O.observe(r, q, jnp.zeros(3), jnp.asarray([1.0, -1.0, 0.0]), 0.0, 0, "relative").tolist() == [19] * 3
    assert O.n_states(0) == 27 and O.n_states(8) == 216
    # float32 sums: -3 + 0.1 + 3 is 0.1 to within rounding.
    np.testing.assert_allclose(np.asarray(O.joint_features(r, q, "absolute")), [-3.0, -2.9, 0.1], atol=1e-6)


def test_per_agent_bin_counts():
    r = robots.planar_3link()
    q = jnp.asarray([-3.0, 0.1, 3.0])
    # Agent 0 sees no bin, agent 1 four bins (2.06 -> 2), agent 2 two bins (0.98 -> 1).
    assert O.joint_bins(r, q, (0, 4, 2), "relative").tolist() == [0, 2, 1]
    assert O.max_bins((0, 4, 2)) == 4 and O.n_states((0, 4, 2)) == 27 * 4
    obs = O.observe(r, q, jnp.zeros(3), jnp.asarray([1.0, -1.0, 0.0]), 0.0, (0, 4, 2), "relative")
    assert obs.tolist() == [19 * 4 + 0, 19 * 4 + 2, 19 * 4 + 1]
    # One count for everyone is the same as that count in a tuple.
    assert O.joint_bins(r, q, (4, 4, 4), "absolute").tolist() == O.joint_bins(r, q, 4, "absolute").tolist()
