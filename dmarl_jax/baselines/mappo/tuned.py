"""MAPPO's hyperparameters per shipped config. Not searched for MAPPO itself:
the paper arms' PPO winner (:mod:`dmarl_jax.baselines.ppo.tuned`, the same
draw won on both), confirmed for MAPPO on fresh seeds
(``experiments/ppo_search.py --learner mappo --confirm-tuned ppo``,
docs/baselines.md), so that the command line reruns the confirmed runs.
Fields not named keep :class:`~dmarl_jax.baselines.ppo.PPOConfig`'s
defaults; a config without an entry runs on the defaults."""

from dmarl_jax.baselines.ppo.tuned import TUNED as _PPO

TUNED: dict[str, dict] = {
    "paper_planar": dict(_PPO["paper_planar"]),
    # PPO's SCARA draw with twice PPO's budget (as on the planar arm, the joints as agents need about twice the steps).
    "paper_scara": {**_PPO["paper_scara"], "total_steps": 1_000_000},
}
