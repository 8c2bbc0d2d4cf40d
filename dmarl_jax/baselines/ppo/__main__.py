"""``python -m dmarl_jax.baselines.ppo --config NAME [--seeds N] [--total-steps T] [--out DIR]``:
PPO on a config's arm, every seed in one vmapped program, scored by the
metrics of the tabular runs.

The env is the config's (its goals, tolerance, step limit and reward) with
the continuous observation; the hyperparameters are the config's searched
ones (:mod:`dmarl_jax.baselines.ppo.tuned`) where it has them, else
PPOConfig's defaults, with ``--set FIELD=VALUE`` over both. Prints the
hyperparameters, compile and run times, and episodes and environment steps
to convergence, the converged fraction and the final success with bootstrap
CIs. ``--out DIR`` (absent or empty) also gets ``ppo.json`` (all of it,
sealed with its sha256) and ``episodes.csv`` (seed, episode, success,
length, env_steps: one row per completed episode).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import jax
import numpy as np

from dmarl_jax.baselines import ppo, scoring
from dmarl_jax.baselines.ppo.tuned import TUNED
from dmarl_jax.cli_common import OneLineParser, command, int_in
from dmarl_jax.engine import files
from dmarl_jax.engine.paths import PathError, check_folder
from dmarl_jax.interop.make import config_of, env_of, name_of


def parse_args(argv):
    p = OneLineParser(
        prog="python -m dmarl_jax.baselines.ppo",
        description="PPO (factored categorical policy) on a config's arm, many seeds at once, "
        "scored by the tabular runs' convergence metrics.",
    )
    p.add_argument(
        "--config",
        default="paper_planar",
        metavar="FILE|NAME",
        help="a TOML config or a shipped config's name (default paper_planar)",
    )
    p.add_argument("--seeds", type=int_in(1, 4096), default=64, help="seeds, run as one program (default 64)")
    p.add_argument("--seed", type=int_in(0, 2**31 - 1), default=0, help="first seed (default 0)")
    p.add_argument(
        "--total-steps",
        type=int_in(1),
        default=None,
        help="environment steps per seed, all envs together (default: the tuned or PPOConfig's)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help=f"a PPOConfig field: {', '.join(f.name for f in dataclasses.fields(ppo.PPOConfig))}",
    )
    p.add_argument("--out", metavar="DIR", help="write ppo.json and episodes.csv into DIR (absent or empty)")
    return p.parse_args(argv)


def _value(field: dataclasses.Field, text: str):
    # Every PPOConfig field has a plain default, whose type parses the text.
    assert field.default is not dataclasses.MISSING, field.name
    kind = type(field.default)
    if kind is bool:
        if text.lower() not in ("true", "false"):
            raise ValueError(f"--set {field.name}: expected true or false, got {text!r}")
        return text.lower() == "true"
    try:
        return kind(text)
    except ValueError:
        raise ValueError(f"--set {field.name}: expected {kind.__name__}, got {text!r}") from None


def hyperparameters(name: str, sets: list[str], total_steps: int | None) -> ppo.PPOConfig:
    """The config's tuned PPOConfig (or the defaults) with ``--set`` and
    ``--total-steps`` applied; errors name the field and what is allowed."""
    fields = {f.name: f for f in dataclasses.fields(ppo.PPOConfig)}
    changes = dict(TUNED.get(name, {}))
    for item in sets:
        key, sep, text = item.partition("=")
        if not sep or key not in fields:
            raise ValueError(f"--set {item!r}: expected FIELD=VALUE with FIELD one of {', '.join(fields)}")
        changes[key] = _value(fields[key], text)
    if total_steps is not None:
        changes["total_steps"] = total_steps
    return ppo.PPOConfig().replace(**changes)


def _episodes_csv(runs, first_seed: int) -> str:
    rows = ["seed,episode,success,length,env_steps"]
    for s, (success, length, env_steps) in enumerate(runs):
        rows += [
            f"{first_seed + s},{k},{bool(a)},{b},{c}" for k, (a, b, c) in enumerate(zip(success, length, env_steps))
        ]
    return "\n".join(rows) + "\n"


def _check_out(out) -> Path:
    target = check_folder(out, "--out")
    if target.is_dir() and any(target.iterdir()):
        raise PathError(f"--out {out}: the folder is not empty; give a new or empty folder")
    return target


def run(args) -> int:
    try:
        folder = _check_out(args.out) if args.out else None
        name = name_of(args.config)
        cfg = hyperparameters(name, args.set, args.total_steps)
        env_cfg = config_of(args.config, observation={"kind": "continuous"})
        env, params = env_of(env_cfg, name)
        definition = env_cfg["metrics"]["definition"]
    except (ValueError, PathError) as err:  # ConfigError is a ValueError
        print(f"error: {err}", file=sys.stderr)
        return 2
    train = jax.jit(jax.vmap(ppo.make_train(env, params, cfg)))
    keys = jax.numpy.stack([jax.random.key(s) for s in range(args.seed, args.seed + args.seeds)])
    print(
        f"PPO on {env.name}: {args.seeds} seeds x {cfg.steps_run:,} env steps "
        f"({cfg.num_envs} envs x {cfg.num_steps} steps x {cfg.num_updates} updates)"
    )
    print("  " + ", ".join(f"{f.name}={getattr(cfg, f.name)}" for f in dataclasses.fields(cfg)))
    t = time.perf_counter()
    compiled = train.lower(keys).compile()
    t_compile = time.perf_counter() - t
    t = time.perf_counter()
    out = jax.tree.map(np.asarray, jax.block_until_ready(compiled(keys)))
    t_run = time.perf_counter() - t
    runs = ppo.episodes(out, cfg)
    score = scoring.score(runs, definition)
    print(f"  compile {t_compile:.1f} s, run {t_run:.1f} s ({args.seeds * cfg.steps_run / t_run:,.0f} env steps/s)")
    print(f"  converged ({definition}): {score['converged']:.0%} of {score['runs']} seeds")
    print(
        f"  env steps to convergence: median {score['env_steps_median']:,.0f}, mean {score['env_steps_mean']:,.0f} "
        f"[{score['env_steps_ci_low']:,.0f}, {score['env_steps_ci_high']:,.0f}]"
    )
    print(
        f"  episodes to convergence: median {score['episodes_median']:,.0f} (of {score['episodes_mean']:,.0f} "
        f"per seed, {cfg.num_envs} envs in parallel)"
    )
    print(
        f"  final success (last 10 episodes): {score['final_success_rate']:.0%} "
        f"[{score['final_ci_low']:.0%}, {score['final_ci_high']:.0%}]"
    )
    if folder is not None:
        folder.mkdir(parents=True, exist_ok=True)
        record = {
            "config": args.config,
            "seeds": [args.seed, args.seed + args.seeds - 1],
            "hyperparameters": dataclasses.asdict(cfg),
            "score": score,
            "compile_s": t_compile,
            "run_s": t_run,
        }
        files.atomic_write_text(folder / "episodes.csv", _episodes_csv(runs, args.seed))
        files.atomic_write_text(folder / "ppo.json", files.json_text(record))
        print(f"  wrote {folder / 'ppo.json'} and {folder / 'episodes.csv'}")
    return 0


main = command(parse_args, run, "no results were written")

if __name__ == "__main__":
    raise SystemExit(main())
