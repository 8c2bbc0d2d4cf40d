"""The learned controller: greedy per-joint policies from trained Q tables,
saved and loaded as npz, and ``python -m dmarl_jax.control``.

Once trained, "such a model can be used for real time control of the robot"
(paper, Sec. 4.3): every agent looks up its own table at its own state and
moves its joint by the best increment; nothing learns any more.

``python -m dmarl_jax.control --config FILE --goals N [--save FILE.npz]``
trains the config's restarts, keeps the one that did best in training, and
sends it to N fresh random goals; ``--load FILE.npz`` skips the training;
``--gif FILE.gif`` animates the arm over consecutive goals.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
import tomllib
from pathlib import Path
from typing import NamedTuple

import numpy as np
import jax
import jax.numpy as jnp

from dmarl_jax import agents, config as C, runner
from dmarl_jax.env import EnvParams, EnvSpec, EnvState, ReachEnv, distance

TIE_BREAKS = ("first", "random")
FORMAT = "dmarl_jax.controller/1"


# -- the policy -------------------------------------------------------------------

def greedy_actions(q_tables: jnp.ndarray, obs: jnp.ndarray, tie_break: str = "first",
                   words: jnp.ndarray | None = None) -> jnp.ndarray:
    """[J] greedy action of every agent: argmax_a Q_j(s_j, a).

    Args:
      q_tables: [J, S, A] one table per joint.
      obs: [J] int32 state of each agent.
      tie_break: ``first``, the lowest action index among equal maxima
        (deterministic, MATLAB's ``max``; in a state the agent never visited,
        every entry is ``q_init`` and it takes action 0, the most negative
        increment), or ``random``, uniform among them as during training
        (:func:`dmarl_jax.agents.epsilon_greedy` with epsilon 0), which needs
        ``words``.
      words: [J] uint32 random words, for ``random`` only.

    Returns:
      [J] int32 actions.
    """
    rows = q_tables[jnp.arange(q_tables.shape[0]), obs]  # [J, A]
    if tie_break == "first":
        return jnp.argmax(rows, axis=-1).astype(jnp.int32)
    if tie_break == "random":
        if words is None:
            raise ValueError("tie_break='random' needs random words")
        return jax.vmap(agents.epsilon_greedy, in_axes=(0, None, 0))(rows, jnp.float32(0.0), words)
    raise ValueError(f"tie_break must be one of {TIE_BREAKS}, got {tie_break!r}")


class Reach(NamedTuple):
    """The outcome of one reaching attempt (leading axes when batched).

    steps: int32 steps taken; success: goal reached within the step limit;
    final_distance: distance to the goal at the end; q_final: [J] final
    pose; path: [max_steps + 1, J] joint path, NaN after the end (empty
    unless recorded).
    """

    steps: jnp.ndarray
    success: jnp.ndarray
    final_distance: jnp.ndarray
    q_final: jnp.ndarray
    path: jnp.ndarray


def make_reach(spec: EnvSpec, tie_break: str = "first", record: bool = False):
    """Returns ``reach(q_tables, params, goal [3], q0 [J], key) -> Reach``.

    One greedy episode as a ``lax.while_loop`` that stops at the goal or at
    the step limit; vmap it over goals (or over controllers). ``key`` feeds
    the ``random`` tie-break only.
    """
    if tie_break not in TIE_BREAKS:
        raise ValueError(f"tie_break must be one of {TIE_BREAKS}, got {tie_break!r}")
    env = ReachEnv(spec)
    J, L = spec.n_joints, spec.max_steps

    def reach(q_tables, params: EnvParams, goal, q0, key) -> Reach:
        state = EnvState(q=q0, goal=goal, t=jnp.zeros((), jnp.int32))
        pos = env.position(state, params)
        dist = distance(goal, pos)
        path = jnp.full((L + 1 if record else 0, J), jnp.nan, jnp.float32)
        if record:
            path = path.at[0].set(q0)

        def cond(c):
            st, _, done, _ = c
            return ~done & (st.t < L)

        def body(c):
            st, _, _, path = c
            obs = env.observe(st, params)
            words = jax.random.bits(jax.random.fold_in(key, st.t), (J,), jnp.uint32)
            act = greedy_actions(q_tables, obs, tie_break, words)
            st, _, _, reached, _, d = env.transition(st, act, params)
            if record:
                path = path.at[st.t].set(st.q)
            return st, d, reached, path

        # A goal already within the tolerance at the start needs no step.
        st, dist, success, path = jax.lax.while_loop(
            cond, body, (state, dist, dist <= params.tolerance, path))
        return Reach(steps=st.t, success=success, final_distance=dist, q_final=st.q, path=path)

    return reach


def sample_goals(spec: EnvSpec, params: EnvParams, key, n: int) -> jnp.ndarray:
    """[n, 3] goals from the task's own goal distribution."""
    u = jax.random.uniform(key, (n, spec.n_goal_uniforms), jnp.float32)
    return jax.vmap(ReachEnv(spec).sample_goal, in_axes=(0, None))(u, params)


