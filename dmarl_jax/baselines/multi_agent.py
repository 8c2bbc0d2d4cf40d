"""PPO with the arm's joints as agents, in JaxMARL's manner: what IPPO
(:mod:`dmarl_jax.baselines.ippo`) and MAPPO (:mod:`dmarl_jax.baselines.mappo`)
share; they differ only in what the critic sees.

Every joint is an agent of a
:class:`~dmarl_jax.interop.multi_agent.MultiAgentReachEnv` with the
continuous observation (its own joint's features, the task's shared ones,
its one-hot id). One actor network, its parameters shared by all joints
(the id tells them apart), maps an agent's observation to a categorical
policy over its joint's increments; one critic network, likewise shared,
gives each agent a value: of its own observation (IPPO, ``centralized``
False) or of the env's :meth:`world_state`, the single-agent continuous
observation (MAPPO). All agents get the shared reward; the advantages are
per agent (generalised advantage estimation on each agent's values), the
probability ratio is each agent's own. A step truncated by the step limit
bootstraps from the value of the agent's final observation; a reached goal
does not. The environment steps with its automatic reset (``step``, the
wrapped ReachEnv's keys and starts); the step's own outcome before the
reset (``step_env``, deterministic) gives the observation to bootstrap
from. The update is PPO's (:mod:`dmarl_jax.baselines.common`), the
hyperparameters :class:`~dmarl_jax.baselines.ppo.PPOConfig`'s, and the
output's episode arrays PPO's, so :func:`dmarl_jax.baselines.ppo.episodes`
and :mod:`dmarl_jax.baselines.scoring` score the runs alike.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

try:
    import flax.linen as nn
except ImportError as err:  # pragma: no cover - exercised without the extra only
    raise ImportError("the PPO baseline needs flax and optax: pip install 'dmarl_jax[baselines]'") from err

from dmarl_jax.baselines import common
from dmarl_jax.baselines.ppo import Hyper, PPOConfig, Transition, gae, learned_reward
from dmarl_jax.baselines.ppo.network import entropy, log_prob, orthogonal
from dmarl_jax.interop.multi_agent import MultiAgentReachEnv


def _torso(x, hidden: int):
    for _ in range(2):
        x = nn.tanh(nn.Dense(hidden, kernel_init=orthogonal(math.sqrt(2)), bias_init=nn.initializers.zeros)(x))
    return x


class Actor(nn.Module):
    """A tanh MLP (2 x ``hidden``) to one agent's logits [..., n_actions]."""

    n_actions: int
    hidden: int = 64

    @nn.compact
    def __call__(self, x):
        features = _torso(x, self.hidden)
        return nn.Dense(self.n_actions, kernel_init=orthogonal(0.01), bias_init=nn.initializers.zeros)(features)


class Critic(nn.Module):
    """A tanh MLP (2 x ``hidden``) to a value [...]."""

    hidden: int = 64

    @nn.compact
    def __call__(self, x):
        features = _torso(x, self.hidden)
        return nn.Dense(1, kernel_init=orthogonal(1.0), bias_init=nn.initializers.zeros)(features)[..., 0]


def agent_log_prob(logits, actions):
    """Each agent's log-probability of its action: [..., J, A], [..., J] -> [..., J]."""
    return log_prob(logits[..., None, :], actions[..., None])


def agent_entropy(logits):
    """Each agent's policy entropy: [..., J, A] -> [..., J]."""
    return entropy(logits[..., None, :])


def stack_agents(env: MultiAgentReachEnv, per_agent: dict) -> jax.Array:
    """An agent-keyed dict of arrays, stacked in ``env.agents``' order on a new axis -2 ... [J, ...]."""
    return jnp.stack([per_agent[a] for a in env.agents])


def critic_input(env: MultiAgentReachEnv, obs, state, centralized: bool):
    """What each agent's critic sees, [J, D]: its own observation (``obs``,
    [J, D]), or ``env.world_state(state)`` repeated for every agent."""
    if not centralized:
        return obs
    world = env.world_state(state)
    return jnp.broadcast_to(world, (obs.shape[0], *world.shape))


def advantages(traj: Transition, final_value, last_value, h: Hyper):
    """GAE per agent on the shared reward, and the value targets.

    Args:
      traj: a rollout, time first: ``reward`` (the env's), ``done`` and
        ``success`` (the goal reached, which ends the episode without a
        bootstrap) [S, N]; ``value`` [S, N, J], each agent's value of its
        observation. A step that is done without success was truncated by
        the step limit.
      final_value: [S, N, J] each agent's value of the step's final
        observation (before a reset); bootstrapped from where truncated.
      last_value: [N, J] the values after the rollout's last step.
      h: the traced hyperparameters.

    Returns:
      (advantages, targets), [S, N, J] each.
    """
    truncated = traj.done & ~traj.success
    learned = learned_reward(traj.reward[..., None], truncated[..., None], final_value, h)
    done = jnp.broadcast_to(traj.done[..., None], traj.value.shape).astype(jnp.float32)
    return gae(traj._replace(reward=learned, done=done), last_value, h.gamma, h.gae_lambda)


