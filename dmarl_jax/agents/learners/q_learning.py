r"""Q-learning, the paper's eq. (1) (Watkins 1989).

.. math:: Q(s, a) \leftarrow Q(s, a) + \alpha\,[r + \gamma \max_{a'} Q(s', a') - Q(s, a)]
"""

from dmarl_jax.agents.base import Learner, plain_update
from dmarl_jax.agents.td import max_target

LEARNER = Learner(name="q_learning", target=max_target, update=plain_update)
