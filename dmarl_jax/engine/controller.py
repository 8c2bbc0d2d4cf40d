"""A trained controller: the Q tables of one restart and the config that
defines their task, trained through the engine, saved and loaded as npz,
and sent to goals with the greedy rollouts of :mod:`dmarl_jax.train.greedy`.

Works for every learner and architecture that training accepts: the tables
are read through the config's architecture value.
"""

from __future__ import annotations

import dataclasses
import io
import tomllib
import zipfile
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from dmarl_jax import config as C
from dmarl_jax.engine import owned, sharding
from dmarl_jax.engine.budget import (
    CARRY_COPIES,
    DEFAULT_MAX_HOURS,
    NOMINAL_RUN_STEPS_PER_S,
    PlanError,
    default_device_budget,
    gib,
)
from dmarl_jax.engine.execute import ExperimentResult, run_experiment
from dmarl_jax.engine.settings import setting_configs
from dmarl_jax.train import greedy
from dmarl_jax.train.greedy import Reach
from dmarl_jax.train.spec import TrainSpec

FORMAT = "dmarl_jax.controller/1"


class ControllerFileError(ValueError):
    """A file is not a controller saved by :meth:`Controller.save` (one line)."""


@dataclasses.dataclass
class Controller:
    """Trained Q tables and the config that defines their task.

    Attributes:
      cfg: the validated config (one setting).
      q_tables: [N, S, A] float32, the shape of the config's architecture.
      info: how it was obtained (restart index, training statistics).
    """

    cfg: dict
    q_tables: np.ndarray
    info: dict = dataclasses.field(default_factory=dict)

    @property
    def spec(self) -> TrainSpec:
        return C.train_spec(self.cfg)

    @property
    def params(self):
        """The task's traced :class:`dmarl_jax.core.env.EnvParams`."""
        return C.params(self.cfg).env

    def save(self, path) -> Path:
        """Writes an npz: the tables, the config as TOML text and ``info``
        (numbers and strings only, so loading needs no pickle). The file is
        written atomically (a temporary file in the same folder, renamed
        over the target; removed if anything fails), and an existing file
        is replaced only if the library wrote it there
        (:func:`dmarl_jax.engine.owned.write_file`).

        Raises:
          ControllerFileError: ``path`` holds a file the library did not write.
          OSError: it cannot be written (the old file, if any, is left as it was).
        """
        path = Path(path)
        info = {f"info.{k}": np.asarray(v) for k, v in self.info.items()}
        buf = io.BytesIO()
        # numpy's stub gives savez_compressed a keyword allow_pickle: bool beside **kwds, and mypy matches
        # an unpacked dict of arrays against it too (no "info." key can be allow_pickle).
        np.savez_compressed(
            buf,
            format=np.asarray(FORMAT),
            config=np.asarray(C.dumps(self.cfg)),
            q_tables=np.asarray(self.q_tables, np.float32),
            **info,  # type: ignore[arg-type]
        )
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            return owned.write_file(path, buf.getvalue())
        except owned.NotOwnedError as err:
            raise ControllerFileError(str(err)) from None

    @classmethod
    def load(cls, path) -> Controller:
        """Reads what :meth:`save` wrote; the config is validated again.

        Raises:
          ControllerFileError: the file is not a controller file, or its
            tables have the wrong shape or non-finite entries.
          OSError: it cannot be read.
        """
        what = (
            f"{path} is not a dmarl_jax controller file (one is written by "
            f"python -m dmarl_jax.control --config FILE --save FILE.npz, or Controller.save)"
        )
        try:
            # Our own file object: np.load leaks the one it opens when the
            # file is not a zip.
            with open(path, "rb") as f:
                z = np.load(f, allow_pickle=False)
                if not isinstance(z, np.lib.npyio.NpzFile):
                    raise ControllerFileError(f"{what}: it is a single array, not an npz")
                with z:
                    if "format" not in z.files or str(z["format"]) != FORMAT:
                        raise ControllerFileError(f"{what}: it has no {FORMAT!r} format entry")
                    text = str(z["config"])
                    q = np.asarray(z["q_tables"], np.float32)
                    info = {k[5:]: z[k].item() for k in z.files if k.startswith("info.")}
        except ControllerFileError:
            raise
        except (ValueError, EOFError, KeyError, zipfile.BadZipFile) as err:
            raise ControllerFileError(f"{what} ({type(err).__name__})") from None
        cfg = C.validate(tomllib.loads(text), f"{path}:config")
        want = C.train_spec(cfg).table_shape
        if q.shape != want:
            raise ControllerFileError(f"{path}: q_tables has shape {q.shape}, the config needs {want}")
        bad = int(q.size - np.count_nonzero(np.isfinite(q)))
        if bad:
            raise ControllerFileError(
                f"{path}: q_tables has {bad} non-finite entries (NaN or inf) of {q.size}; "
                f"a controller's tables must be finite"
            )
        return cls(cfg=cfg, q_tables=q, info=info)

    def evaluate(self, goals, q_start=None, tie_break: str = "first", key=None, record: bool = False) -> Reach:
        """Sends the controller to every goal independently (vmapped), each
        from ``q_start`` [N, J] (default: the home pose, as training with
        ``env.start = "home"``). Returns :class:`Reach` [N], numpy arrays."""
        goals = jnp.asarray(goals, jnp.float32)
        n = goals.shape[0]
        if q_start is None:
            q_start = jnp.broadcast_to(self.params.robot.home, (n, self.spec.env.n_joints))
        fn = greedy.rollouts(self.spec, tie_break, record, chained=False)
        out = fn(jnp.asarray(self.q_tables), self.params, goals, jnp.asarray(q_start, jnp.float32), _keys(key, n))
        return Reach(*(np.asarray(x) for x in out))

    def follow(self, goals, q0=None, tie_break: str = "first", key=None, record: bool = True) -> Reach:
        """Sends the controller to the goals one after another, each episode
        starting where the last one ended: the arm as a real-time controller
        (and the paper's Figs. 8 and 10, four consecutive goals). Returns
        :class:`Reach` [N], numpy arrays."""
        goals = jnp.asarray(goals, jnp.float32)
        q0 = self.params.robot.home if q0 is None else jnp.asarray(q0, jnp.float32)
        fn = greedy.rollouts(self.spec, tie_break, record, chained=True)
        out = fn(jnp.asarray(self.q_tables), self.params, goals, q0, _keys(key, goals.shape[0]))
        return Reach(*(np.asarray(x) for x in out))


