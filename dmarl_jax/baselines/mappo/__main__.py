"""``python -m dmarl_jax.baselines.mappo --config NAME [--seeds N] [--total-steps T] [--out DIR]``:
MAPPO on a config's arm, its joints as agents, every seed in one vmapped
program, with PPO's flags, printout and files (:mod:`dmarl_jax.baselines.cli`)."""

from __future__ import annotations

from dmarl_jax.baselines import mappo
from dmarl_jax.baselines.cli import main_for
from dmarl_jax.baselines.mappo.tuned import TUNED

main = main_for("mappo", "MAPPO", TUNED, mappo.make_train)

if __name__ == "__main__":
    raise SystemExit(main())
