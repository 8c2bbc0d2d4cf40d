r"""Expected SARSA (van Seijen, van Hasselt, Whiteson and Wiering 2009).

.. math:: Q(s, a) \leftarrow Q(s, a) + \alpha\,[r + \gamma \textstyle\sum_{a'} \pi(a' \mid s') Q(s', a') - Q(s, a)]

with :math:`\pi` the epsilon-greedy policy the agent acts with (its
episode's epsilon and its tie-break); the sampled a' no longer adds noise
to the target.
"""

from dmarl_jax.agents.base import Learner, plain_update
from dmarl_jax.agents.td import expected_target

LEARNER = Learner(name="expected_sarsa", target=expected_target, update=plain_update)
