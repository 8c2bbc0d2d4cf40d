"""The command lines of the deep-RL baselines (``python -m
dmarl_jax.baselines.ppo``, ``... .ippo``, ``... .mappo``): one set of flags,
checks, printout and files for a learner of any env. :func:`main_for` takes
the learner's ``make_train`` and the env's builder (by default the joints as
agents, :class:`~dmarl_jax.interop.multi_agent.MultiAgentReachEnv`).

``--config NAME [--seeds N] [--seed S] [--total-steps T] [--set FIELD=VALUE]
[--out DIR]``: the config's arm (its goals, tolerance, step limit and
reward; the continuous observation), every seed in one vmapped program; the
hyperparameters are the learner's searched ones for the config where it has
them, else :class:`~dmarl_jax.baselines.ppo.PPOConfig`'s defaults, with
``--set`` and ``--total-steps`` over both. Prints the hyperparameters,
compile and run times, and episodes and environment steps to convergence,
the converged fraction and the final success with bootstrap CIs. ``--out
DIR`` also gets ``<learner>.json`` (all of it, sealed with its sha256) and
``episodes.csv`` (seed, episode, success, length, env_steps: one row per
completed episode): DIR must be new, empty or a folder the library wrote,
and only files it wrote there are replaced (:mod:`dmarl_jax.engine.owned`);
its lock is held from before training to after the last write.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable

import jax
import numpy as np

from dmarl_jax.baselines import ppo, scoring
from dmarl_jax.cli_common import OneLineParser, command, int_in, shown
from dmarl_jax.engine import files, owned
from dmarl_jax.engine.paths import PathError
from dmarl_jax.interop.make import config_of, env_of, name_of
from dmarl_jax.interop.multi_agent import MultiAgentReachEnv


def parser(learner: str, description: str) -> OneLineParser:
    """The command's flags, for ``python -m dmarl_jax.baselines.<learner>``."""
    p = OneLineParser(prog=f"python -m dmarl_jax.baselines.{learner}", description=description)
    p.add_argument(
        "--config",
        default="paper_planar",
        metavar="FILE|NAME",
        help="a TOML config or a shipped config's name (default paper_planar)",
    )
    p.add_argument("--seeds", type=int_in(1, 4096), default=64, help="seeds, run as one program (default 64)")
    p.add_argument("--seed", type=int_in(0, 2**31 - 1), default=0, help="first seed (default 0)")
    total = "environment steps per seed, all envs together (default: the tuned or PPOConfig's)"
    p.add_argument("--total-steps", type=int_in(1), default=None, help=total)
    fields = ", ".join(f.name for f in dataclasses.fields(ppo.PPOConfig))
    p.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE", help=f"a PPOConfig field: {fields}")
    out = f"write {learner}.json and episodes.csv into DIR (new, empty, or one it wrote)"
    p.add_argument("--out", metavar="DIR", help=out)
    return p


def _value(field: dataclasses.Field, text: str):
    # Every PPOConfig field has a plain default, whose type parses the text.
    assert field.default is not dataclasses.MISSING, field.name
    kind = type(field.default)
    if kind is bool:
        if text.lower() not in ("true", "false"):
            raise ValueError(f"--set {field.name}: expected true or false, got {shown(text)}")
        return text.lower() == "true"
    try:
        return kind(text)
    except ValueError:
        raise ValueError(f"--set {field.name}: expected {kind.__name__}, got {shown(text)}") from None


def hyperparameters(tuned: dict, name: str, sets: list[str], total_steps: int | None) -> ppo.PPOConfig:
    """The config's entry of ``tuned`` over PPOConfig's defaults, with
    ``--set`` and ``--total-steps`` applied together; errors name the field
    and what is allowed."""
    fields = {f.name: f for f in dataclasses.fields(ppo.PPOConfig)}
    changes = dict(tuned.get(name, {}))
    for item in sets:
        key, sep, text = item.partition("=")
        if not sep or key not in fields:
            raise ValueError(f"--set {item!r}: expected FIELD=VALUE with FIELD one of {', '.join(fields)}")
        changes[key] = _value(fields[key], text)
    if total_steps is not None:
        changes["total_steps"] = total_steps
    return ppo.PPOConfig().replace(**changes)


def episodes_csv(runs, first_seed: int) -> str:
    """``episodes.csv``: one row per completed episode of each seed."""
    rows = ["seed,episode,success,length,env_steps"]
    for s, (success, length, env_steps) in enumerate(runs):
        rows += [
            f"{first_seed + s},{k},{bool(a)},{b},{c}" for k, (a, b, c) in enumerate(zip(success, length, env_steps))
        ]
    return "\n".join(rows) + "\n"


def train_seeds(train: Callable, cfg: ppo.PPOConfig, keys) -> tuple[dict, float, float]:
    """Every seed's ``train(key)`` in one compiled program: (its outputs as
    numpy, compile seconds, run seconds)."""
    vmapped = jax.jit(jax.vmap(train))
    t = time.perf_counter()
    compiled = vmapped.lower(keys).compile()
    t_compile = time.perf_counter() - t
    t = time.perf_counter()
    out = jax.tree.map(np.asarray, jax.block_until_ready(compiled(keys)))
    return out, t_compile, time.perf_counter() - t


