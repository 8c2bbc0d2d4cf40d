"""PPO in PureJaxRL's manner on the arm's continuous observation: the
deep-RL baseline the per-joint tabular learners are compared with.

:func:`make_train` returns ``train(key)``, a pure function of one seed that
``jax.jit(jax.vmap(train))`` runs over many: ``num_envs`` arms stepped in
lockstep through :class:`~dmarl_jax.core.env.ReachEnv`'s gymnax ``step``
(automatic reset), ``num_steps`` steps per rollout, generalised advantage
estimation, and ``update_epochs`` epochs of clipped-surrogate minibatch
updates with Adam (global-norm clipping, linear learning-rate annealing).
The policy is factored like the tabular agents: one categorical head per
joint over its increments, on a shared torso; a separate critic. A step
truncated by the step limit bootstraps from the value of its final
observation (``info["final_observation"]``); a reached goal does not.

:func:`episodes` orders every completed episode of a seed by the step it
ended (then by env), so the library's convergence metrics score PPO's runs
as they score the tabular ones (:mod:`dmarl_jax.baselines.scoring`). The
command line (``__main__``) runs a config with its searched hyperparameters
(:mod:`.tuned`) and prints them::

  python -m dmarl_jax.baselines.ppo --config paper_planar --seeds 64
"""

from __future__ import annotations

import dataclasses
import math
from typing import NamedTuple, cast

import jax
import jax.numpy as jnp
import numpy as np

from dmarl_jax.baselines import common
from dmarl_jax.baselines.ppo.network import ActorCritic, entropy, log_prob
from dmarl_jax.core.env import EnvParams, ReachEnv

#: Most environment steps of one seed (``PPOConfig.total_steps``), and
#: most optimizer steps: what the int32 counters of a run (the learning
#: rate's schedule, the optimizer's step count) hold.
MAX_TOTAL_STEPS = 2**31 - 1


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """PPO's hyperparameters (PureJaxRL's names where it has them).

    ``total_steps`` counts environment steps of all ``num_envs`` arms
    together. The learner sees ``reward_scale * symlog(r)`` with ``symlog``
    (sign(r) log(1 + |r|), for rewards spanning many decades, as the
    authors' 1e8 goal reward), else ``reward_scale * r``; the env, its
    reward, goals, tolerance and step limit are the config's. The fields of
    :data:`TRACED` are traced: a search vmaps over them in one program
    (:meth:`hyper`, ``train(key, hyper)``); the others fix shapes.
    """

    num_envs: int = 16
    num_steps: int = 64
    total_steps: int = 500_000
    update_epochs: int = 4
    num_minibatches: int = 4
    lr: float = 3e-4
    anneal_lr: bool = True
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_eps: float = 0.2
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    hidden: int = 64
    reward_scale: float = 0.01
    symlog: bool = False

    def __post_init__(self):
        ints = {
            "num_envs": (1, 1 << 16),
            "num_steps": (1, 1 << 16),
            "update_epochs": (1, 1000),
            "num_minibatches": (1, 1 << 16),
            "hidden": (1, 1 << 14),
        }
        for name, (lo, hi) in ints.items():
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and lo <= v <= hi):
                raise ValueError(f"PPOConfig.{name} must be an integer from {lo} to {hi}, got {v!r}")
        unit = {
            "gamma": (0.0, 1.0),
            "gae_lambda": (0.0, 1.0),
            "clip_eps": (0.0, 10.0),
            "ent_coef": (0.0, 10.0),
            "vf_coef": (0.0, 100.0),
        }
        for name, (lo, hi) in unit.items():
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and lo <= v <= hi):
                raise ValueError(f"PPOConfig.{name} must be a number in [{lo}, {hi}], got {v!r}")
        if type(self.symlog) is not bool:
            raise ValueError(f"PPOConfig.symlog must be true or false, got {self.symlog!r}")
        for name in ("lr", "max_grad_norm", "reward_scale"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"PPOConfig.{name} must be a number > 0, got {v!r}")
        if (self.num_envs * self.num_steps) % self.num_minibatches:
            raise ValueError(
                f"PPOConfig.num_minibatches ({self.num_minibatches}) must divide num_envs x "
                f"num_steps ({self.num_envs * self.num_steps})"
            )
        rollout = self.num_envs * self.num_steps
        steps = self.total_steps
        if isinstance(steps, bool) or not isinstance(steps, int) or not rollout <= steps <= MAX_TOTAL_STEPS:
            long = isinstance(steps, int) and steps.bit_length() > 100
            got = f"an integer of about {int(steps.bit_length() * math.log10(2)) + 1:,} digits" if long else repr(steps)
            raise ValueError(
                f"PPOConfig.total_steps must be an integer from num_envs x num_steps ({rollout}) "
                f"to {MAX_TOTAL_STEPS:,} (the int32 step counters), got {got}"
            )
        optimizer_steps = self.num_updates * self.num_minibatches * self.update_epochs
        if optimizer_steps > MAX_TOTAL_STEPS:
            raise ValueError(
                f"PPOConfig.total_steps ({steps:,}) gives {optimizer_steps:,} optimizer steps "
                f"(updates x num_minibatches x update_epochs), beyond the optimizer's int32 step "
                f"count; allowed: at most {MAX_TOTAL_STEPS:,}"
            )

    @property
    def num_updates(self) -> int:
        return self.total_steps // (self.num_envs * self.num_steps)

    @property
    def steps_run(self) -> int:
        """Environment steps a run takes (``total_steps`` rounded down to
        whole rollouts)."""
        return self.num_updates * self.num_envs * self.num_steps

    def hyper(self) -> Hyper:
        """The traced fields as float32 scalars."""
        return Hyper(*(jnp.float32(getattr(self, f)) for f in TRACED))

    def replace(self, **changes) -> PPOConfig:
        unknown = sorted(set(changes) - {f.name for f in dataclasses.fields(self)})
        if unknown:
            raise ValueError(
                f"PPOConfig has no field {unknown[0]!r}; fields: {', '.join(f.name for f in dataclasses.fields(self))}"
            )
        return dataclasses.replace(self, **changes)


