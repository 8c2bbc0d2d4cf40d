"""The searched pose protocol keeps the pose task: best_puma560_pose
differs from puma560_pose in protocol keys only, env.angle_scale among
them (rho weighs the angle in the reward's distance; the success rule
does not read it), and from puma560_pose_tuned in the searched keys."""

import jax.numpy as jnp
import pytest

import dmarl_jax
from dmarl_jax import config as C
from dmarl_jax.core import goals
from dmarl_jax.core.env import EnvState


def _flat(cfg: dict) -> dict:
    return {f"{s}.{k}": v for s, sec in cfg.items() if isinstance(sec, dict) for k, v in sec.items()}


def test_the_searched_pose_protocol_keeps_the_pose_task():
    task_cfg, best = _flat(C.load("puma560_pose")), _flat(C.load("best_puma560_pose"))
    task = [k for k in task_cfg if k.split(".")[0] in ("robot", "env") and k != "env.angle_scale"]
    task += ["experiment.episodes", "actions.increments", "metrics.definition", "reward.kind"]
    assert {k: (task_cfg[k], best[k]) for k in task if task_cfg[k] != best[k]} == {}
    assert max(abs(i) for i in best["actions.increments"]) * best["actions.step"] <= 0.05
    tuned = _flat(C.load("puma560_pose_tuned"))
    searched = {"env.angle_scale", "agent.alpha", "agent.alpha_decay", "actions.step", "observation.dead_zone"}
    assert {k for k in tuned if tuned[k] != best[k]} == {"experiment.name"} | searched


def test_rho_leaves_the_success_rule_alone():
    """The same tool pose reaches the goal or not under either rho: the
    rule reads the position's distance and the angle; the reward's
    combined distance grows with rho."""
    made = [dmarl_jax.make(name) for name in ("puma560_pose_tuned", "best_puma560_pose")]
    q = jnp.zeros(6, jnp.float32)
    for wrist in (0.1, 0.15, 0.3):  # joint 6 turns the tool about its z: angle = wrist, no position change
        evs = []
        for env, p in made:
            goal = goals.pose_goal(p.robot, q.at[5].set(wrist))
            evs.append(env.evaluate(EnvState(q=q, goal=goal, t=jnp.int32(0)), p))
        assert bool(evs[0].terminated) == bool(evs[1].terminated) == (wrist <= 0.2)
        assert float(evs[1].distance) == pytest.approx(3 * float(evs[0].distance), rel=1e-3)
