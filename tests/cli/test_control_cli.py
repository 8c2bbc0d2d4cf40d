"""``python -m dmarl_jax.control`` as a user runs it: train, save, animate,
load; one-line errors."""

import os
import re
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

from dmarl_jax import config as C, control as control_cli
from dmarl_jax.engine import controller as ctl, owned, sharding

ROOT = Path(__file__).resolve().parents[2]


def small_cfg(**sections):
    raw = {
        "experiment": {"name": "ctl", "seed": 0, "restarts": 6, "episodes": 40},
        "env": {
            "max_steps": 300,
            "tolerance": 1.0,
            "goal": "annulus",
            "goal_r_low": 8.98,
            "goal_r_high": 23.375,
            "first_quadrant": True,
            "goal_z": 0.0,
        },
        "actions": {"step": 0.02},
        "agent": {"alpha": 0.3, "gamma": 0.9, "epsilon": 0.01},
    }
    for k, v in sections.items():
        raw.setdefault(k, {}).update(v)
    return C.validate(raw)


def run_cli(*args):
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    return subprocess.run(
        [sys.executable, "-m", "dmarl_jax.control", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env=env,
        timeout=300,
    )


def report_lines(text):
    return [line for line in text.splitlines() if line.startswith(("each goal", "goals in a row"))]


@pytest.mark.slow
def test_cli_trains_saves_animates_and_loads(tmp_path, capsys):
    cfg_path = tmp_path / "ctl.toml"
    cfg_path.write_text(C.dumps(small_cfg()))
    saved, gif = tmp_path / "ctl.npz", tmp_path / "arm.gif"
    p = run_cli(
        "--config",
        str(cfg_path),
        "--set",
        "experiment.restarts=1",
        "--goals",
        "40",
        "--save",
        str(saved),
        "--gif",
        str(gif),
        "--gif-goals",
        "1",
        "--gif-frames",
        "4",
    )
    assert p.returncode == 0, p.stderr
    assert "kept restart" in p.stdout and saved.is_file()
    lines = report_lines(p.stdout)
    assert len(lines) == 2 and all("/40)" in line for line in lines)
    assert gif.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    # Loading what the CLI saved, here in-process: the same goals (same --seed), the same report.
    assert control_cli.main(["--load", str(saved), "--goals", "40"]) == 0
    assert report_lines(capsys.readouterr().out) == lines


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert control_cli.main(["--load", str(tmp_path / "missing.npz")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and len(err.strip().splitlines()) == 1
    bad = tmp_path / "bad.toml"
    bad.write_text("[agent]\nalpah = 0.3\n")
    assert control_cli.main(["--config", str(bad)]) == 2
    assert "did you mean 'alpha'" in capsys.readouterr().err


def test_load_of_a_file_that_is_not_a_controller_is_one_line(tmp_path, capsys):
    bad = tmp_path / "x.npz"
    np.savez(bad, data=np.zeros(3))
    assert control_cli.main(["--load", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not a dmarl_jax controller file" in err[0] and "--save" in err[0]
    assert "pickled" not in err[0]


# -- refused before any work -------------------------------------------------------------

TINY = ["--set", "experiment.restarts=2", "--set", "experiment.episodes=2", "--set", "env.max_steps=10"]


@pytest.fixture
def cfg_file(tmp_path):
    path = tmp_path / "ctl.toml"
    path.write_text(C.dumps(small_cfg()))
    return path


@pytest.fixture
def no_work(monkeypatch):
    """Training and rollouts fail the test: what is refused must be refused before them."""

    def work(*a, **k):
        raise AssertionError("the command started working before refusing")

    monkeypatch.setattr(ctl, "train", work)
    monkeypatch.setattr(ctl.Controller, "evaluate", work)


def one_error_line(capsys, *names):
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "Traceback" not in err, err
    for name in names:
        assert str(name) in lines[0], (name, lines[0])
    return lines[0]


def files(folder):
    return {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in folder.iterdir() if p.is_file()}


def test_goals_beyond_the_memory_budget_are_refused_at_once(cfg_file, capsys, no_work, monkeypatch):
    # no_work: refused before any training or rollout starts. The free host memory held still between the
    # command and the check below (other processes change it).
    monkeypatch.setattr(sharding, "host_memory_bytes", lambda: 16 * 2**30)
    assert control_cli.main(["--config", str(cfg_file), *TINY, "--goals", "1000000000"]) == 2
    line = one_error_line(capsys, "--goals 1000000000", "GiB")
    most = int(re.search(r"allowed: at most (\d+)$", line).group(1))
    assert 1 <= most < 10**9
    # The largest value given is allowed by the same plan, the next one is not.
    spec = C.train_spec(C.apply_sets(C.load(cfg_file), C.parse_sets([TINY[i] for i in (1, 3, 5)])))
    assert ctl.check_goals(spec, most, tables=2, episodes_per_goal=6)["max_goals"] == most
    with pytest.raises(ctl.PlanError):
        ctl.check_goals(spec, most + 1, tables=2, episodes_per_goal=6)


@pytest.mark.parametrize(
    "flag,value,allowed",
    [
        ("--gif-goals", "101", "1 to 100"),
        ("--gif-goals", "0", "1 to 100"),
        ("--gif-frames", "1001", "1 to 1000"),
        ("--goals", "0", ">= 1"),
        ("--seed", str(2**70), "0 to 4294967295"),
        ("--seed", "-1", "0 to 4294967295"),
        ("--seed", str(2**32), "0 to 4294967295"),
    ],
)
def test_out_of_range_numbers_are_one_line(cfg_file, capsys, no_work, flag, value, allowed):
    assert control_cli.main(["--config", str(cfg_file), flag, value]) == 2
    one_error_line(capsys, flag, value, allowed)


def test_the_seed_range_is_what_jax_keeps():
    # jax.random.key keeps 32 bits: 2**32 repeats seed 0 and -1 repeats 2**32 - 1.
    data = lambda s: np.asarray(jax.random.key_data(jax.random.key(s)))
    assert control_cli.MAX_SEED == 2**32 - 1
    np.testing.assert_array_equal(data(2**32), data(0))
    np.testing.assert_array_equal(data(-1), data(2**32 - 1))
    assert not np.array_equal(data(2**32 - 1), data(0))
    assert control_cli.parse_args(["--config", "x.toml", "--seed", str(2**32 - 1)]).seed == 2**32 - 1


def _long_name(folder):
    return "a" * (os.pathconf(folder, "PC_NAME_MAX") + 1) + ".gif"


@pytest.mark.parametrize("flag", ["--save", "--gif"])
@pytest.mark.parametrize("case", ["folder", "missing folder", "long name", "file above", "no permission"])
def test_unwritable_targets_are_refused_before_training(tmp_path, cfg_file, capsys, no_work, monkeypatch, flag, case):
    (tmp_path / "sub").mkdir()
    (tmp_path / "user.txt").write_text("mine")
    target = {
        "folder": tmp_path / "sub",
        "missing folder": tmp_path / "none" / "x.out",
        "long name": tmp_path / _long_name(tmp_path),
        "file above": tmp_path / "user.txt" / "x.out",
        "no permission": tmp_path / "sub" / "x.out",
    }[case]
    if case == "no permission":
        real = os.access
        monkeypatch.setattr(
            os,
            "access",
            lambda p, m, *a, **k: (
                not (m & os.W_OK and os.path.abspath(p) == str(tmp_path / "sub")) and real(p, m, *a, **k)
            ),
        )
    before = files(tmp_path)
    assert control_cli.main(["--config", str(cfg_file), *TINY, flag, str(target)]) == 2
    one_error_line(capsys, flag, target)
    assert files(tmp_path) == before and list((tmp_path / "sub").iterdir()) == []


def _user_gif(path):
    from PIL import Image

    frames = [Image.new("RGB", (8, 8), color=c) for c in ((255, 0, 0), (0, 255, 0), (0, 0, 255))]
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=50, loop=0)
    return path


def test_files_the_library_did_not_write_are_never_replaced(tmp_path, cfg_file, capsys, no_work):
    user_npz = tmp_path / "data.npz"
    np.savez(user_npz, x=np.arange(3))
    user_gif = _user_gif(tmp_path / "holiday.gif")
    before = files(tmp_path)
    assert control_cli.main(["--config", str(cfg_file), *TINY, "--save", str(user_npz)]) == 2
    one_error_line(capsys, "--save", user_npz, "not a file dmarl_jax wrote")
    assert control_cli.main(["--config", str(cfg_file), *TINY, "--gif", str(user_gif)]) == 2
    one_error_line(capsys, "--gif", user_gif, "not a file dmarl_jax wrote")
    # An animation carrying the command's mark, but not one the library wrote there.
    marked = tmp_path / "marked.gif"
    marked.write_bytes(control_cli.mark_gif(user_gif.read_bytes()))
    before = files(tmp_path)
    assert control_cli.main(["--config", str(cfg_file), *TINY, "--gif", str(marked)]) == 2
    one_error_line(capsys, "--gif", marked, "not a file dmarl_jax wrote")
    # Nor the config given, nor one file for two outputs.
    assert control_cli.main(["--config", str(cfg_file), *TINY, "--gif", str(cfg_file)]) == 2
    one_error_line(capsys, "--gif", cfg_file)
    assert control_cli.main(["--config", str(cfg_file), "--save", "a.npz", "--gif", "./a.npz"]) == 2
    one_error_line(capsys, "--save", "--gif", "same file")
    assert files(tmp_path) == before


def test_save_with_load_is_refused(tmp_path, capsys):
    assert control_cli.main(["--load", str(tmp_path / "c.npz"), "--save", str(tmp_path / "d.npz")]) == 2
    one_error_line(capsys, "--save", "--load")
    assert list(tmp_path.iterdir()) == []


def test_argument_errors_are_one_line(capsys):
    assert control_cli.main([]) == 2
    one_error_line(capsys, "--config", "--load")
    assert control_cli.main(["--config", "x.toml", "--goals", "many"]) == 2
    one_error_line(capsys, "--goals", "'many'")


def test_ctrl_c_exits_130_with_one_line(cfg_file, capsys, monkeypatch):
    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(ctl, "train", interrupted)
    assert control_cli.main(["--config", str(cfg_file), *TINY]) == 130
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "interrupted" in err and "Traceback" not in err


# -- the animation's mark ----------------------------------------------------------------


def test_mark_gif_adds_a_comment_and_keeps_the_frames(tmp_path):
    from PIL import Image

    plain = _user_gif(tmp_path / "plain.gif")
    marked = tmp_path / "marked.gif"
    marked.write_bytes(control_cli.mark_gif(plain.read_bytes()))
    assert not control_cli.is_marked_gif(plain.read_bytes())
    assert control_cli.is_marked_gif(marked.read_bytes())
    with Image.open(plain) as a, Image.open(marked) as b:
        assert b.info["comment"] == control_cli.GIF_MARK and "comment" not in a.info
        assert a.n_frames == b.n_frames == 3
        for k in range(3):
            a.seek(k)
            b.seek(k)
            np.testing.assert_array_equal(np.asarray(a.convert("RGB")), np.asarray(b.convert("RGB")))


def test_mark_gif_finds_the_end_of_the_colour_table():
    # Hand-built headers: no global colour table (flag bit 0), and one of 2 ** (1 + 1) = 4 entries (12 bytes).
    screen = (8).to_bytes(2, "little") * 2
    block = b"\x21\xfe" + bytes([len(control_cli.GIF_MARK)]) + control_cli.GIF_MARK + b"\x00"
    bare = b"GIF87a" + screen + b"\x00\x00\x00" + b";"
    assert control_cli.mark_gif(bare) == b"GIF89a" + bare[6:13] + block + b";"
    table = b"GIF89a" + screen + b"\x81\x00\x00" + bytes(range(12)) + b";"
    assert control_cli.mark_gif(table) == table[:25] + block + b";"
    assert control_cli.is_marked_gif(control_cli.mark_gif(table)) and not control_cli.is_marked_gif(table)
    for junk in (b"", b"GIF89a", b"PNG\x00" * 10, table[:20]):
        assert not control_cli.is_marked_gif(junk)
    with pytest.raises(ValueError, match="not a GIF"):
        control_cli.mark_gif(b"\x89PNG\r\n\x1a\n" + bytes(20))


@pytest.mark.slow
def test_its_own_files_are_replaced_atomically(tmp_path, cfg_file, capsys):
    """An earlier controller and animation of the command are replaced; the
    new animation carries the mark, and no temporary file stays behind."""
    saved = ctl.Controller(small_cfg(), np.zeros((3, 27, 5), np.float32)).save(tmp_path / "ctl.npz")
    gif = tmp_path / "arm.gif"
    control_cli.write_gif(gif, lambda tmp: _user_gif(Path(tmp)))
    old_gif = gif.read_bytes()
    assert (
        control_cli.main(
            [
                "--config",
                str(cfg_file),
                *TINY,
                "--set",
                "experiment.restarts=1",
                "--goals",
                "3",
                "--save",
                str(saved),
                "--gif",
                str(gif),
                "--gif-goals",
                "1",
                "--gif-frames",
                "3",
            ]
        )
        == 0
    )
    capsys.readouterr()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [".lock", owned.LEDGER, "arm.gif", "ctl.npz", "ctl.toml"]
    )
    back = ctl.Controller.load(saved)
    assert back.cfg["env"]["max_steps"] == 10 and back.info["restarts"] == 1
    new_gif = gif.read_bytes()
    assert new_gif != old_gif and control_cli.is_marked_gif(new_gif)


def test_a_pose_task_prints_both_tolerances(tmp_path, capsys):
    cfg = C.load("puma560_pose")
    cfg["experiment"].update(restarts=2, episodes=2)
    cfg["env"]["max_steps"] = 20
    (tmp_path / "pose.toml").write_text(C.dumps(cfg))
    assert control_cli.main(["--config", str(tmp_path / "pose.toml"), "--goals", "3"]) == 0
    head = [line for line in capsys.readouterr().out.splitlines() if line.startswith("greedy policy")]
    assert len(head) == 1 and head[0].endswith("step limit 20, tolerance 0.02 and 0.2 rad:"), head
