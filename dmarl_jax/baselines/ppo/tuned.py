"""PPO's hyperparameters per shipped config, from a random search
(``experiments/ppo_search.py``: 12 candidates, 8 on the PUMA 560, x 4 seeds
in one program, scored by environment steps to convergence; the best
confirmed on 64 fresh seeds, docs/baselines.md). The values are the drawn
ones, unrounded, so that the command line reruns the confirmed runs. Fields
not named keep :class:`~dmarl_jax.baselines.ppo.PPOConfig`'s defaults; a
config without an entry runs on the defaults."""

#: The candidate that won the search on both paper arms (the same draw).
_SEARCHED = {
    "lr": 0.0005219606157939583,
    "ent_coef": 0.015972364785234915,
    "gamma": 0.95,
    "gae_lambda": 0.98,
    "clip_eps": 0.2,
    "vf_coef": 0.5,
    "max_grad_norm": 1.0,
    "reward_scale": 0.01938552487550625,
    "symlog": True,
}

#: The PUMA 560's winner (8 candidates, the first 8 of the same draws, scored at 400,000 steps per
#: seed; confirmed at 1,200,000).
_SEARCHED_PUMA = {
    "lr": 0.0008109581224658475,
    "ent_coef": 0.0008921046942302738,
    "gamma": 0.98,
    "gae_lambda": 0.98,
    "clip_eps": 0.3,
    "vf_coef": 1.0,
    "max_grad_norm": 0.5,
    "reward_scale": 0.39979476683998766,
    "symlog": True,
}

TUNED: dict[str, dict] = {
    "paper_planar": {**_SEARCHED, "total_steps": 300_000},
    "paper_scara": {**_SEARCHED, "total_steps": 500_000},
    "puma560_tuned": {**_SEARCHED_PUMA, "total_steps": 1_200_000},
    # The pose task's search (8 candidates x 1 seed at 262,144 steps: none converged) ranked the same
    # draw first by final success; confirmed on 8 fresh seeds at 2,097,152 steps.
    "puma560_pose_tuned": {**_SEARCHED_PUMA, "total_steps": 2_097_152},
}
