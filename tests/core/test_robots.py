"""Robot DH tables: the paper's two robots, planar chains, and the checks
of make_robot."""

import numpy as np
import pytest
import jax.numpy as jnp

from dmarl_jax.core import robots
from dmarl_jax.core.kinematics import end_effector_position


def test_paper_robots_tables():
    p = robots.planar_3link()
    np.testing.assert_array_equal(np.asarray(p.a), np.float32([8.625, 8.625, 6.125]))  # Table 1
    assert not np.any(np.asarray(p.prismatic)) and np.all(np.asarray(p.alpha) == 0)
    s = robots.scara()
    np.testing.assert_array_equal(np.asarray(s.a), np.float32([20, 20, 0, 0]))  # Table 2
    np.testing.assert_array_equal(np.asarray(s.alpha), np.float32([0, np.pi, 0, 0]))
    np.testing.assert_array_equal(np.asarray(s.prismatic), [False, False, False, True])
    np.testing.assert_array_equal(np.asarray(s.home), np.float32([0, 0, 0, 2]))
    np.testing.assert_array_equal(np.asarray(s.upper)[3], np.float32(2.0))
    # Home pose: both links along x, d4 = 2 down the flipped z axis.
    np.testing.assert_allclose(np.asarray(end_effector_position(s, s.home)), [40, 0, -2], atol=1e-5)


def test_planar_chain_defaults_and_errors():
    assert robots.planar_3link().n_joints == 3
    r = robots.planar_chain(12)
    np.testing.assert_allclose(float(r.a.sum()), sum(robots.PLANAR_3LINK_LENGTHS), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(end_effector_position(r, jnp.zeros(12))),
                               [23.375, 0, 0], rtol=1e-5)
    assert robots.planar_chain(2, continuous=False).wrap.tolist() == [False, False]
    with pytest.raises(ValueError, match="n_links"):
        robots.planar_chain(0)
    with pytest.raises(ValueError, match="lengths"):
        robots.planar_chain(3, [1.0, 2.0])
    with pytest.raises(ValueError, match="positive"):
        robots.planar_chain(2, [1.0, -2.0])


def test_make_robot_checks_lengths_and_limits():
    ok = dict(theta=[0.0], d=[0.0], a=[1.0], alpha=[0.0], prismatic=[False], lower=[-1.0], upper=[1.0],
              wrap=[False], home=[0.0])
    assert robots.make_robot(**ok).n_joints == 1
    with pytest.raises(ValueError, match="one length per joint"):
        robots.make_robot(**{**ok, "a": [1.0, 2.0]})
    with pytest.raises(ValueError, match="must not exceed"):
        robots.make_robot(**{**ok, "lower": [2.0]})
