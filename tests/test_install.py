"""The package as a user installs it: meta.json's git revision only for
this project's own checkout, and a wheel that installs and runs from any
folder (shipped configs by name, console scripts)."""

import importlib
import json
import os
import shutil
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import pytest

import dmarl_jax
from dmarl_jax import config as C
from dmarl_jax.engine import store

ROOT = Path(__file__).resolve().parents[1]
#: What a wheel is built from (pyproject's [project] and package data).
SOURCES = ("pyproject.toml", "README.md", "LICENSE", "dmarl_jax")
GIT_ID = ("-c", "user.name=test", "-c", "user.email=test@example.invalid", "-c", "commit.gpgsign=false")


def git(folder: Path, *args: str) -> str:
    env = {k: v for k, v in os.environ.items() if not k.startswith("GIT_")}
    return subprocess.run(
        ["git", "-C", str(folder), *GIT_ID, *args], check=True, capture_output=True, text=True, env=env
    ).stdout.strip()


def fake_package(folder: Path) -> Path:
    """A package folder ``dmarl_jax`` with an ``__init__.py`` in ``folder``."""
    package = folder / "dmarl_jax"
    package.mkdir(parents=True)
    (package / "__init__.py").write_text('__version__ = "0"\n')
    (package / "core.py").write_text("X = 1\n")
    return package


def new_repo(folder: Path) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    git(folder, "init", "-q")
    return folder


# -- the git revision --------------------------------------------------------------------


def test_git_revision_of_a_checkout_that_tracks_the_package(tmp_path):
    repo = new_repo(tmp_path / "checkout")
    package = fake_package(repo)
    git(repo, "add", "dmarl_jax")
    git(repo, "commit", "-q", "-m", "one")
    head = git(repo, "rev-parse", "HEAD")
    assert store.git_revision(package) == {"commit": head, "dirty": False}
    (repo / "notes.txt").write_text("untracked files do not count\n")
    assert store.git_revision(package) == {"commit": head, "dirty": False}
    (package / "core.py").write_text("X = 2\n")
    assert store.git_revision(package) == {"commit": head, "dirty": True}
    git(repo, "add", "dmarl_jax/core.py")  # staged, not committed: still dirty
    assert store.git_revision(package) == {"commit": head, "dirty": True}
    git(repo, "commit", "-q", "-m", "two")
    assert store.git_revision(package) == {"commit": git(repo, "rev-parse", "HEAD"), "dirty": False}


def test_no_revision_of_another_repository(tmp_path, monkeypatch):
    # A user's project, committed, with a virtual environment inside it.
    repo = new_repo(tmp_path / "project")
    (repo / "analysis.py").write_text("print(1)\n")
    git(repo, "add", "analysis.py")
    git(repo, "commit", "-q", "-m", "user's work")
    installed = fake_package(repo / ".venv" / "lib" / "python3" / "site-packages")
    assert store.git_revision(installed) is None
    git(repo, "add", "-f", ".venv")  # even a committed environment is not this project's checkout
    git(repo, "commit", "-q", "-m", "venv")
    assert store.git_revision(installed) is None
    # The package at the top of a repository that does not track it.
    other = new_repo(tmp_path / "other")
    (other / "README").write_text("x\n")
    git(other, "add", "README")
    git(other, "commit", "-q", "-m", "x")
    assert store.git_revision(fake_package(other)) is None
    # A checkout with no commit yet, and a folder in no repository.
    unborn = new_repo(tmp_path / "unborn")
    package = fake_package(unborn)
    git(unborn, "add", "dmarl_jax")
    assert store.git_revision(package) is None
    assert store.git_revision(fake_package(tmp_path / "plain")) is None
    # Git's variables naming another repository are not followed.
    monkeypatch.setenv("GIT_DIR", str(repo / ".git"))
    monkeypatch.setenv("GIT_WORK_TREE", str(repo))
    assert store.git_revision(tmp_path / "plain" / "dmarl_jax") is None


def test_no_revision_without_git(tmp_path, monkeypatch):
    repo = new_repo(tmp_path / "checkout")
    package = fake_package(repo)
    git(repo, "add", "dmarl_jax")
    git(repo, "commit", "-q", "-m", "one")
    monkeypatch.setenv("PATH", str(tmp_path / "no-bin"))
    assert store.git_revision(package) is None