# -- a trained controller ----------------------------------------------------------

@dataclasses.dataclass
class Controller:
    """Trained Q tables and the config that defines their task.

    Attributes:
      cfg: the validated config (one setting).
      q_tables: [J, S, A] float32.
      info: how it was obtained (restart index, training statistics).
    """

    cfg: dict
    q_tables: np.ndarray
    info: dict = dataclasses.field(default_factory=dict)

    @property
    def spec(self) -> EnvSpec:
        return C.train_spec(self.cfg).env

    @property
    def params(self) -> EnvParams:
        return C.params(self.cfg).env

    def save(self, path) -> Path:
        """Writes an npz: the tables, the config as TOML text and ``info``
        (numbers and strings only, so loading needs no pickle)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        info = {f"info.{k}": np.asarray(v) for k, v in self.info.items()}
        with open(path, "wb") as f:
            np.savez_compressed(f, format=np.asarray(FORMAT), config=np.asarray(C.dumps(self.cfg)),
                                q_tables=np.asarray(self.q_tables, np.float32), **info)
        return path

    @classmethod
    def load(cls, path) -> "Controller":
        """Reads what :meth:`save` wrote; the config is validated again."""
        with np.load(path, allow_pickle=False) as z:
            if "format" not in z.files or str(z["format"]) != FORMAT:
                raise ValueError(f"{path}: not a dmarl_jax controller file (expected format {FORMAT})")
            cfg = C.validate(tomllib.loads(str(z["config"])), f"{path}:config")
            q = np.asarray(z["q_tables"], np.float32)
            info = {k[5:]: z[k].item() for k in z.files if k.startswith("info.")}
        spec = C.train_spec(cfg).env
        want = (spec.n_joints, spec.n_states, spec.n_actions)
        if q.shape != want:
            raise ValueError(f"{path}: q_tables has shape {q.shape}, the config needs {want}")
        return cls(cfg=cfg, q_tables=q, info=info)


def select_restart(success: np.ndarray, steps: np.ndarray, last: int = 10) -> int:
    """The restart that did best at the end of training: the highest success
    rate over the last ``last`` episodes, then the fewest mean steps there,
    then the lowest index. Chosen from training data only, so the goals it
    is tested on afterwards say something fresh.

    Args:
      success, steps: [R, K].
    """
    s = np.asarray(success, bool)[:, -last:]
    st = np.asarray(steps, np.float64)[:, -last:]
    rate = s.mean(axis=1)
    mean_steps = st.mean(axis=1)
    order = np.lexsort((np.arange(len(rate)), mean_steps, -rate))
    return int(order[0])


def train(cfg: dict) -> tuple[Controller, runner.ExperimentResult]:
    """Trains the config's restarts (one batched program) and returns the
    controller of :func:`select_restart`, with the whole experiment.

    Raises:
      ValueError: the config has a [sweep] with more than one setting.
    """
    overrides, configs = runner.setting_configs(cfg)
    if len(configs) != 1:
        raise ValueError(f"a controller needs one setting; this config's sweep has {len(configs)} "
                         "(remove [sweep] or fix its values with --set)")
    one = configs[0]
    one = {k: v for k, v in one.items() if k != "sweep"}
    res = runner.run_experiment(one, trace_episodes=(), return_q=True)
    succ, steps = res.arrays["success"][0], res.arrays["steps"][0]
    r = select_restart(succ, steps)
    info = {"restart": r, "restarts": int(succ.shape[0]), "episodes": int(succ.shape[1]),
            "train_final_success": float(succ[r, -10:].mean()),
            "train_seconds": res.compile_s + res.run_s}
    return Controller(cfg=one, q_tables=res.arrays["q_tables"][0, r], info=info), res


def evaluate(controller: Controller, goals, q_start=None, tie_break: str = "first",
             key=None, record: bool = False) -> Reach:
    """Sends the controller to every goal independently (vmapped).

    Args:
      controller: trained tables and task.
      goals: [N, 3].
      q_start: [N, J] start poses; default the robot's home pose (as
        training with ``env.start = "home"``).
      tie_break: see :func:`greedy_actions`.
      key: for the ``random`` tie-break.
      record: also return the joint paths.

    Returns:
      :class:`Reach` with leading axis N, as numpy arrays.
    """
    spec, params = controller.spec, controller.params
    goals = jnp.asarray(goals, jnp.float32)
    n = goals.shape[0]
    if q_start is None:
        q_start = jnp.broadcast_to(params.robot.home, (n, spec.n_joints))
    keys = jax.random.split(jax.random.key(0) if key is None else key, n)
    fn = _jitted_reach(spec, tie_break, record, batched=True)
    out = fn(jnp.asarray(controller.q_tables), params, goals, jnp.asarray(q_start, jnp.float32), keys)
    return Reach(*(np.asarray(x) for x in out))


def follow(controller: Controller, goals, q0=None, tie_break: str = "first", key=None,
           record: bool = True) -> Reach:
    """Sends the controller to the goals one after another, each episode
    starting where the last one ended: the arm as a real-time controller
    (and the paper's Figs. 8 and 10, four consecutive goals).

    Returns:
      :class:`Reach` with leading axis N (one entry per goal), numpy arrays.
    """
    spec, params = controller.spec, controller.params
    goals = jnp.asarray(goals, jnp.float32)
    q0 = params.robot.home if q0 is None else jnp.asarray(q0, jnp.float32)
    keys = jax.random.split(jax.random.key(0) if key is None else key, goals.shape[0])
    fn = _jitted_reach(spec, tie_break, record, batched=False)
    out = fn(jnp.asarray(controller.q_tables), params, goals, q0, keys)
    return Reach(*(np.asarray(x) for x in out))


def evaluate_tables(cfg: dict, q_tables, goals, chained: bool = False, tie_break: str = "first",
                    key=None) -> Reach:
    """Every restart's greedy policy on the same goals, in one vmapped call:
    how good the controllers of a training run are, not only the one kept.

    Args:
      cfg: the config the tables were trained with (one setting).
      q_tables: [R, J, S, A].
      goals: [N, 3].
      chained: each goal from where the last ended (:func:`follow`) instead
        of from home (:func:`evaluate`).

    Returns:
      :class:`Reach` with leading axes [R, N] (no paths), numpy arrays.
    """
    spec, params = C.train_spec(cfg).env, C.params(cfg).env
    goals = jnp.asarray(goals, jnp.float32)
    n = goals.shape[0]
    keys = jax.random.split(jax.random.key(0) if key is None else key, n)
    home = params.robot.home
    q0 = home if chained else jnp.broadcast_to(home, (n, spec.n_joints))
    fn = _jitted_reach(spec, tie_break, False, batched=not chained, over_tables=True)
    out = fn(jnp.asarray(q_tables, jnp.float32), params, goals, q0, keys)
    return Reach(*(np.asarray(x) for x in out))


_JITTED: dict = {}


def _jitted_reach(spec: EnvSpec, tie_break: str, record: bool, batched: bool, over_tables: bool = False):
    """The jitted episode function: vmapped over goals (``batched``) or a
    ``lax.scan`` through them (each from the last one's final pose), and
    optionally vmapped over a leading axis of Q tables; one per signature."""
    cache_key = (spec, tie_break, record, batched, over_tables)
    if cache_key not in _JITTED:
        reach = make_reach(spec, tie_break, record)
        if batched:
            fn = jax.vmap(reach, in_axes=(None, None, 0, 0, 0))
        else:
            def fn(q_tables, params, goals, q0, keys):
                def one(q, xs):
                    goal, key = xs
                    out = reach(q_tables, params, goal, q, key)
                    return out.q_final, out
                return jax.lax.scan(one, q0, (goals, keys))[1]
        if over_tables:
            fn = jax.vmap(fn, in_axes=(0, None, None, None, None))
        _JITTED[cache_key] = jax.jit(fn)
    return _JITTED[cache_key]


# -- the CLI -----------------------------------------------------------------------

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
    cfg = C.load(args.config)
    for item in args.set:
        if "=" not in item:
            raise C.ConfigError(f"--set {item!r}: expected KEY=VALUE, e.g. experiment.restarts=5")
        k, v = item.split("=", 1)
        cfg = C.set_value(cfg, k.strip(), C.parse_value(v.strip()), source=f"--set {k.strip()}")
    return cfg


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
            ctrl, res = train(cfg)
            i = ctrl.info
            print(f"trained {cfg['experiment']['name']} ({cfg['robot']['name']}): {i['restarts']} restarts x "
                  f"{i['episodes']} episodes in {time.perf_counter() - t0:.1f} s; kept restart {i['restart']} "
                  f"(success {i['train_final_success']:.0%} over its last 10 training episodes)")
            if args.save:
                print(f"saved {ctrl.save(args.save)}")
    except (C.ConfigError, ValueError, OSError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2

    spec, params = ctrl.spec, ctrl.params
    key = jax.random.key(args.seed)
    k_goals, k_ties, k_gif = jax.random.split(key, 3)
    goals = sample_goals(spec, params, k_goals, args.goals)
    t0 = time.perf_counter()
    home = evaluate(ctrl, goals, tie_break=args.tie_break, key=k_ties)
    chain = follow(ctrl, goals, tie_break=args.tie_break, key=k_ties, record=False)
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
            rate = evaluate_tables(ctrl.cfg, tables, goals, chained, args.tie_break, k_ties).success.mean(axis=1)
            parts.append(f"{label}: mean {rate.mean():.1%}, median {np.median(rate):.1%}, "
                         f"min {rate.min():.1%}, max {rate.max():.1%}")
        print(f"success of all {tables.shape[0]} restarts' greedy policies on these goals: " + "; ".join(parts))
    if args.gif:
        from dmarl_jax import plots  # noqa: PLC0415 (matplotlib only when animating)

        gif_goals = sample_goals(spec, params, k_gif, args.gif_goals)
        run = follow(ctrl, gif_goals, tie_break=args.tie_break, key=k_ties, record=True)
        out = plots.animate_arm(params.robot, run.path, gif_goals, args.gif,
                                tolerance=float(params.tolerance), max_frames=args.gif_frames,
                                title=f"{ctrl.cfg['experiment']['name']}: greedy controller")
        print(f"animation written to {out} ({int(run.success.sum())}/{args.gif_goals} goals reached)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
