"""Shipped configs by name: ``config.load("paper_scara")`` and
``--config paper_scara`` from any folder, an existing path always first,
one-line errors that list the shipped names, and ``--list-configs``."""

import tomllib
from pathlib import Path

import pytest

from dmarl_jax import config as C, control, sweep
from dmarl_jax.engine import store

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "dmarl_jax"


def test_shipped_names_are_the_package_configs():
    names = C.shipped()
    assert names == sorted(p.stem for p in (PACKAGE / "configs").glob("*.toml"))
    assert {"paper_planar", "paper_scara", "smoke"} <= set(names)
    assert C.shipped_folder().resolve() == (PACKAGE / "configs").resolve()
    assert C.shipped_path("smoke").resolve() == (PACKAGE / "configs" / "smoke.toml").resolve()
    assert C.shipped_path("smoke.toml") == C.shipped_path("smoke")


@pytest.mark.parametrize("name", ["paper_scara", "paper_scara.toml"])
def test_a_shipped_config_loads_by_name_from_any_folder(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cfg = C.load(name)
    assert cfg == C.load(PACKAGE / "configs" / "paper_scara.toml")
    assert cfg["experiment"]["name"] == "paper_scara" and cfg["robot"]["name"] == "scara"
    assert C.find(name).resolve() == (PACKAGE / "configs" / "paper_scara.toml").resolve()


def test_every_shipped_name_loads(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for name in C.shipped():
        assert C.load(name) == C.load(PACKAGE / "configs" / f"{name}.toml")


@pytest.mark.parametrize("local", ["paper_scara.toml", "paper_scara"])
def test_an_existing_file_wins_over_the_shipped_name(local, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path(local).write_text('[experiment]\nname = "mine"\n[robot]\nname = "planar_3link"\n')
    assert C.load(local)["experiment"]["name"] == "mine"
    assert C.find(local) == Path(local)
    other = "paper_scara" if local.endswith(".toml") else "paper_scara.toml"
    assert C.load(other)["experiment"]["name"] == "paper_scara"  # a different name: the shipped one


def test_an_existing_folder_of_that_name_is_refused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    Path("smoke").mkdir()
    with pytest.raises(C.ConfigError, match=r"^smoke: no such config file \(it exists, but not as a file\)$"):
        C.load("smoke")


def test_an_unknown_name_is_one_line_listing_the_shipped_names(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(C.ConfigError) as err:
        C.load("paper_scra")
    text = str(err.value)
    assert "\n" not in text
    assert text.startswith(
        "paper_scra: no such config file, nor a shipped config of that name (did you mean 'paper_scara'?); allowed: "
    )
    assert text.endswith(", ".join(C.shipped()))
    with pytest.raises(
        C.ConfigError,
        match=r"^nothing_like_it\.toml: no such config file, nor a shipped config "
        r"of that name; allowed: a TOML file or a shipped config's name: "
        r"ablation_best_planar, ",
    ):
        C.load("nothing_like_it.toml")
    with pytest.raises(C.ConfigError, match=r"^an empty config name; allowed: "):
        C.load("")


def test_a_path_with_a_folder_is_never_a_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(
        C.ConfigError,
        match=r"^configs/smoke\.toml: no such config file \(the shipped config "
        r"'smoke' is found by its name alone\); allowed: ",
    ):
        C.load("configs/smoke.toml")
    with pytest.raises(C.ConfigError, match=r"^elsewhere/mine\.toml: no such config file; allowed: "):
        C.load(Path("elsewhere") / "mine.toml")
    with pytest.raises(C.ConfigError, match=r"^nope: no shipped config of that name; allowed: ablation_best_planar, "):
        C.shipped_path("nope")


def test_sweep_lists_the_shipped_configs(capsys):
    assert sweep.main(["--list-configs"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == C.shipped()
    smoke = next(line for line in lines if line.startswith("smoke "))
    raw = tomllib.loads((PACKAGE / "configs" / "smoke.toml").read_text())
    assert f"experiment {raw['experiment']['name']}, robot {raw['robot']['name']}" in smoke
    assert "a grid sweep" in smoke
    paper = next(line for line in lines if line.startswith("paper_scara "))
    assert "experiment paper_scara, robot scara, 1000 restarts" in paper and "sweep" not in paper


def test_sweep_and_control_help_name_file_or_name(capsys):
    for parse in (sweep.parse_args, control.parse_args):
        with pytest.raises(SystemExit):
            parse(["--help"])
        assert "--config FILE|NAME" in capsys.readouterr().out


def test_sweep_runs_a_shipped_config_by_name_from_another_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert sweep.main(["--config", "smoke", "--set", "experiment.restarts=2", "--out", "out", "--quiet"]) == 0
    loaded = store.load(tmp_path / "out")
    assert loaded["meta"]["complete"] is True
    assert loaded["arrays"]["smoke.steps"].shape[1] == 2
    assert "results written to out" in capsys.readouterr().out


def test_sweep_refuses_an_unknown_name_in_one_line(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert sweep.main(["--config", "smokey", "--out", "out", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(
        "error: smokey: no such config file, nor a shipped config of that name (did you mean 'smoke'?); allowed: "
    )
    assert "\n" not in err and not (tmp_path / "out").exists()


def test_control_trains_a_shipped_config_by_name_from_another_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code = control.main(
        [
            "--config",
            "paper_planar",
            "--set",
            "experiment.restarts=1",
            "--set",
            "experiment.episodes=2",
            "--set",
            "env.max_steps=50",
            "--goals",
            "5",
        ]
    )
    out = capsys.readouterr()
    assert code == 0, out.err
    assert "trained paper_planar (planar_3link)" in out.out and "5 fresh goals" in out.out
