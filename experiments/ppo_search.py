"""A random search of PPO's hyperparameters on one arm, confirmed on fresh seeds.

``python experiments/ppo_search.py --config paper_planar [--learner ppo] [--total-steps 300000]
[--candidates 12] [--seeds 4] [--confirm-seeds 64] [--out FILE.json]``, or
``python experiments/ppo_search.py --reconfirm FILE.json --total-steps T --out FILE2.json``

``--confirm-tuned LEARNER`` skips the search and confirms LEARNER's searched
hyperparameters for the config (``ppo``: the PPO baseline's) with
``--learner``.

``--learner`` is ``ppo`` (one agent for the arm, :mod:`dmarl_jax.baselines.ppo`),
``ippo`` or ``mappo`` (the joints as agents, :mod:`dmarl_jax.baselines.ippo`,
:mod:`dmarl_jax.baselines.mappo`); all take the same hyperparameters.

Every candidate draws PPO's traced hyperparameters (learning rate, entropy
coefficient, discount, GAE lambda, clip range, value coefficient, gradient
clip, reward scale, symlog) from the ranges below; candidate 0 is
:class:`~dmarl_jax.baselines.ppo.PPOConfig`'s defaults with lr 1e-3 and
symlog. All candidates x seeds run as one vmapped program. The score is the
mean over seeds of environment steps to convergence, a seed that never
converged counted as the whole budget (lower is better); equal scores (no
seed converged, as on the pose task at a short budget) are ranked by the
final success rate (higher is better). The best candidate
is then run on ``--confirm-seeds`` seeds never used in the search (seeds
1000 on), scored with :func:`dmarl_jax.baselines.scoring.score`, and timed
alone on one seed (compile apart). Prints each candidate's score and writes
everything to ``--out``. ``--reconfirm`` takes a record this script wrote and
runs its best candidate's confirmation (and the one-seed timing) again with
``--total-steps`` steps per seed, keeping the search's candidates and scores
(``search_total_steps`` says at which budget they were scored).
``--confirm-seeds 0`` writes the search alone (to confirm with
``--reconfirm``), and ``--no-time-one`` skips the one-seed timing.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

import dmarl_jax
from dmarl_jax.baselines import ippo, mappo, ppo, scoring
from dmarl_jax.baselines.ippo.tuned import TUNED as IPPO_TUNED
from dmarl_jax.baselines.mappo.tuned import TUNED as MAPPO_TUNED
from dmarl_jax.baselines.ppo.tuned import TUNED as PPO_TUNED
from dmarl_jax.interop.multi_agent import make_multi_agent

#: The search ranges: ("log", low, high) log-uniform, or a tuple of choices.
SPACE = {
    "lr": ("log", 1e-4, 3e-3),
    "ent_coef": ("log", 1e-4, 3e-2),
    "gamma": (0.95, 0.98, 0.99, 0.995),
    "gae_lambda": (0.9, 0.95, 0.98),
    "clip_eps": (0.1, 0.2, 0.3),
    "vf_coef": (0.25, 0.5, 1.0),
    "max_grad_norm": (0.5, 1.0),
    "reward_scale": ("log", 1e-3, 10.0),
    "symlog": (False, True),
}
CONFIRM_SEED0 = 1000


def candidates(n: int, seed: int) -> list[dict]:
    rng = np.random.default_rng(seed)
    out = [{"lr": 1e-3, "symlog": True, "reward_scale": 0.1}]
    for _ in range(n - 1):
        c = {}
        for k, space in SPACE.items():
            if space[0] == "log":
                c[k] = float(np.exp(rng.uniform(np.log(space[1]), np.log(space[2]))))
            else:
                v = space[rng.integers(len(space))]
                c[k] = v if isinstance(v, bool) else float(v)
        out.append(c)
    return out


def trainer(learner: str, config: str):
    """``make(cfg) -> train`` for a learner on a config's arm (continuous observations)."""
    if learner == "ppo":
        env, params = dmarl_jax.make(config, observation={"kind": "continuous"})
        return lambda cfg: ppo.make_train(env, params, cfg)
    module = {"ippo": ippo, "mappo": mappo}[learner]
    env = make_multi_agent(config, observation={"kind": "continuous"})
    return lambda cfg: module.make_train(env, cfg)


def run(make, cfg: ppo.PPOConfig, hypers: list[ppo.Hyper], seeds: list[int]):
    """Every (hyper, seed) pair as one vmapped program; returns (out, compile s, run s)."""
    train = jax.jit(jax.vmap(make(cfg)))
    keys = jnp.stack([jax.random.key(s) for s in seeds])
    stacked = jax.tree.map(lambda *x: jnp.stack(x), *hypers)
    t = time.perf_counter()
    compiled = train.lower(keys, stacked).compile()
    t_compile = time.perf_counter() - t
    t = time.perf_counter()
    out = jax.block_until_ready(compiled(keys, stacked))
    return jax.tree.map(np.asarray, out), t_compile, time.perf_counter() - t


def censored_steps(s: dict, budget: int) -> float:
    """A candidate's score from its :func:`scoring.score` dict: mean env steps
    to convergence, a seed that never converged counted as ``budget``."""
    conv = s["converged"]
    med = s["env_steps_mean"] if conv else 0.0
    return conv * med + (1 - conv) * budget


