"""The tabular learners, one module each, named after the learner (the
config's ``agent.learner`` value) and holding its
:class:`dmarl_jax.agents.base.Learner` as ``LEARNER``, with the config keys
it adds (``params``: default, bounds, doc), from which the config schema,
:class:`dmarl_jax.agents.params.AgentParams` and the checks derive. A new
learner is a new module here plus its test; nothing else names it."""

from dmarl_jax.agents.registry import Registry

_REGISTRY = Registry(__name__, __path__, "LEARNER", "learner")
#: Every learner's name, in alphabetical order.
NAMES = _REGISTRY.names
get = _REGISTRY.get
#: Every learner, in the order of :data:`NAMES` (imports every module).
values = _REGISTRY.values