def _print_score(score: dict, cfg: ppo.PPOConfig, definition: str, seeds: int, t_compile: float, t_run: float):
    print(f"  compile {t_compile:.1f} s, run {t_run:.1f} s ({seeds * cfg.steps_run / t_run:,.0f} env steps/s)")
    print(f"  converged ({definition}): {score['converged']:.0%} of {score['runs']} seeds")
    steps = [
        f"{score[k]:,.0f}" for k in ("env_steps_median", "env_steps_mean", "env_steps_ci_low", "env_steps_ci_high")
    ]
    print(f"  env steps to convergence: median {steps[0]}, mean {steps[1]} [{steps[2]}, {steps[3]}]")
    episodes = f"median {score['episodes_median']:,.0f} (of {score['episodes_mean']:,.0f} per seed"
    print(f"  episodes to convergence: {episodes}, {cfg.num_envs} envs in parallel)")
    final = f"{score['final_success_rate']:.0%} [{score['final_ci_low']:.0%}, {score['final_ci_high']:.0%}]"
    print(f"  final success (last 10 episodes): {final}")


def joint_agents(env_cfg: dict, name: str) -> MultiAgentReachEnv:
    """A validated config's arm with its joints as agents."""
    return MultiAgentReachEnv(*env_of(env_cfg, name))


def main_for(
    learner: str,
    title: str,
    tuned: dict,
    make_train: Callable,
    make_env: Callable = joint_agents,
    description: str | None = None,
) -> Callable:
    """The command's ``main(argv=None) -> exit status``.

    Args:
      learner: the module's name (``ippo``), naming the command and its JSON file.
      title: the learner's name in the printout (``IPPO``).
      tuned: hyperparameters by config name (the learner's ``tuned.TUNED``).
      make_train: ``(env, PPOConfig) -> train(key)``.
      make_env: ``(validated config with the continuous observation, name) -> env``.
      description: the command's ``--help`` line (default: the joints as agents).
    """
    out_files = ("episodes.csv", f"{learner}.json")
    description = description or (
        f"{title} on a config's arm, its joints as agents, many seeds at once, "
        "scored by the tabular runs' convergence metrics."
    )

    def run(args) -> int:
        try:
            name = name_of(args.config)
            cfg = hyperparameters(tuned, name, args.set, args.total_steps)
            env_cfg = config_of(args.config, observation={"kind": "continuous"})
            env = make_env(env_cfg, name)
            definition = env_cfg["metrics"]["definition"]
            # Held from before training to after the last write: no other writer meanwhile.
            owner = owned.hold(args.out, "--out", new=True) if args.out else None
            if owner is not None:
                try:
                    owner.check(out_files, "--out")
                except BaseException:
                    owner.release()
                    raise
        except (ValueError, PathError) as err:  # ConfigError and NotOwnedError are ValueErrors
            print(f"error: {err}", file=sys.stderr)
            return 2
        try:
            return train_and_write(args, name, cfg, env, definition, owner)
        except owned.NotOwnedError as err:
            print(f"error: {err}; nothing was written", file=sys.stderr)
            return 2
        except OSError as err:
            print(f"error: cannot write {err.filename or args.out}: {err.strerror or err}", file=sys.stderr)
            return 2
        finally:
            if owner is not None:
                owner.release()

    def train_and_write(args, name, cfg, env, definition, owner) -> int:
        keys = jax.numpy.stack([jax.random.key(s) for s in range(args.seed, args.seed + args.seeds)])
        print(
            f"{title} on {name}: {args.seeds} seeds x {cfg.steps_run:,} env steps "
            f"({cfg.num_envs} envs x {cfg.num_steps} steps x {cfg.num_updates} updates)"
        )
        print("  " + ", ".join(f"{f.name}={getattr(cfg, f.name)}" for f in dataclasses.fields(cfg)))
        out, t_compile, t_run = train_seeds(make_train(env, cfg), cfg, keys)
        runs = ppo.episodes(out, cfg)
        score = scoring.score(runs, definition)
        _print_score(score, cfg, definition, args.seeds, t_compile, t_run)
        if owner is not None:
            record = {
                "learner": learner,
                "config": args.config,
                "seeds": [args.seed, args.seed + args.seeds - 1],
                "hyperparameters": dataclasses.asdict(cfg),
                "score": score,
                "compile_s": t_compile,
                "run_s": t_run,
            }
            owner.check(out_files, "--out")  # a file put there during the run is the user's
            csv_path = owner.write_text("episodes.csv", episodes_csv(runs, args.seed))
            json_path = owner.write_text(f"{learner}.json", files.json_text(record))
            print(f"  wrote {json_path} and {csv_path}")
        return 0

    return command(lambda argv: parser(learner, description).parse_args(argv), run, "no results were written")
