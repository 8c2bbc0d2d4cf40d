"""python -m dmarl_jax.baselines.ppo: one-line errors before any work, and
a tiny run whose ppo.json and episodes.csv agree with each other."""

import csv

import pytest

from dmarl_jax import config as C
from dmarl_jax.baselines.ppo.__main__ import hyperparameters, main
from dmarl_jax.baselines.ppo.tuned import TUNED
from dmarl_jax.engine import store


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--set", "lrr=1"], "FIELD one of"),
        (["--set", "lr=-1"], "PPOConfig.lr"),
        (["--set", "anneal_lr=maybe"], "true or false"),
        (["--config", "no_such_config"], "no_such_config"),
        (["--seeds", "0"], "--seeds"),
        (["--set", "num_envs=2.5"], "num_envs"),
    ],
)
def test_bad_arguments_are_one_line_and_exit_2(argv, words, capsys, tmp_path):
    assert main(argv + ["--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_a_folder_with_a_file_of_yours_is_refused(capsys, tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    assert main(["--out", str(tmp_path), "--total-steps", "1024"]) == 2
    assert "not empty" in capsys.readouterr().err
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
