"""The shipped protocols: the searched and tuned ones solve their paper
protocol's task (the docs' claim), and authors_scara differs from
paper_scara in exactly the two MATLAB semantics."""

from pathlib import Path

import pytest

from dmarl_jax import config as C
from dmarl_jax.sweep import DEFAULT_CONFIGS

CONFIGS = Path(__file__).resolve().parents[2] / "configs"

#: The keys that make the task: the robot, the goals and their
#: distribution, the tolerance, the step limit, the start pose, the action
#: increments, the number of episodes, the convergence definition.
TASK_SECTIONS = ("robot", "env")
TASK_KEYS = ("experiment.episodes", "actions.increments", "metrics.definition")
#: On the SCARA the authors' reward kind is part of the task: it decides
#: what counts as reaching the goal (the elbow condition).
SCARA_TASK_KEYS = ("reward.kind", "reward.elbow_joint", "reward.elbow_offset", "reward.elbow_gain")
#: The step-size limit of the search: the largest increment times the
#: step, per joint.
MAX_RAD_PER_STEP = 0.05


def flat(cfg: dict) -> dict:
    return {f"{s}.{k}": v for s, sec in cfg.items() if isinstance(sec, dict) for k, v in sec.items()}


@pytest.mark.parametrize(
    "best, paper, extra",
    [
        ("best_planar.toml", "paper_planar.toml", ()),
        ("best_scara.toml", "paper_scara.toml", SCARA_TASK_KEYS),
        ("puma560_tuned.toml", "puma560.toml", ("reward.kind",)),
    ],
)
def test_best_protocols_solve_the_paper_task(best, paper, extra):
    b, p = flat(C.load(CONFIGS / best)), flat(C.load(CONFIGS / paper))
    task = [k for k in p if k.split(".")[0] in TASK_SECTIONS] + list(TASK_KEYS) + list(extra)
    differ = {k: (p[k], b[k]) for k in task if b[k] != p[k]}
    assert not differ, f"{best} changes the task of {paper}: {differ}"
    step = b["actions.step"]
    steps = step if isinstance(step, list) else [step]
    assert max(abs(i) for i in b["actions.increments"]) * max(steps) <= MAX_RAD_PER_STEP


def test_authors_scara_is_paper_scara_with_the_matlab_semantics():
    a = flat(C.load(CONFIGS / "authors_scara.toml"))
    p = flat(C.load(CONFIGS / "paper_scara.toml"))
    differ = {k for k in p if a[k] != p[k]}
    assert differ == {"experiment.name", "agent.tie_break", "agent.bootstrap_terminal"}
    assert (a["agent.tie_break"], a["agent.bootstrap_terminal"]) == ("first", True)
    assert (p["agent.tie_break"], p["agent.bootstrap_terminal"]) == ("random", False)


def test_main_job_runs_the_five_protocols_at_1000_restarts():
    for name in DEFAULT_CONFIGS:
        assert C.load(C.shipped_path(name))["experiment"]["restarts"] == 1000
    assert {
        "paper_planar.toml",
        "paper_scara.toml",
        "authors_scara.toml",
        "best_planar.toml",
        "best_scara.toml",
    } == set(DEFAULT_CONFIGS)
