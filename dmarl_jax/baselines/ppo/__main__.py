"""``python -m dmarl_jax.baselines.ppo --config NAME [--seeds N] [--total-steps T] [--out DIR]``:
PPO on a config's arm, every seed in one vmapped program, scored by the
metrics of the tabular runs.

The env is the config's (its goals, tolerance, step limit and reward) with
the continuous observation; the hyperparameters are the config's searched
ones (:mod:`dmarl_jax.baselines.ppo.tuned`) where it has them, else
PPOConfig's defaults, with ``--set FIELD=VALUE`` over both. The flags,
printout and files (``ppo.json``, ``episodes.csv``) and the rules of
``--out`` are those of every deep-RL baseline (:mod:`dmarl_jax.baselines.cli`).
"""

from __future__ import annotations

from dmarl_jax.baselines import cli, ppo
from dmarl_jax.baselines.ppo.tuned import TUNED
from dmarl_jax.interop.make import env_of


def hyperparameters(name: str, sets: list[str], total_steps: int | None) -> ppo.PPOConfig:
    """The config's tuned PPOConfig (or the defaults) with ``--set`` and
    ``--total-steps`` applied (:func:`dmarl_jax.baselines.cli.hyperparameters`)."""
    return cli.hyperparameters(TUNED, name, sets, total_steps)


main = cli.main_for(
    "ppo",
    "PPO",
    TUNED,
    lambda env_and_params, cfg: ppo.make_train(env_and_params[0], env_and_params[1], cfg),
    make_env=env_of,
    description="PPO (factored categorical policy) on a config's arm, many seeds at once, "
    "scored by the tabular runs' convergence metrics.",
)

if __name__ == "__main__":
    raise SystemExit(main())