def test_git_revision_of_this_checkout():
    try:
        tracked = git(ROOT, "ls-files", "--", "dmarl_jax/__init__.py")
    except (OSError, subprocess.CalledProcessError):
        tracked = ""
    if not tracked or Path(dmarl_jax.__file__).resolve().parent != ROOT / "dmarl_jax":
        pytest.skip("the package is not imported from a git checkout of this project")
    revision = store.git_revision()
    assert revision is not None and set(revision) == {"commit", "dirty"}
    assert revision["commit"] == git(ROOT, "rev-parse", "HEAD") and isinstance(revision["dirty"], bool)


# -- the wheel -----------------------------------------------------------------------------


def test_console_scripts_are_the_commands(monkeypatch, capsys):
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert set(scripts) == {"dmarl-sweep", "dmarl-control", "dmarl-plots", "dmarl-export"}
    for name, target in scripts.items():
        module, function = target.split(":")
        assert module == f"dmarl_jax.{name.removeprefix('dmarl-')}"
        entry = getattr(importlib.import_module(module), function)
        # What the script does: sys.exit(entry()), flags from sys.argv.
        monkeypatch.setattr(sys, "argv", [name, "--no-such-flag"])
        try:
            status = entry()
        except SystemExit as stop:
            status = stop.code
        assert status == 2, name
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1, err
    monkeypatch.setattr(sys, "argv", ["dmarl-sweep", "--list-configs"])
    assert importlib.import_module("dmarl_jax.sweep").console_main() == 0
    assert capsys.readouterr().out.split()[0] == C.shipped()[0]


def site_folders() -> list[str]:
    """This interpreter's site-packages folders, in import order."""
    return [p for p in sys.path if p and Path(p).name in ("site-packages", "dist-packages") and Path(p).is_dir()]


