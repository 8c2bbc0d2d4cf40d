"""The ``rotated`` kinematics' precomputed pairs: each joint's (cos, sin)
of theta carried from step to step and turned by its action's increment,
with no transcendental in a step (:class:`~dmarl_jax.core.env.EnvSpec`'s
``kinematics``)."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from dmarl_jax.core.kinematics import joint_trig, rotate
from dmarl_jax.core.robots import Robot


class JointTrigTables(NamedTuple):
    """What the ``rotated`` kinematics precompute per run
    (:func:`trig_tables`, :meth:`~dmarl_jax.core.env.ReachEnv.trig_tables`), as (cos, sin) pairs [..., 2].

    Attributes:
      step: [J, A, 2] each action's increment of each joint (the identity
        on a prismatic joint, whose theta does not move).
      lower, upper: [J, 2] a clipped joint at its limits.
      home: [J, 2] the home pose.
    """

    step: jnp.ndarray
    lower: jnp.ndarray
    upper: jnp.ndarray
    home: jnp.ndarray


def trig_tables(robot: Robot, increments: jnp.ndarray, step_size: jnp.ndarray) -> JointTrigTables:
    """The pairs of one run: each action's turn of each joint ([A]
    ``increments`` times the joint's ``step_size`` [J]), the limits' and the
    home pose's pairs."""
    inc = increments[None, :] * step_size[:, None]  # [J, A]
    turn = jnp.stack([jnp.cos(inc), jnp.sin(inc)], axis=-1)
    identity = jnp.asarray([1.0, 0.0], jnp.float32)
    step = jnp.where(robot.prismatic[:, None, None], identity, turn)
    return JointTrigTables(
        step=step,
        lower=joint_trig(robot, robot.lower),
        upper=joint_trig(robot, robot.upper),
        home=joint_trig(robot, robot.home),
    )


def advance(
    robot: Robot, trig: jnp.ndarray, actions: jnp.ndarray, unclipped: jnp.ndarray, tables: JointTrigTables
) -> jnp.ndarray:
    """[J, 2] the pairs after one action per joint: ``trig`` turned by each
    action's increment, a clipped joint whose ``unclipped`` value left its
    limits at the limit's exact pair."""
    turned = rotate(trig, tables.step[jnp.arange(robot.n_joints), actions])
    clipped = ~robot.wrap & ~robot.prismatic
    return jnp.where(
        (clipped & (unclipped < robot.lower))[:, None],
        tables.lower,
        jnp.where((clipped & (unclipped > robot.upper))[:, None], tables.upper, turned),
    )
