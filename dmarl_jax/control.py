"""``python -m dmarl_jax.control --config FILE --goals N [--save FILE.npz]``:
trains the config's restarts, keeps the one that did best in training
(:func:`dmarl_jax.engine.controller.select_restart`), and sends its greedy
policy to N fresh random goals; ``--load FILE.npz`` skips the training;
``--gif FILE.gif`` animates the arm over consecutive goals. Every learner
and architecture that training accepts works here.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import jax

from dmarl_jax import config as C
from dmarl_jax.agents.base import TIE_BREAKS
from dmarl_jax.engine import controller as ctl
from dmarl_jax.engine.controller import Controller, ControllerFileError
from dmarl_jax.train.greedy import Reach


def parse_args(argv):
    p = argparse.ArgumentParser(
        prog="python -m dmarl_jax.control",
        description="Train (or load) per-joint Q tables and use their greedy policy as a "
                    "controller: reach N fresh random goals and report success and steps.")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--config", metavar="FILE", help="TOML config to train (one setting)")
    src.add_argument("--load", metavar="FILE.npz", help="a controller saved with --save")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config value before training (repeatable)")
    p.add_argument("--goals", type=int, default=100, metavar="N", help="fresh random goals (default 100)")
    p.add_argument("--seed", type=int, default=1,
                   help="seed of the test goals (default 1; training uses the config's seed)")
    p.add_argument("--tie-break", choices=TIE_BREAKS, default="first",
                   help="equal Q values: lowest action index (default) or random")
    p.add_argument("--save", metavar="FILE.npz", help="write the trained controller here")
    p.add_argument("--gif", metavar="FILE.gif", help="animate the arm over consecutive goals")
    p.add_argument("--gif-goals", type=int, default=4, metavar="N",
                   help="consecutive goals in the animation (default 4)")
    p.add_argument("--gif-frames", type=int, default=120, metavar="N",
                   help="frames of the animation, subsampled evenly from the steps (default 120)")
    return p.parse_args(argv)


def _config_from_args(args) -> dict:
    return C.apply_sets(C.load(args.config), C.parse_sets(args.set))


def _stats_line(label: str, r: Reach) -> str:
    ok = r.success
    mean_ok = f"{r.steps[ok].mean():.1f}" if ok.any() else "-"
    med_ok = f"{np.median(r.steps[ok]):.0f}" if ok.any() else "-"
    return (f"{label:<36} success {ok.mean():6.1%} ({int(ok.sum())}/{ok.size})   "
            f"steps when reached: mean {mean_ok}, median {med_ok}   "
            f"final distance: median {np.median(r.final_distance):.2f}")


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    if min(args.goals, args.gif_goals, args.gif_frames) < 1:
        print("error: --goals, --gif-goals and --gif-frames must be >= 1", file=sys.stderr)
        return 2
    try:
        if args.load:
            if args.set:
                raise C.ConfigError("--set applies to training; it cannot change a loaded controller")
            ctrl = Controller.load(args.load)
            print(f"loaded {args.load}: {ctrl.cfg['experiment']['name']} ({ctrl.cfg['robot']['name']}), "
                  f"restart {ctrl.info.get('restart', '?')}")
        else:
            cfg = _config_from_args(args)
            t0 = time.perf_counter()
            ctrl, res = ctl.train(cfg)
            i = ctrl.info
            print(f"trained {cfg['experiment']['name']} ({cfg['robot']['name']}): {i['restarts']} restarts x "
                  f"{i['episodes']} episodes in {time.perf_counter() - t0:.1f} s; kept restart {i['restart']} "
                  f"(success {i['train_final_success']:.0%} over its last 10 training episodes)")
            if args.save:
                print(f"saved {ctrl.save(args.save)}")
    except (C.ConfigError, ControllerFileError, ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2

    spec, params = ctrl.spec.env, ctrl.params
    key = jax.random.key(args.seed)
    k_goals, k_ties, k_gif = jax.random.split(key, 3)
    goals = ctl.sample_goals(ctrl.cfg, k_goals, args.goals)
    t0 = time.perf_counter()
    home = ctrl.evaluate(goals, tie_break=args.tie_break, key=k_ties)
    chain = ctrl.follow(goals, tie_break=args.tie_break, key=k_ties, record=False)
    seconds = time.perf_counter() - t0
    print(f"greedy policy (ties: {args.tie_break}), {args.goals} fresh goals (seed {args.seed}), "
          f"step limit {spec.max_steps}, tolerance {float(params.tolerance):g}:")
    print(_stats_line("each goal from the home pose", home))
    print(_stats_line("goals in a row (from the last pose)", chain))
    print(f"({seconds:.2f} s, compile included)")
    if not args.load and res.arrays["q_tables"].shape[1] > 1:
        # The kept restart was picked on training data; all restarts on the same test goals
        # show how typical it is.
        tables = res.arrays["q_tables"][0]
        parts = []
        for label, chained in (("from home", False), ("in a row", True)):
            rate = ctl.evaluate_tables(ctrl.cfg, tables, goals, chained, args.tie_break,
                                       k_ties).success.mean(axis=1)
            parts.append(f"{label}: mean {rate.mean():.1%}, median {np.median(rate):.1%}, "
                         f"min {rate.min():.1%}, max {rate.max():.1%}")
        print(f"success of all {tables.shape[0]} restarts' greedy policies on these goals: " + "; ".join(parts))
    if args.gif:
        from dmarl_jax.report import figures  # noqa: PLC0415 (matplotlib only when animating)

        gif_goals = ctl.sample_goals(ctrl.cfg, k_gif, args.gif_goals)
        run = ctrl.follow(gif_goals, tie_break=args.tie_break, key=k_ties, record=True)
        out = figures.animate_arm(params.robot, run.path, gif_goals, args.gif,
                                tolerance=float(params.tolerance), max_frames=args.gif_frames,
                                title=f"{ctrl.cfg['experiment']['name']}: greedy controller")
        print(f"animation written to {out} ({int(run.success.sum())}/{args.gif_goals} goals reached)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