def is_controller_file(path) -> bool:
    """True when ``path`` is an npz with this library's controller format
    entry (:meth:`Controller.save` wrote it); reads that entry only."""
    try:
        with open(path, "rb") as f:
            z = np.load(f, allow_pickle=False)
            if not isinstance(z, np.lib.npyio.NpzFile):
                return False
            with z:
                return "format" in z.files and str(z["format"]) == FORMAT
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile):
        return False


def _keys(key, n):
    return jax.random.split(jax.random.key(0) if key is None else key, n)


def evaluate_tables(
    cfg: dict, q_tables, goals, chained: bool = False, tie_break: str = "first", key=None, record: bool = False
) -> Reach:
    """Every restart's greedy policy on the same goals, in one vmapped call:
    how good the controllers of a training run are, not only the one kept.

    Args:
      cfg: the config the tables were trained with (one setting).
      q_tables: [R, N, S, A].
      goals: [G, goal_size] (3, or 12 for pose goals).
      chained: each goal from where the last ended instead of from home.
      record: also return the joint paths [R, G, max_steps + 1, J].

    Returns:
      :class:`Reach` with leading axes [R, G], numpy arrays.
    """
    spec, params = C.train_spec(cfg), C.params(cfg).env
    goals = jnp.asarray(goals, jnp.float32)
    n = goals.shape[0]
    home = params.robot.home
    q0 = home if chained else jnp.broadcast_to(home, (n, spec.env.n_joints))
    fn = greedy.rollouts(spec, tie_break, record, chained=chained, over_tables=True)
    out = fn(jnp.asarray(q_tables, jnp.float32), params, goals, q0, _keys(key, n))
    return Reach(*(np.asarray(x) for x in out))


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


def one_setting(cfg: dict) -> dict:
    """The config of a controller: ``cfg`` itself without its [sweep], or
    the one setting of a sweep that has a single one.

    Raises:
      ValueError: the config has a [sweep] with more than one setting.
    """
    _, configs = setting_configs(cfg)
    if len(configs) != 1:
        raise ValueError(
            f"a controller needs one setting; this config's sweep has {len(configs)} "
            "(remove [sweep] or fix its values with --set)"
        )
    return {k: v for k, v in configs[0].items() if k != "sweep"}


def train(cfg: dict) -> tuple[Controller, ExperimentResult]:
    """Trains the config's restarts (one batched program) and returns the
    controller of :func:`select_restart`, with the whole experiment.

    Raises:
      ValueError: the config has a [sweep] with more than one setting.
    """
    one = one_setting(cfg)
    res = run_experiment(one, trace_episodes=(), return_q=True)
    succ, steps = res.arrays["success"][0], res.arrays["steps"][0]
    r = select_restart(succ, steps)
    info = {
        "restart": r,
        "restarts": int(succ.shape[0]),
        "episodes": int(succ.shape[1]),
        "train_final_success": float(succ[r, -10:].mean()),
        "train_seconds": res.compile_s + res.run_s,
    }
    return Controller(cfg=one, q_tables=res.arrays["q_tables"][0, r], info=info), res


# -- the size of a rollout over many goals ---------------------------------------------


