"""How agents are laid out over the joints, one module each, named after
the architecture (the config's ``agent.architecture`` value) and holding
its :class:`dmarl_jax.agents.base.Architecture` as ``ARCHITECTURE``. A new
architecture is a new module here plus its test; nothing else names it."""

from dmarl_jax.agents.registry import Registry

_REGISTRY = Registry(__name__, __path__, "ARCHITECTURE", "architecture")
#: Every architecture's name, in alphabetical order.
NAMES = _REGISTRY.names
get = _REGISTRY.get