#: The fields of :class:`PPOConfig` that ``train`` takes traced.
TRACED = ("lr", "gamma", "gae_lambda", "clip_eps", "ent_coef", "vf_coef", "max_grad_norm", "reward_scale", "symlog")


class Hyper(NamedTuple):
    """:data:`TRACED`'s values, float32 (``symlog`` 0 or 1); leaves may carry
    a batch axis under ``jax.vmap``."""

    lr: jnp.ndarray
    gamma: jnp.ndarray
    gae_lambda: jnp.ndarray
    clip_eps: jnp.ndarray
    ent_coef: jnp.ndarray
    vf_coef: jnp.ndarray
    max_grad_norm: jnp.ndarray
    reward_scale: jnp.ndarray
    symlog: jnp.ndarray


def symlog(x):
    """sign(x) log(1 + |x|)."""
    return jnp.sign(x) * jnp.log1p(jnp.abs(x))


def learned_reward(reward, truncated, final_value, h: Hyper):
    """What the learner is given for a step: ``reward_scale * symlog(r)``
    (or ``reward_scale * r``), plus ``gamma V(final observation)`` where the
    step limit truncated the episode (its return goes on past the limit;
    ``done`` then stops :func:`gae`'s own bootstrap from the next episode)."""
    r = h.reward_scale * jnp.where(h.symlog > 0.5, symlog(reward), reward)
    return r + h.gamma * final_value * truncated


class Transition(NamedTuple):
    obs: jnp.ndarray
    action: jnp.ndarray
    log_prob: jnp.ndarray
    value: jnp.ndarray
    reward: jnp.ndarray  # scaled, plus gamma V(final obs) where truncated
    done: jnp.ndarray
    success: jnp.ndarray
    length: jnp.ndarray  # the finished episode's length where done, else 0


def gae(traj: Transition, last_value, gamma, lam):
    """Advantages and returns [S, N] of a rollout (time first); ``done``
    cuts the recursion and the bootstrap."""

    def back(carry, t):
        adv, next_value = carry
        keep = 1.0 - t.done
        delta = t.reward + gamma * next_value * keep - t.value
        adv = delta + gamma * lam * keep * adv
        return (adv, t.value), adv

    _, adv = jax.lax.scan(back, (jnp.zeros_like(last_value), last_value), traj, reverse=True)
    return adv, adv + traj.value


