"""The tabular learners, one module each, named after the learner (the
config's ``agent.learner`` value) and holding its
:class:`dmarl_jax.agents.base.Learner` as ``LEARNER``. A new learner is a
new module here plus its test; nothing else names it."""

from dmarl_jax.agents.registry import Registry

_REGISTRY = Registry(__name__, __path__, "LEARNER", "learner")
#: Every learner's name, in alphabetical order.
NAMES = _REGISTRY.names
get = _REGISTRY.get
