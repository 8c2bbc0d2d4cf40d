"""The library seen from other ecosystems: :func:`make` (gymnax's
``make``: the env and its params from a config), and with the ``gym``
extra a Gymnasium env and vector env (:mod:`.gymnasium_env`)."""