def make_train(env: ReachEnv, env_params: EnvParams, config: PPOConfig):
    """``train(key, hyper=None) -> dict``: one seed's PPO run, pure and
    jittable; ``hyper`` (:class:`Hyper`, default ``config.hyper()``) may be
    batched with the keys under ``jax.vmap``.

    Args:
      env: a ReachEnv with ``continuous`` observations
        (``dmarl_jax.make(name, observation={"kind": "continuous"})``).
      env_params: its params.
      config: the hyperparameters.

    Returns:
      ``train``, whose dict holds ``done``, ``success`` (bool) and
      ``length`` (int32), each [U, S, N] over updates, rollout steps and
      envs (:func:`episodes` reads them), and per update ``loss``,
      ``value_loss``, ``entropy`` [U].
    """
    if env.spec.observation != "continuous":
        raise ValueError(
            "PPO needs the continuous observation: dmarl_jax.make(name, observation={'kind': 'continuous'})"
        )
    if env.spec.action_space != "multidiscrete":
        raise ValueError(
            f"PPO's policy picks one increment per joint: actions.space must be 'multidiscrete', "
            f"got {env.spec.action_space!r}"
        )
    cfg = config
    J, A, N, S = env.spec.n_joints, env.spec.n_actions, cfg.num_envs, cfg.num_steps
    net = ActorCritic(J, A, cfg.hidden)
    n_obs = env.observation_space(env_params).shape[0]
    step_env = jax.vmap(env.step, in_axes=(0, 0, 0, None))

    def loss_fn(params, mb: Transition, adv, target, h: Hyper):
        # Without ``mutable``, apply returns __call__'s (logits, value) alone; flax types it for
        # either case (with ``mutable``: (output, updated collections)).
        logits, value = cast(tuple[jax.Array, jax.Array], net.apply(params, mb.obs))
        new_log_prob = log_prob(logits, mb.action)
        return common.clipped_loss(new_log_prob, mb.log_prob, adv, value, mb.value, target, entropy(logits), h)

    def train(key, hyper: Hyper | None = None):
        h = cfg.hyper() if hyper is None else hyper
        tx = common.optimizer(cfg, h)

        def rollout_step(carry, _):
            params, env_state, obs, length, key = carry
            key, k_act, k_env = jax.random.split(key, 3)
            logits, value = net.apply(params, obs)
            action = jax.random.categorical(k_act, logits).astype(jnp.int32)
            obs2, env_state, reward, terminated, truncated, info = step_env(
                jax.random.split(k_env, N), env_state, action, env_params
            )
            done = terminated | truncated
            _, final_value = net.apply(params, info["final_observation"])
            learned = learned_reward(reward, truncated, final_value, h)
            length = length + 1
            t = Transition(
                obs,
                action,
                log_prob(logits, action),
                value,
                learned,
                done.astype(jnp.float32),
                terminated,
                jnp.where(done, length, 0),
            )
            return (params, env_state, obs2, jnp.where(done, 0, length), key), t

        def update(carry, _):
            params, opt_state, env_state, obs, length, key = carry
            (_, env_state, obs, length, key), traj = jax.lax.scan(
                rollout_step, (params, env_state, obs, length, key), None, S
            )
            _, last_value = net.apply(params, obs)
            adv, target = gae(traj, last_value, h.gamma, h.gae_lambda)

            (params, opt_state, key), (loss, v_loss, ent) = common.update_epochs(
                loss_fn, tx, params, opt_state, key, (traj, adv, target), cfg, h
            )
            out = {
                "done": traj.done.astype(bool),
                "success": traj.success,
                "length": traj.length,
                "loss": loss.mean(),
                "value_loss": v_loss.mean(),
                "entropy": ent.mean(),
            }
            return (params, opt_state, env_state, obs, length, key), out

        k_net, k_reset, key = jax.random.split(key, 3)
        params = net.init(k_net, jnp.zeros((n_obs,), jnp.float32))
        opt_state = tx.init(params)
        obs, env_state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(k_reset, N), env_params)
        length = jnp.zeros(N, jnp.int32)
        _, out = jax.lax.scan(update, (params, opt_state, env_state, obs, length, key), None, cfg.num_updates)
        return out

    return train


def episodes(out: dict, config: PPOConfig) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Every seed's completed episodes, ordered by the step they ended at
    (then by env index).

    Args:
      out: ``train``'s dict, vmapped over seeds (leaves [seeds, U, S, N]).

    Returns:
      One (success bool [K], length int64 [K], env_steps int64 [K]) per
      seed, K its number of completed episodes: env_steps counts the steps
      of all ``num_envs`` arms together, up to the step that ended the
      episode.
    """
    done = np.asarray(out["done"])
    seeds = done.shape[0]
    done = done.reshape(seeds, -1)
    success = np.asarray(out["success"]).reshape(seeds, -1)
    length = np.asarray(out["length"]).reshape(seeds, -1)
    N = config.num_envs
    runs = []
    for s in range(seeds):
        idx = np.flatnonzero(done[s])
        runs.append((success[s, idx], length[s, idx].astype(np.int64), (idx // N + 1).astype(np.int64) * N))
    return runs