def goal_bytes(spec: TrainSpec, record: bool = False, tables: int = 1) -> dict:
    """Bytes per goal of one vmapped (or scanned) greedy rollout, as the
    sweep planner counts a run (:func:`dmarl_jax.engine.budget.run_bytes`).

    Args:
      spec: the static structure.
      record: the joint paths are recorded.
      tables: tables rolled out over the same goals in the call (the
        restarts of :func:`evaluate_tables`).

    Returns:
      dict with ``output`` (the goal's :class:`Reach` per table, which comes
      back to the host), ``inputs`` (its goal, key, start pose and goal
      sampling uniforms) and ``device`` (:data:`budget.CARRY_COPIES
      <dmarl_jax.engine.budget.CARRY_COPIES>` copies of the loop's carry,
      which holds the returned fields with the goal and the pose, plus
      outputs and inputs).
    """
    J = spec.env.n_joints
    out = tables * greedy.reach_bytes(spec, record)
    inputs = spec.env.goal_size * 4 + 8 + J * 4 + spec.env.n_goal_uniforms * 4
    carry = out + tables * inputs
    return {"output": out, "inputs": inputs, "device": CARRY_COPIES * carry + out + inputs}


def device_budget() -> tuple[float, str]:
    """Bytes the rollouts may use on the default device, and what they
    are: the sweep planner's default budget."""
    return default_device_budget(jax.devices()[0])


def check_goals(
    spec: TrainSpec,
    n: int,
    *,
    flag: str = "--goals",
    record: bool = False,
    tables: int = 1,
    episodes_per_goal: int = 1,
    memory_budget: float | None = None,
    host_free: float | None = None,
    max_hours: float = DEFAULT_MAX_HOURS,
) -> dict:
    """Refuses, before any work, ``n`` goals whose rollouts would not fit
    the memory or would take too long, with the sweep planner's rules:
    device memory within ``memory_budget``, results within half the free
    host memory, and the worst case (every episode to the step limit) within
    ``max_hours`` at :data:`budget.NOMINAL_RUN_STEPS_PER_S
    <dmarl_jax.engine.budget.NOMINAL_RUN_STEPS_PER_S>`.

    Args:
      spec: the static structure.
      n: goals.
      flag: what gave ``n``, for the message.
      record: the joint paths are recorded.
      tables: the most tables one call rolls out at once (memory).
      episodes_per_goal: greedy episodes run per goal over all calls (time).
      memory_budget: device bytes; default :func:`device_budget`'s.
      host_free: free host bytes; default the machine's.
      max_hours: the time limit.

    Returns:
      the estimate: ``device_bytes``, ``host_bytes``, ``worst_steps``,
      ``worst_hours`` and ``max_goals`` (the largest ``n`` allowed).

    Raises:
      PlanError: one line naming ``flag``, the estimate and the largest
        value allowed.
    """
    per = goal_bytes(spec, record, tables)
    budget, which = device_budget() if memory_budget is None else (float(memory_budget), "given")
    free = sharding.host_memory_bytes() if host_free is None else float(host_free)
    steps_per_goal = episodes_per_goal * spec.env.max_steps
    max_steps = max_hours * 3600 * NOMINAL_RUN_STEPS_PER_S
    n_mem = min(int(budget // per["device"]), int(0.5 * free // per["output"]))
    n_time = int(max_steps // steps_per_goal)
    most = min(n_mem, n_time)
    device_b, host_b, worst = n * per["device"], n * per["output"], n * steps_per_goal
    worst_h = worst / NOMINAL_RUN_STEPS_PER_S / 3600
    what = f"{per['device']} B per goal" + (f" with {tables} tables at once" if tables > 1 else "")
    if device_b > budget:
        raise PlanError(
            f"{flag} {n}: the greedy rollouts need about {gib(device_b)} ({what}), more than the "
            f"budget of {gib(budget)} ({which}); allowed: at most {most}"
        )
    if host_b > 0.5 * free:
        raise PlanError(
            f"{flag} {n}: the results take about {gib(host_b)} of host memory, more than half of "
            f"the {gib(free)} free; allowed: at most {most}"
        )
    if n > n_time:
        raise PlanError(
            f"{flag} {n}: at most {worst:.3g} steps ({episodes_per_goal} episode(s) per goal to the "
            f"step limit {spec.env.max_steps}), about {worst_h:.3g} h at a nominal "
            f"{NOMINAL_RUN_STEPS_PER_S:.0e} steps/s; the limit is {max_hours:g} h; "
            f"allowed: at most {most}"
        )
    return {
        "device_bytes": int(device_b),
        "host_bytes": int(host_b),
        "worst_steps": int(worst),
        "worst_hours": worst_h,
        "max_goals": most,
    }


def sample_goals(cfg: dict, key, n: int) -> jnp.ndarray:
    """[n, goal_size] goals from the config's goal distribution."""
    return greedy.sample_goals(C.train_spec(cfg), C.params(cfg).env, key, n)
