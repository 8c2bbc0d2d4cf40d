"""``python -m dmarl_jax.baselines.ippo --config NAME [--seeds N] [--total-steps T] [--out DIR]``:
IPPO on a config's arm, its joints as agents, every seed in one vmapped
program, with PPO's flags, printout and files (:mod:`dmarl_jax.baselines.cli`)."""

from __future__ import annotations

from dmarl_jax.baselines import ippo
from dmarl_jax.baselines.cli import main_for
from dmarl_jax.baselines.ippo.tuned import TUNED

main = main_for("ippo", "IPPO", TUNED, ippo.make_train)

if __name__ == "__main__":
    raise SystemExit(main())
