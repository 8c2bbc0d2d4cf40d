r"""SARSA, the paper's learner (Fig. 2 and 4; Rummery and Niranjan 1994).

.. math:: Q(s, a) \leftarrow Q(s, a) + \alpha\,[r + \gamma Q(s', a') - Q(s, a)]

with a' the action the agent selects next at s'.
"""

from dmarl_jax.agents.base import Learner, plain_update
from dmarl_jax.agents.td import sarsa_target

LEARNER = Learner(name="sarsa", target=sarsa_target, update=plain_update)
