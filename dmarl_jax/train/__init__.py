"""Training: one run as a pure function of (key, params), the lockstep lane
batcher, and greedy rollouts of trained tables.

``make_train(spec)`` and ``make_train_batch(spec, lanes=None)`` are the
public entry points; :mod:`dmarl_jax.train.run` holds one run's iteration.
"""

from dmarl_jax.train.lanes import make_train, make_train_batch
from dmarl_jax.train.run import GOAL_DRAW, draw_words
from dmarl_jax.train.spec import Params, RunState, TrainResult, TrainSpec

__all__ = [
    "GOAL_DRAW",
    "Params",
    "RunState",
    "TrainResult",
    "TrainSpec",
    "draw_words",
    "make_train",
    "make_train_batch",
]
