"""A random search of PPO's hyperparameters on one arm, confirmed on fresh seeds.

``python experiments/ppo_search.py --config paper_planar [--total-steps 300000] [--candidates 12]
[--seeds 4] [--confirm-seeds 64] [--out FILE.json]``, or
``python experiments/ppo_search.py --reconfirm FILE.json --total-steps T --out FILE2.json``

Every candidate draws PPO's traced hyperparameters (learning rate, entropy
coefficient, discount, GAE lambda, clip range, value coefficient, gradient
clip, reward scale, symlog) from the ranges below; candidate 0 is
:class:`~dmarl_jax.baselines.ppo.PPOConfig`'s defaults with lr 1e-3 and
symlog. All candidates x seeds run as one vmapped program. The score is the
mean over seeds of environment steps to convergence, a seed that never
converged counted as the whole budget (lower is better). The best candidate
is then run on ``--confirm-seeds`` seeds never used in the search (seeds
1000 on), scored with :func:`dmarl_jax.baselines.scoring.score`, and timed
alone on one seed (compile apart). Prints each candidate's score and writes
everything to ``--out``. ``--reconfirm`` takes a record this script wrote and
runs its best candidate's confirmation (and the one-seed timing) again with
``--total-steps`` steps per seed, keeping the search's candidates and scores
(``search_total_steps`` says at which budget they were scored).
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

import dmarl_jax
from dmarl_jax.baselines import ppo, scoring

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


def run(env, params, cfg: ppo.PPOConfig, hypers: list[ppo.Hyper], seeds: list[int]):
    """Every (hyper, seed) pair as one vmapped program; returns (out, compile s, run s)."""
    train = jax.jit(jax.vmap(ppo.make_train(env, params, cfg)))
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


def search(env, params, base: ppo.PPOConfig, args) -> tuple[list[dict], list[float], int]:
    """(candidates, their scores, the best one's index): every candidate on
    ``args.seeds`` seeds, one vmapped program."""
    cands = candidates(args.candidates, args.search_seed)
    hypers = [base.replace(**c).hyper() for c in cands for _ in range(args.seeds)]
    seeds = [s for _ in cands for s in range(args.seeds)]
    out, t_c, t_r = run(env, params, base, hypers, seeds)
    runs = ppo.episodes(out, base)
    print(
        f"{args.config}: {len(cands)} candidates x {args.seeds} seeds, {base.steps_run} steps each: "
        f"compile {t_c:.1f} s, run {t_r:.1f} s"
    )
    scores = []
    for i, c in enumerate(cands):
        mine = runs[i * args.seeds : (i + 1) * args.seeds]
        s = scoring.score(mine, n_boot=10)
        scores.append(censored_steps(s, base.steps_run))
        print(
            f"  {i:2d} score {scores[-1]:9.0f}  converged {s['converged']:.2f}  final {s['final_success_rate']:.2f}  "
            + " ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in c.items())
        )
    return cands, scores, int(np.argmin(scores))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="paper_planar")
    ap.add_argument("--total-steps", type=int, default=300_000)
    ap.add_argument("--candidates", type=int, default=12)
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--confirm-seeds", type=int, default=64)
    ap.add_argument("--search-seed", type=int, default=0)
    ap.add_argument("--out", default=None)
    ap.add_argument("--reconfirm", metavar="FILE.json", default=None, help="a record of this script's to confirm again")
    args = ap.parse_args(argv)

    base = ppo.PPOConfig(total_steps=args.total_steps)
    if args.reconfirm:
        with open(args.reconfirm) as f:
            searched = json.load(f)
        args.config, args.seeds = searched["config"], searched["search_seeds"]
        cands, scores, best = searched["candidates"], searched["scores"], searched["best"]
        search_steps = searched.get("search_total_steps", searched["total_steps"])
        env, params = dmarl_jax.make(args.config, observation={"kind": "continuous"})
    else:
        env, params = dmarl_jax.make(args.config, observation={"kind": "continuous"})
        cands, scores, best = search(env, params, base, args)
        search_steps = base.steps_run
    tuned = base.replace(**cands[best])
    print(f"best: candidate {best}")

    confirm = list(range(CONFIRM_SEED0, CONFIRM_SEED0 + args.confirm_seeds))
    out, t_c2, t_r2 = run(env, params, tuned, [tuned.hyper()] * len(confirm), confirm)
    final = scoring.score(ppo.episodes(out, tuned))
    print("confirmed on fresh seeds:", {k: round(v, 3) if isinstance(v, float) else v for k, v in final.items()})

    # One seed alone: what a user waits for one PPO run on this CPU.
    one = jax.jit(ppo.make_train(env, params, tuned))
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
    record = {
        "config": args.config,
        "total_steps": tuned.steps_run,
        "search_total_steps": search_steps,
        "search_seeds": args.seeds,
        "candidates": cands,
        "scores": scores,
        "best": best,
        "tuned": cands[best],
        "confirm_seeds": [confirm[0], confirm[-1]],
        "confirmed": final,
        "batch_compile_s": t_c2,
        "batch_run_s": t_r2,
        "one_seed_compile_s": one_compile,
        "one_seed_run_s": one_run,
    }
    if args.out:
        with open(args.out, "w") as f:
            json.dump(record, f, indent=1)


if __name__ == "__main__":
    main()
