"""PPO's hyperparameters per shipped config, from a random search
(``experiments/ppo_search.py``: candidates x 4 seeds in one program, scored
by environment steps to convergence, the best confirmed on 64 fresh seeds;
docs/baselines.md). Fields not named keep :class:`~dmarl_jax.baselines.ppo.PPOConfig`'s
defaults; a config without an entry runs on the defaults."""

TUNED: dict[str, dict] = {}