def best_of(scores: list[float], finals: list[float]) -> int:
    """The best candidate: the lowest score, ties broken by the highest
    final success rate (then by the lower index)."""
    return min(range(len(scores)), key=lambda i: (scores[i], -finals[i], i))


def search(make, base: ppo.PPOConfig, args) -> tuple[list[dict], list[float], list[float], int]:
    """(candidates, their scores, their final success rates, the best one's
    index): every candidate on ``args.seeds`` seeds, one vmapped program."""
    cands = candidates(args.candidates, args.search_seed)
    hypers = [base.replace(**c).hyper() for c in cands for _ in range(args.seeds)]
    seeds = [s for _ in cands for s in range(args.seeds)]
    out, t_c, t_r = run(make, base, hypers, seeds)
    runs = ppo.episodes(out, base)
    print(
        f"{args.config}: {len(cands)} candidates x {args.seeds} seeds, {base.steps_run} steps each: "
        f"compile {t_c:.1f} s, run {t_r:.1f} s"
    )
    scores, finals = [], []
    for i, c in enumerate(cands):
        mine = runs[i * args.seeds : (i + 1) * args.seeds]
        s = scoring.score(mine, n_boot=10)
        scores.append(censored_steps(s, base.steps_run))
        finals.append(float(s["final_success_rate"]))
        print(
            f"  {i:2d} score {scores[-1]:9.0f}  converged {s['converged']:.2f}  final {s['final_success_rate']:.2f}  "
            + " ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in c.items())
        )
    return cands, scores, finals, best_of(scores, finals)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="paper_planar")
    ap.add_argument("--learner", choices=("ppo", "ippo", "mappo"), default="ppo")
    ap.add_argument("--total-steps", type=int, default=300_000)
    ap.add_argument("--candidates", type=int, default=12)
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--confirm-seeds", type=int, default=64)
    ap.add_argument("--search-seed", type=int, default=0)
    ap.add_argument("--out", default=None)
    ap.add_argument("--reconfirm", metavar="FILE.json", default=None, help="a record of this script's to confirm again")
    ap.add_argument("--confirm-tuned", choices=("ppo", "ippo", "mappo"), default=None, help="no search: confirm these")
    ap.add_argument("--no-time-one", action="store_true", help="skip the one-seed timing")
    args = ap.parse_args(argv)

    base = ppo.PPOConfig(total_steps=args.total_steps)
    if args.reconfirm:
        with open(args.reconfirm) as f:
            searched = json.load(f)
        args.config, args.seeds = searched["config"], searched["search_seeds"]
        args.learner = searched.get("learner", "ppo")
        cands, scores, best = searched["candidates"], searched["scores"], searched["best"]
        finals = searched.get("final_success")
        search_steps = searched.get("search_total_steps", searched["total_steps"])
        make = trainer(args.learner, args.config)
    elif args.confirm_tuned:
        make = trainer(args.learner, args.config)
        tuned_of = {"ppo": PPO_TUNED, "ippo": IPPO_TUNED, "mappo": MAPPO_TUNED}[args.confirm_tuned]
        given = {k: v for k, v in tuned_of[args.config].items() if k != "total_steps"}
        cands, scores, finals, best, args.seeds, search_steps = [given], [float("nan")], None, 0, 0, 0
    else:
        make = trainer(args.learner, args.config)
        cands, scores, finals, best = search(make, base, args)
        search_steps = base.steps_run
    tuned = base.replace(**cands[best])
    print(f"best: candidate {best}")
    record = {
        "config": args.config,
        "learner": args.learner,
        "total_steps": tuned.steps_run,
        "search_total_steps": search_steps,
        "search_seeds": args.seeds,
        "candidates": cands,
        "scores": scores,
        **({} if finals is None else {"final_success": finals}),
        "best": best,
        "tuned": cands[best],
    }
    if args.confirm_seeds:
        record.update(confirm(make, tuned, args))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(record, f, indent=1)


def confirm(make, tuned: ppo.PPOConfig, args) -> dict:
    """The best candidate on ``args.confirm_seeds`` fresh seeds (from
    CONFIRM_SEED0), and one seed alone timed unless ``args.no_time_one``."""
    seeds = list(range(CONFIRM_SEED0, CONFIRM_SEED0 + args.confirm_seeds))
    out, t_c2, t_r2 = run(make, tuned, [tuned.hyper()] * len(seeds), seeds)
    final = scoring.score(ppo.episodes(out, tuned))
    print("confirmed on fresh seeds:", {k: round(v, 3) if isinstance(v, float) else v for k, v in final.items()})
    record = {"confirm_seeds": [seeds[0], seeds[-1]], "confirmed": final, "batch_compile_s": t_c2, "batch_run_s": t_r2}
    if args.no_time_one:
        return record
    # One seed alone: what a user waits for one PPO run on this CPU.
    one = jax.jit(make(tuned))
    t = time.perf_counter()
    compiled = one.lower(jax.random.key(CONFIRM_SEED0)).compile()
    one_compile = time.perf_counter() - t
    t = time.perf_counter()
    jax.block_until_ready(compiled(jax.random.key(CONFIRM_SEED0)))
    one_run = time.perf_counter() - t
    print(
        f"one seed alone: compile {one_compile:.1f} s, run {one_run:.1f} s "
        f"({tuned.steps_run / one_run:.3g} env steps/s)"
    )
    return {**record, "one_seed_compile_s": one_compile, "one_seed_run_s": one_run}


if __name__ == "__main__":
    main()
