r"""Hysteretic Q-learning (Matignon, Laurent and Le Fort-Piat 2007): the
Q-learning target with the hysteretic rates of
:mod:`dmarl_jax.agents.learners.hysteretic`."""

from dmarl_jax.agents.base import Learner
from dmarl_jax.agents.learners.hysteretic import ALPHA_NEG, hysteretic_update
from dmarl_jax.agents.td import max_target

LEARNER = Learner(
    name="hysteretic_q",
    target=max_target,
    update=hysteretic_update,
    rate_keys=("alpha", "alpha_neg"),
    params=(ALPHA_NEG,),
)