@pytest.mark.slow
def test_wheel_installs_and_runs_from_any_folder(tmp_path):
    """Builds the wheel offline from a copy of the sources (the installed
    setuptools, no build isolation: nothing is downloaded, and nothing is
    written into the checkout), installs it into a fresh virtual environment
    inside a user's git repository, and runs it from that repository.

    The fresh environment, in pytest's temporary folder outside the source
    tree, must not download its dependencies, nor see this checkout. It is
    made without pip and without ``--system-site-packages`` (the base
    interpreter need not have JAX, and where this environment is the base
    one, its editable install's ``.pth`` file would run); the wheel is
    installed into it with
    this environment's pip (``pip --python``), with no index. Only then a
    ``.pth`` file in it lists this environment's site-packages folders as
    plain folders: their packages (JAX and the rest) import from there, but
    no ``.pth`` file inside them runs, so the editable install's finder of
    this checkout is never installed, and the new environment's own
    site-packages, first on the path, gives dmarl_jax. Each command runs
    from a folder outside the checkout without PYTHONPATH, and the test
    checks that dmarl_jax and its configs are imported from the new
    environment.
    """
    major = int(metadata.version("setuptools").split(".")[0])
    assert major >= 77, "the build needs setuptools>=77 in this environment (pip install -e '.[test]')"
    src, wheels = tmp_path / "src", tmp_path / "wheels"
    src.mkdir()
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(ROOT / name, src / name)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME") and not k.startswith("GIT_")}
    env["JAX_PLATFORMS"] = "cpu"

    def run(cmd, cwd, timeout=120):
        p = subprocess.run(
            [str(c) for c in cmd],
            cwd=cwd,
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout,
            stdin=subprocess.DEVNULL,
            check=False,
        )
        assert p.returncode == 0, f"{cmd}: exit {p.returncode}\n{p.stdout[-2000:]}\n{p.stderr[-4000:]}"
        return p

    run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "-q",
            "-w",
            wheels,
            src,
        ],
        cwd=tmp_path,
    )
    (wheel,) = wheels.glob("dmarl_jax-*.whl")

    project = new_repo(tmp_path / "project")
    (project / "analysis.py").write_text("print(1)\n")
    git(project, "add", "analysis.py")
    git(project, "commit", "-q", "-m", "user's work")
    venv = project / ".venv"
    run([sys.executable, "-m", "venv", "--without-pip", venv], cwd=project)
    python = venv / "bin" / "python"
    run(
        [sys.executable, "-m", "pip", "--python", python, "install", "--no-deps", "--no-index", "-q", wheel],
        cwd=project,
    )
    site = run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], cwd=project)
    purelib = Path(site.stdout.strip())
    (purelib / "parent_environment.pth").write_text("".join(f"{p}\n" for p in site_folders()))

    where = run(
        [
            python,
            "-c",
            (
                "import json, sys, dmarl_jax; from dmarl_jax import config; "
                "print(json.dumps([dmarl_jax.__file__, str(config.shipped_folder()), sys.path]))"
            ),
        ],
        cwd=project,
    )
    module, configs, path = json.loads(where.stdout)
    assert Path(module).resolve().is_relative_to(venv.resolve()), module
    assert Path(configs).resolve() == (purelib / "dmarl_jax" / "configs").resolve()
    assert str(ROOT) not in [str(Path(p).resolve()) for p in path if p], path

    out = project / "out"
    p = run(
        [
            python,
            "-m",
            "dmarl_jax.sweep",
            "--config",
            "smoke",
            "--set",
            "experiment.restarts=2",
            "--out",
            out,
            "--quiet",
        ],
        cwd=project,
        timeout=300,
    )
    assert f"results written to {out}" in p.stdout
    loaded = store.load(out)  # every file checked against meta.json
    assert loaded["meta"]["complete"] is True
    assert loaded["arrays"]["smoke.steps"].shape[1] == 2
    assert (out / "summary.csv").is_file() and (out / "results.npz").is_file() and (out / "smoke.toml").is_file()
    environment = json.loads((out / "meta.json").read_text())["environment"]
    assert "git_revision" in environment and environment["git_revision"] is None

    listed = run([venv / "bin" / "dmarl-sweep", "--list-configs"], cwd=project)
    assert [line.split()[0] for line in listed.stdout.splitlines()] == C.shipped()
    for script in ("dmarl-control", "dmarl-plots", "dmarl-export"):
        assert "usage:" in run([venv / "bin" / script, "--help"], cwd=project).stdout
    loads = run(
        [python, "-c", "from dmarl_jax import config; print(config.load('paper_scara')['robot']['name'])"], cwd=project
    )
    assert loads.stdout.strip() == "scara"
    files = run(
        [
            python,
            "-c",
            (
                "from importlib import metadata; d = metadata.distribution('dmarl_jax'); "
                "print(d.metadata['License-Expression']); print(sorted(str(f) for f in d.files))"
            ),
        ],
        cwd=project,
    )
    assert files.stdout.splitlines()[0] == "MIT"
    assert "dmarl_jax/py.typed" in files.stdout and "licenses/LICENSE" in files.stdout

    # dmarl_jax.make, gymnax's wrappers, and Gymnasium's registration and checker, from the installed wheel.
    ecosystem = "\n".join(
        [
            "import jax, dmarl_jax",
            "from gymnax.wrappers.purerl import FlattenObservationWrapper, LogWrapper",
            "env, p = dmarl_jax.make('paper_scara', observation={'kind': 'continuous'})",
            "w = LogWrapper(FlattenObservationWrapper(env))",
            "obs, st = w.reset(jax.random.key(0), p)",
            "a = env.action_space(p).sample(jax.random.key(1))",
            "obs, st, r, term, trunc, info = w.step(jax.random.key(2), st, a, p)",
            "import gymnasium, dmarl_jax.interop.gymnasium_env",
            "from gymnasium.utils.env_checker import check_env",
            "e = gymnasium.make('dmarl_jax/paper_scara-v0')",
            "check_env(e.unwrapped)",
            "print(env.name, obs.shape[0], e.spec.id, dmarl_jax.__file__)",
        ]
    )
    p = run([python, "-W", "error", "-c", ecosystem], cwd=project, timeout=300)
    name, n_obs, env_id, module = p.stdout.split()
    assert (name, n_obs, env_id) == ("paper_scara", "17", "dmarl_jax/paper_scara-v0")
    assert Path(module).resolve().is_relative_to(venv.resolve())

    # Every Python example of the README, as a user pastes it, from the installed wheel.
    readme = (ROOT / "README.md").read_text()
    examples = [block.split("```", 1)[0] for block in readme.split("```python\n")[1:]]
    assert len(examples) >= 3
    for i, code in enumerate(examples):
        (project / f"readme_example_{i}.py").write_text(code)
        run([python, "-W", "error", project / f"readme_example_{i}.py"], cwd=project, timeout=300)