def networks(env: MultiAgentReachEnv, config: PPOConfig, centralized: bool):
    """(actor, critic, init): the two modules and ``init(key) -> params``,
    one parameter set ``{"actor": ..., "critic": ...}`` for every agent:
    the actor on an agent's observation, the critic on it too or on the
    world state (``centralized``).

    Raises:
      ValueError: the env's observations are not the continuous ones.
    """
    first = env.agents[0]
    if not jnp.issubdtype(env.observation_space(first).dtype, jnp.floating):
        raise ValueError(
            "IPPO and MAPPO need the continuous observation: "
            "dmarl_jax.make_multi_agent(name, observation={'kind': 'continuous'})"
        )
    actor = Actor(env.action_space(first).n, config.hidden)
    critic = Critic(config.hidden)
    n_obs = env.observation_space(first).shape[0]
    n_critic = env.world_state_size if centralized else n_obs

    def init(key):
        k_actor, k_critic = jax.random.split(key)
        return {
            "actor": actor.init(k_actor, jnp.zeros((n_obs,), jnp.float32)),
            "critic": critic.init(k_critic, jnp.zeros((n_critic,), jnp.float32)),
        }

    return actor, critic, init


def make_train(env: MultiAgentReachEnv, config: PPOConfig, centralized: bool):
    """``train(key, hyper=None) -> dict``: one seed's run, pure and jittable;
    ``hyper`` (:class:`~dmarl_jax.baselines.ppo.Hyper`, default
    ``config.hyper()``) may be batched with the keys under ``jax.vmap``.

    Args:
      env: a MultiAgentReachEnv with continuous observations
        (``dmarl_jax.make_multi_agent(name, observation={"kind": "continuous"})``).
      config: the hyperparameters.
      centralized: the critic sees the world state (MAPPO), not the
        agent's observation (IPPO).

    Returns:
      ``train``, whose dict holds ``done``, ``success`` (bool) and
      ``length`` (int32), each [U, S, N] over updates, rollout steps and
      envs, and per update ``loss``, ``value_loss``, ``entropy`` [U], as
      PPO's.
    """
    cfg = config
    N, S = cfg.num_envs, cfg.num_steps
    first = env.agents[0]
    actor, critic, init = networks(env, cfg, centralized)

    def step_one(key, state, action):
        """One env's step (its automatic reset included), and what its
        critic sees of the step's own outcome, before any reset."""
        actions = dict(zip(env.agents, action))
        final_obs, final, *_ = env.step_env(key, state, actions)
        obs, new, rewards, dones, infos = env.step(key, state, actions)
        seen = critic_input(env, stack_agents(env, final_obs), final, centralized)
        return stack_agents(env, obs), new, seen, rewards[first], infos["terminated"][0], infos["truncated"][0]

    step_all = jax.vmap(step_one)
    seen_all = jax.vmap(lambda obs, state: critic_input(env, obs, state, centralized))

    def loss_fn(params, mb: Transition, seen, adv, target, h: Hyper):
        logits = actor.apply(params["actor"], mb.obs)
        value = critic.apply(params["critic"], seen)
        new_log_prob = agent_log_prob(logits, mb.action)
        return common.clipped_loss(new_log_prob, mb.log_prob, adv, value, mb.value, target, agent_entropy(logits), h)

    def train(key, hyper: Hyper | None = None):
        h = cfg.hyper() if hyper is None else hyper
        tx = common.optimizer(cfg, h)

        def rollout_step(carry, _):
            params, env_state, obs, length, key = carry
            key, k_act, k_env = jax.random.split(key, 3)
            logits = actor.apply(params["actor"], obs)
            seen = seen_all(obs, env_state)
            value = critic.apply(params["critic"], seen)
            action = jax.random.categorical(k_act, logits).astype(jnp.int32)
            obs2, env_state, final_seen, reward, terminated, truncated = step_all(
                jax.random.split(k_env, N), env_state, action
            )
            done = terminated | truncated
            length = length + 1
            t = Transition(
                obs,
                action,
                agent_log_prob(logits, action),
                value,
                reward,
                done,
                terminated,
                jnp.where(done, length, 0),
            )
            step_out = (t, seen, critic.apply(params["critic"], final_seen))
            return (params, env_state, obs2, jnp.where(done, 0, length), key), step_out

        def update(carry, _):
            params, opt_state, env_state, obs, length, key = carry
            (_, env_state, obs, length, key), (traj, seen, final_value) = jax.lax.scan(
                rollout_step, (params, env_state, obs, length, key), None, S
            )
            last_value = critic.apply(params["critic"], seen_all(obs, env_state))
            adv, target = advantages(traj, final_value, last_value, h)
            (params, opt_state, key), (loss, v_loss, ent) = common.update_epochs(
                loss_fn, tx, params, opt_state, key, (traj, seen, adv, target), cfg, h
            )
            out = {
                "done": traj.done,
                "success": traj.success,
                "length": traj.length,
                "loss": loss.mean(),
                "value_loss": v_loss.mean(),
                "entropy": ent.mean(),
            }
            return (params, opt_state, env_state, obs, length, key), out

        k_net, k_reset, key = jax.random.split(key, 3)
        params = init(k_net)
        opt_state = tx.init(params)
        obs, env_state = jax.vmap(env.reset)(jax.random.split(k_reset, N))
        obs = jax.vmap(lambda o: stack_agents(env, o))(obs)
        length = jnp.zeros(N, jnp.int32)
        _, out = jax.lax.scan(update, (params, opt_state, env_state, obs, length, key), None, cfg.num_updates)
        return out

    return train
