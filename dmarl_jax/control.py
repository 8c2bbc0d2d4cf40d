"""``python -m dmarl_jax.control --config FILE --goals N [--save FILE.npz]``:
trains the config's restarts, keeps the one that did best in training
(:func:`dmarl_jax.engine.controller.select_restart`), and sends its greedy
policy to N fresh random goals; ``--load FILE.npz`` skips the training;
``--gif FILE.gif`` animates the arm over consecutive goals. Every learner
and architecture that training accepts works here.

Whatever would refuse the run is checked before any training: the memory
and time of the goals' rollouts (:func:`dmarl_jax.engine.controller.check_goals`)
and where the files go (:mod:`dmarl_jax.engine.paths`). ``--save`` and
``--gif`` write atomically and replace only a file the library wrote there,
as its folder's ledger records (:mod:`dmarl_jax.engine.owned`); their
folders' locks are held from before training to after the last write.
An animation carries :data:`GIF_MARK` (what wrote it; not what makes it
replaceable).
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

from dmarl_jax import config as C
from dmarl_jax.agents.base import TIE_BREAKS
from dmarl_jax.cli_common import OneLineParser, command, int_in
from dmarl_jax.engine import controller as ctl, files, owned
from dmarl_jax.engine.controller import Controller, ControllerFileError
from dmarl_jax.engine.paths import PathError
from dmarl_jax.engine.plan import PlanError
from dmarl_jax.train.greedy import Reach

#: The seeds of the test goals: jax.random.key keeps 32 bits of a seed, so
#: every larger (or negative) one would repeat one of these.
MAX_SEED = 2**32 - 1
#: Consecutive goals of an animation (the paper's figures show 4).
MAX_GIF_GOALS = 100
#: Frames of an animation (every frame is held in memory until the GIF is
#: written; 1,000 frames are a minute at 15 frames per second).
MAX_GIF_FRAMES = 1000
#: The comment every animation of this command carries (a GIF89a comment
#: extension right after the header and colour table).
GIF_MARK = b"written by python -m dmarl_jax.control"


def parse_args(argv):
    p = OneLineParser(
        prog="python -m dmarl_jax.control",
        description="Train (or load) per-joint Q tables and use their greedy policy as a "
        "controller: reach N fresh random goals and report success and steps.",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument(
        "--config", metavar="FILE|NAME", help="TOML config to train (one setting): a file, or a shipped config's name"
    )
    src.add_argument("--load", metavar="FILE.npz", help="a controller saved with --save")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a config value before training (repeatable)",
    )
    p.add_argument(
        "--goals",
        type=int_in(1),
        default=100,
        metavar="N",
        help="fresh random goals (default 100; at most what fits the memory budget)",
    )
    p.add_argument(
        "--seed",
        type=int_in(0, MAX_SEED),
        default=1,
        help=f"seed of the test goals, 0 to {MAX_SEED} (default 1; training uses the config's seed)",
    )
    p.add_argument(
        "--tie-break",
        choices=TIE_BREAKS,
        default="first",
        help="equal Q values: lowest action index (default) or random",
    )
    p.add_argument(
        "--save", metavar="FILE.npz", help="write the trained controller here (replaces only a file the library wrote)"
    )
    p.add_argument(
        "--gif",
        metavar="FILE.gif",
        help="animate the arm over consecutive goals (replaces only a file the library wrote)",
    )
    p.add_argument(
        "--gif-goals",
        type=int_in(1, MAX_GIF_GOALS),
        default=4,
        metavar="N",
        help=f"consecutive goals in the animation, 1 to {MAX_GIF_GOALS} (default 4)",
    )
    p.add_argument(
        "--gif-frames",
        type=int_in(1, MAX_GIF_FRAMES),
        default=120,
        metavar="N",
        help=f"frames of the animation, subsampled evenly from the steps, 1 to {MAX_GIF_FRAMES} (default 120)",
    )
    args = p.parse_args(argv)
    if args.load and args.set:
        p.error("--set applies to training; it cannot change a loaded controller")
    if args.load and args.save:
        p.error("--save writes a trained controller: it takes --config, not --load")
    if args.save and args.gif and os.path.realpath(args.save) == os.path.realpath(args.gif):
        p.error(f"--save and --gif name the same file {args.save}")
    return args


def _config_from_args(args) -> dict:
    return C.apply_sets(C.load(args.config), C.parse_sets(args.set))


def _stats_line(label: str, r: Reach) -> str:
    ok = r.success
    mean_ok = f"{r.steps[ok].mean():.1f}" if ok.any() else "-"
    med_ok = f"{np.median(r.steps[ok]):.0f}" if ok.any() else "-"
    return (
        f"{label:<36} success {ok.mean():6.1%} ({int(ok.sum())}/{ok.size})   "
        f"steps when reached: mean {mean_ok}, median {med_ok}   "
        f"final distance: median {np.median(r.final_distance):.2f}"
    )


# -- the animation's mark ------------------------------------------------------------


def _gif_body(data: bytes) -> int | None:
    """Where a GIF's first block after the header, the logical screen
    descriptor and the global colour table starts (None: not a GIF)."""
    if len(data) < 13 or data[:6] not in (b"GIF87a", b"GIF89a"):
        return None
    packed = data[10]
    start = 13 + (3 * 2 ** ((packed & 7) + 1) if packed & 0x80 else 0)
    return start if start <= len(data) else None


def _mark_block() -> bytes:
    return b"\x21\xfe" + bytes([len(GIF_MARK)]) + GIF_MARK + b"\x00"


def mark_gif(data: bytes) -> bytes:
    """The GIF ``data`` with :data:`GIF_MARK` as a comment extension where
    :func:`is_marked_gif` looks for it (a GIF87a becomes GIF89a, the version
    that has comments); image data and frames are unchanged.

    Raises:
      ValueError: ``data`` is not a GIF.
    """
    start = _gif_body(data)
    if start is None:
        raise ValueError("mark_gif: not a GIF")
    return b"GIF89a" + data[6:start] + _mark_block() + data[start:]


def is_marked_gif(data: bytes) -> bool:
    """True when ``data`` begins like a GIF :func:`mark_gif` marked (the
    first bytes of a file are enough)."""
    start = _gif_body(data)
    return start is not None and data[start : start + len(_mark_block())] == _mark_block()


def check_targets(args) -> None:
    """Refuses, before any work, a --save or --gif that cannot be written or
    that names a file the library did not write there
    (:func:`dmarl_jax.engine.owned.check_file`).

    Raises:
      PathError, owned.NotOwnedError: one line naming the flag, the path and why.
    """
    if args.save:
        owned.check_file(args.save, "--save")
    if args.gif:
        owned.check_file(args.gif, "--gif")


def write_gif(path, draw) -> Path:
    """Writes the animation ``draw(tmp)`` draws, marked with
    :data:`GIF_MARK`, to ``path`` atomically: drawn into a temporary file
    of the same folder (removed afterwards, also on failure), marked, then
    renamed over ``path``.

    Raises:
      owned.NotOwnedError: ``path`` has become a file the library did not write.
      OSError: it cannot be written.
    """
    path = Path(path)
    owned.check_file(path, "--gif")
    fd, tmp = tempfile.mkstemp(prefix=f"{files.TEMP_PREFIX}animation.", suffix=".gif", dir=path.parent)
    os.close(fd)
    try:
        draw(tmp)
        owned.write_file(path, mark_gif(Path(tmp).read_bytes()))
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


# -- the command -----------------------------------------------------------------------


def _run(args) -> int:
    held: list[owned.Owner] = []
    try:
        check_targets(args)
        # Held from before training to after the last write: no other writer of those folders meanwhile.
        for target, flag in ((args.save, "--save"), (args.gif, "--gif")):
            if target:
                held.append(owned.hold(Path(target).parent, flag))
        return _control(args)
    except (PathError, owned.NotOwnedError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    finally:
        for owner in held:
            owner.release()


def _control(args) -> int:
    try:
        check_targets(args)
        if args.load:
            ctrl = Controller.load(args.load)
            cfg, restarts = ctrl.cfg, 1
        else:
            cfg = ctl.one_setting(_config_from_args(args))
            restarts = cfg["experiment"]["restarts"]
        # Before any work: the test goals from home, in a row and, after
        # training, over every restart's tables; the animation's recorded goals.
        tspec = C.train_spec(cfg)
        ctl.check_goals(
            tspec, args.goals, tables=max(1, restarts), episodes_per_goal=2 + (2 * restarts if restarts > 1 else 0)
        )
        if args.gif:
            ctl.check_goals(tspec, args.gif_goals, flag="--gif-goals", record=True)
        if args.load:
            print(
                f"loaded {args.load}: {ctrl.cfg['experiment']['name']} ({ctrl.cfg['robot']['name']}), "
                f"restart {ctrl.info.get('restart', '?')}"
            )
        else:
            t0 = time.perf_counter()
            ctrl, res = ctl.train(cfg)
            i = ctrl.info
            print(
                f"trained {cfg['experiment']['name']} ({cfg['robot']['name']}): {i['restarts']} restarts x "
                f"{i['episodes']} episodes in {time.perf_counter() - t0:.1f} s; kept restart {i['restart']} "
                f"(success {i['train_final_success']:.0%} over its last 10 training episodes)"
            )
            if args.save:
                print(f"saved {ctrl.save(args.save)}")
    except (C.ConfigError, ControllerFileError, PathError, PlanError, ValueError) as err:  # NotOwnedError too
        print(f"error: {err}", file=sys.stderr)
        return 2
    except OSError as err:
        print(
            f"error: {err.filename2 or err.filename or args.load or args.save}: {err.strerror or err}", file=sys.stderr
        )
        return 2

    spec, params = ctrl.spec.env, ctrl.params
    key = jax.random.key(args.seed)
    k_goals, k_ties, k_gif = jax.random.split(key, 3)
    goals = ctl.sample_goals(ctrl.cfg, k_goals, args.goals)
    t0 = time.perf_counter()
    home = ctrl.evaluate(goals, tie_break=args.tie_break, key=k_ties)
    chain = ctrl.follow(goals, tie_break=args.tie_break, key=k_ties, record=False)
    seconds = time.perf_counter() - t0
    print(
        f"greedy policy (ties: {args.tie_break}), {args.goals} fresh goals (seed {args.seed}), "
        f"step limit {spec.max_steps}, tolerance {float(params.tolerance):g}"
        + (f" and {float(params.angle_tolerance):g} rad:" if spec.goal_mode == "pose" else ":")
    )
    print(_stats_line("each goal from the home pose", home))
    print(_stats_line("goals in a row (from the last pose)", chain))
    print(f"({seconds:.2f} s, compile included)")
    if not args.load and res.arrays["q_tables"].shape[1] > 1:
        # The kept restart was picked on training data; all restarts on the same test goals
        # show how typical it is.
        tables = res.arrays["q_tables"][0]
        parts = []
        for label, chained in (("from home", False), ("in a row", True)):
            rate = ctl.evaluate_tables(ctrl.cfg, tables, goals, chained, args.tie_break, k_ties).success.mean(axis=1)
            parts.append(
                f"{label}: mean {rate.mean():.1%}, median {np.median(rate):.1%}, "
                f"min {rate.min():.1%}, max {rate.max():.1%}"
            )
        print(f"success of all {tables.shape[0]} restarts' greedy policies on these goals: " + "; ".join(parts))
    if args.gif:
        from dmarl_jax.report import animation  # noqa: PLC0415 (matplotlib only when animating)

        gif_goals = ctl.sample_goals(ctrl.cfg, k_gif, args.gif_goals)
        run = ctrl.follow(gif_goals, tie_break=args.tie_break, key=k_ties, record=True)

        def draw(tmp):
            animation.animate_arm(
                params.robot,
                run.path,
                gif_goals,
                tmp,
                tolerance=float(params.tolerance),
                max_frames=args.gif_frames,
                title=f"{ctrl.cfg['experiment']['name']}: greedy controller",
            )

        try:
            out = write_gif(args.gif, draw)
        except owned.NotOwnedError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        except OSError as err:
            print(f"error: --gif {err.filename or args.gif}: cannot write it: {err.strerror or err}", file=sys.stderr)
            return 2
        print(f"animation written to {out} ({int(run.success.sum())}/{args.gif_goals} goals reached)")
    return 0


main = command(parse_args, _run, "no file was left half-written")


if __name__ == "__main__":
    sys.exit(main())
