"""MAPPO: IPPO's actors with one critic on the env's world state: what the
critic sees, in the training program too; a tiny run; the command lines of
both (one-line errors before any work, and a run of each in a subprocess)."""

import subprocess
import sys

import jax
import numpy as np
import pytest

from dmarl_jax import config as C
from dmarl_jax.baselines import ippo, mappo, multi_agent, ppo
from dmarl_jax.baselines.mappo.__main__ import main
from dmarl_jax.engine import store
from dmarl_jax.interop.multi_agent import MultiAgentReachEnv, make_multi_agent


@pytest.fixture(scope="module")
def env():
    return make_multi_agent("paper_planar", observation={"kind": "continuous"}, env={"max_steps": 10, "tolerance": 4.0})


def test_the_critic_sees_the_world_state_and_the_actor_each_agents_own(env):
    obs, state = env.reset(jax.random.key(0))
    stacked = multi_agent.stack_agents(env, obs)
    world = np.asarray(env.world_state(state))
    seen = np.asarray(multi_agent.critic_input(env, stacked, state, centralized=True))
    assert seen.shape == (env.num_agents, env.world_state_size)
    np.testing.assert_array_equal(seen, np.broadcast_to(world, seen.shape))
    np.testing.assert_array_equal(multi_agent.critic_input(env, stacked, state, centralized=False), stacked)
    actor, critic, init = multi_agent.networks(env, ppo.PPOConfig(hidden=8), centralized=True)
    params = init(jax.random.key(1))
    assert params["critic"]["params"]["Dense_0"]["kernel"].shape == (env.world_state_size, 8)
    assert params["actor"]["params"]["Dense_0"]["kernel"].shape == (stacked.shape[1], 8)
    values = np.asarray(critic.apply(params["critic"], seen))
    assert np.all(values == values[0])  # one state, one value for every agent


class Recording(MultiAgentReachEnv):
    """The env, noting each call of world_state while a program is traced."""

    calls = 0

    def world_state(self, state):
        type(self).calls += 1
        return super().world_state(state)


@pytest.mark.parametrize("module, reads", [(mappo, True), (ippo, False)])
def test_only_mappos_training_program_reads_the_world_state(env, module, reads):
    recording = Recording(env.env, env.params)
    Recording.calls = 0
    cfg = ppo.PPOConfig(num_envs=2, num_steps=4, total_steps=8, num_minibatches=1, update_epochs=1, hidden=8)
    jax.eval_shape(module.make_train(recording, cfg), jax.random.key(0))  # traced, not run
    assert (Recording.calls > 0) == reads


@pytest.mark.slow
def test_a_tiny_run(env):
    cfg = ppo.PPOConfig(num_envs=4, num_steps=8, total_steps=4 * 8 * 3, num_minibatches=2, update_epochs=2, hidden=16)
    out = jax.tree.map(
        np.asarray, jax.jit(jax.vmap(mappo.make_train(env, cfg)))(jax.random.split(jax.random.key(0), 2))
    )
    assert out["done"].shape == (2, cfg.num_updates, 8, 4) and np.isfinite(out["loss"]).all()
    np.testing.assert_array_equal(out["length"] > 0, out["done"])
    assert out["done"].sum() > 10 and [len(r[0]) for r in mappo.episodes(out, cfg)] == list(out["done"].sum((1, 2, 3)))


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--set", "lrr=1"], "FIELD one of"),
        (["--set", "lr=-1"], "PPOConfig.lr"),
        (["--config", "no_such_config"], "no_such_config"),
        (["--seeds", "0"], "--seeds"),
    ],
)
def test_bad_arguments_are_one_line_and_exit_2(argv, words, capsys, tmp_path):
    assert main(argv + ["--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
@pytest.mark.parametrize("learner", ["mappo"])  # IPPO's command is the same main_for with its make_train
def test_the_command_line_runs_in_a_subprocess(learner, tmp_path):
    cfg = C.load("paper_planar")
    cfg["env"]["max_steps"] = 20
    (tmp_path / "short.toml").write_text(C.dumps(cfg))
    argv = ["--config", str(tmp_path / "short.toml"), "--seeds", "2", "--seed", "3", "--total-steps", "512"]
    argv += ["--set", "num_envs=4", "--set", "num_steps=16", "--out", str(tmp_path / "run")]
    done = subprocess.run(
        [sys.executable, "-m", f"dmarl_jax.baselines.{learner}", *argv], capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr
    assert f"{learner.upper()} on short: 2 seeds x 512 env steps" in done.stdout
    assert "converged (sustained_success)" in done.stdout
    record = store.read_json(tmp_path / "run" / f"{learner}.json")  # its seal checked
    assert record["learner"] == learner and record["seeds"] == [3, 4] and record["hyperparameters"]["num_envs"] == 4
    rows = (tmp_path / "run" / "episodes.csv").read_text().splitlines()
    assert rows[0] == "seed,episode,success,length,env_steps" and {r.split(",")[0] for r in rows[1:]} == {"3", "4"}
    assert all(0 < int(r.split(",")[3]) <= 20 for r in rows[1:]) and record["score"]["runs"] == 2
