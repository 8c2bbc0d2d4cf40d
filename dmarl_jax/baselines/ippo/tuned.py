"""The joint agents' hyperparameters per shipped config, IPPO's and MAPPO's
alike (:mod:`dmarl_jax.baselines.mappo.tuned` is this table). Not searched
for them: PPO's searched draw (:mod:`dmarl_jax.baselines.ppo.tuned`, the
same draw on both paper arms) at the budgets both were confirmed with on
fresh seeds (``experiments/ppo_search.py --learner ippo|mappo
--confirm-tuned ppo`` and 16-seed runs, docs/baselines.md), so that the
command lines rerun the confirmed runs. Fields not named keep
:class:`~dmarl_jax.baselines.ppo.PPOConfig`'s defaults; a config without an
entry runs on the defaults."""

from dmarl_jax.baselines.ppo.tuned import TUNED as _PPO

TUNED: dict[str, dict] = {
    "paper_planar": dict(_PPO["paper_planar"]),
    # PPO's SCARA draw with twice PPO's budget (as on the planar arm, the joints as agents need about twice the steps).
    "paper_scara": {**_PPO["paper_scara"], "total_steps": 1_000_000},
}
