"""python -m dmarl_jax.baselines.ppo: one-line errors before any work, and
a tiny run whose ppo.json and episodes.csv agree with each other."""

import csv

import numpy as np
import pytest
from builders import files_too_large

from dmarl_jax import config as C
from dmarl_jax.baselines import cli as ppo_cli, ppo
from dmarl_jax.baselines.ppo.__main__ import hyperparameters, main
from dmarl_jax.baselines.ppo.tuned import TUNED
from dmarl_jax.engine import files, store


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--set", "lrr=1"], "FIELD one of"),
        (["--set", "lr=-1"], "PPOConfig.lr"),
        (["--set", "anneal_lr=maybe"], "true or false"),
        (["--config", "no_such_config"], "no_such_config"),
        (["--seeds", "0"], "--seeds"),
        (["--set", "num_envs=2.5"], "num_envs"),
        (["--total-steps", str(10**18)], "PPOConfig.total_steps must be an integer from num_envs x num_steps"),
        (["--total-steps", "3000000000"], "to 2,147,483,647 (the int32 step counters), got 3000000000"),
        (["--set", f"total_steps={10**18}"], "to 2,147,483,647"),
        (["--config", "smoke"], "smoke: the config has a [sweep] of 4 settings"),
        (["--set", "total_steps=" + "9" * 5000], "expected int, got '" + "9" * 20 + "'... (5,000 characters)"),
        (["--total-steps", "9" * 5000], "got '" + "9" * 20 + "'... (5,000 characters)"),
    ],
)
def test_bad_arguments_are_one_line_and_exit_2(argv, words, capsys, tmp_path):
    assert main(argv + ["--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1 and len(err) < 500, err[:300]
    assert not (tmp_path / "out").exists()


def test_a_folder_with_a_file_of_yours_is_refused(capsys, tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["--out", str(tmp_path), "--total-steps", "1024"]) == 2
    err = capsys.readouterr().err
    assert "did not write ('notes.txt')" in err and len(err.strip().splitlines()) == 1
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]


def test_the_tuned_hyperparameters_are_the_default_and_sets_win():
    for name, tuned in TUNED.items():
        cfg = hyperparameters(name, [], None)
        assert all(getattr(cfg, k) == v for k, v in tuned.items())
    cfg = hyperparameters("paper_planar", ["lr=0.002", "symlog=false"], 2048)
    assert (cfg.lr, cfg.symlog, cfg.total_steps) == (0.002, False, 2048)


@pytest.mark.slow
def test_a_tiny_run_writes_what_it_prints(capsys, tmp_path):
    cfg = C.load("paper_planar")
    cfg["env"]["max_steps"] = 20
    (tmp_path / "short.toml").write_text(C.dumps(cfg))
    out = tmp_path / "ppo"
    argv = [
        "--config",
        str(tmp_path / "short.toml"),
        "--seeds",
        "2",
        "--seed",
        "5",
        "--total-steps",
        "1024",
        "--set",
        "num_envs=4",
        "--set",
        "num_steps=16",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    printed = capsys.readouterr().out
    assert "2 seeds x 1,024 env steps" in printed and "converged" in printed
    record = store.read_json(out / "ppo.json")  # its seal checked
    assert record["seeds"] == [5, 6] and record["hyperparameters"]["num_envs"] == 4
    with open(out / "episodes.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert {r["seed"] for r in rows} == {"5", "6"} and len(rows) >= 2 * 4 * (256 // 20)
    assert all(0 < int(r["length"]) <= 20 and int(r["env_steps"]) <= 1024 for r in rows)
    assert record["score"]["runs"] == 2


# -- --out: its lock held for the whole run, only its own files replaced ------------------

FAST = ["--seeds", "2", "--total-steps", "320", "--set", "num_envs=4", "--set", "num_steps=16"]


def _fake_training(during=lambda: None):
    """A stand-in for the compiled training: every env ends an episode
    every 5 steps, alternately reached and not; ``during`` runs meanwhile."""

    def train_seeds(train, cfg, keys):
        during()
        shape = (len(keys), cfg.num_updates, cfg.num_steps, cfg.num_envs)
        t = np.arange(cfg.num_steps)[None, None, :, None]
        done = np.broadcast_to(t % 5 == 4, shape)
        return {"done": done, "success": done & (t % 10 == 9), "length": np.full(shape, 5)}, 0.5, 0.5

    return train_seeds


def test_the_folder_is_locked_from_before_training_to_after_the_write(capsys, tmp_path, monkeypatch):
    out = tmp_path / "ppo"
    seen = []

    def second_writer():
        with pytest.raises(RuntimeError, match="another dmarl_jax command is writing"):
            files.FolderLock(out).acquire()
        seen.append(True)

    monkeypatch.setattr(ppo_cli, "train_seeds", _fake_training(second_writer))
    assert main([*FAST, "--out", str(out)]) == 0
    assert seen == [True]
    record = store.read_json(out / "ppo.json")
    rows = (out / "episodes.csv").read_text().splitlines()
    # 320 steps = 5 updates of 4 envs x 16 steps; episodes end at steps 4, 9 and 14 of each.
    assert record["score"]["runs"] == 2 and len(rows) == 1 + 2 * 4 * 5 * 3
    with files.FolderLock(out):  # released at the end
        pass
    # Run again into its own folder: its own files are replaced.
    capsys.readouterr()
    assert main([*FAST, "--seed", "7", "--out", str(out)]) == 0
    assert store.read_json(out / "ppo.json")["seeds"] == [7, 8]


@pytest.mark.parametrize("planted", ["ppo.json", "episodes.csv"])
def test_a_file_put_into_out_during_training_is_not_replaced(capsys, tmp_path, monkeypatch, planted):
    out = tmp_path / "ppo"
    monkeypatch.setattr(ppo_cli, "train_seeds", _fake_training(lambda: (out / planted).write_text("mine")))
    assert main([*FAST, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{out / planted}: exists and is not a file dmarl_jax wrote" in err and "nothing was written" in err
    assert len(err.strip().splitlines()) == 1
    assert (out / planted).read_text() == "mine"
    assert sorted(p.name for p in out.iterdir() if p.name != ".lock") == [planted]


def test_a_file_of_a_previous_run_edited_by_you_is_refused_before_training(capsys, tmp_path, monkeypatch):
    out = tmp_path / "ppo"
    monkeypatch.setattr(ppo_cli, "train_seeds", _fake_training())
    assert main([*FAST, "--out", str(out)]) == 0
    edited = (out / "episodes.csv").read_text() + "# my note\n"
    (out / "episodes.csv").write_text(edited)
    capsys.readouterr()
    monkeypatch.setattr(ppo_cli, "train_seeds", _fake_training(lambda: pytest.fail("trained")))
    assert main([*FAST, "--out", str(out)]) == 2
    assert str(out / "episodes.csv") in capsys.readouterr().err
    assert (out / "episodes.csv").read_text() == edited


def test_a_write_error_names_the_file(capsys, tmp_path, monkeypatch):
    out = tmp_path / "ppo"
    monkeypatch.setattr(ppo_cli, "train_seeds", _fake_training())
    files_too_large(monkeypatch, lambda path: path.name == "ppo.json")
    assert main([*FAST, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"error: cannot write {out / 'ppo.json'}: File too large"
    assert not (out / "ppo.json").exists()


def test_total_steps_are_bounded_by_the_int32_counters():
    assert ppo.PPOConfig(total_steps=ppo.MAX_TOTAL_STEPS).num_updates == ppo.MAX_TOTAL_STEPS // 1024
    with pytest.raises(ValueError, match=r"total_steps .* got an integer of about 5,001 digits$"):
        ppo.PPOConfig(total_steps=10**5000)
    # Enough optimizer steps to overflow their int32 count are refused too.
    with pytest.raises(ValueError, match=r"optimizer steps \(updates x num_minibatches x update_epochs\)"):
        ppo.PPOConfig(num_envs=1, num_steps=1, num_minibatches=1, update_epochs=1000, total_steps=10**7)


def test_sets_of_ppoconfig_fields_are_checked_together_in_any_order():
    # Each alone leaves num_minibatches (default 4) not dividing num_envs x num_steps = 3.
    sets = ["num_envs=1", "num_steps=3", "num_minibatches=3", "total_steps=3"]
    forward, backward = (
        hyperparameters("no_tuned_config", sets, None),
        hyperparameters("no_tuned_config", sets[::-1], None),
    )
    assert forward == backward and (forward.num_envs, forward.num_steps, forward.num_minibatches) == (1, 3, 3)
    with pytest.raises(ValueError, match=r"PPOConfig\.num_minibatches \(4\) must divide num_envs x num_steps \(3\)"):
        hyperparameters("no_tuned_config", sets[:2], None)
