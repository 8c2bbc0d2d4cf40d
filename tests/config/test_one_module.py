"""A reward kind (and a learner) is one module: a copy of a shipped module
under a new name, with only the name inside it changed, added to a copy
of the package, is a kind the config accepts, with the same keys, checks
and numbers as the original, and no other file touched."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import dmarl_jax

PACKAGE = Path(dmarl_jax.__file__).parent
#: (folder in the package, module copied, its value's name line, the new name)
COPIES = (
    ("core/rewards", "authors", 'name="authors"', "authors_copy"),
    ("agents/learners", "lenient", 'name="lenient"', "lenient_copy"),
)

SCRIPT = r"""
import json, sys
import numpy as np, jax
import dmarl_jax
from dmarl_jax import config as C
from dmarl_jax.config import numerics
from dmarl_jax.train import make_train
base, copies = json.loads(sys.argv[1]), json.loads(sys.argv[2])
out = {"file": dmarl_jax.__file__}
for section_key, original, copy in copies:
    section, key = section_key.split(".")
    runs = {}
    for name in (original, copy):
        raw = json.loads(json.dumps(base))
        raw.setdefault(section, {})[key] = name
        cfg = C.validate(raw)
        res = make_train(C.train_spec(cfg, return_q=True))(jax.random.key(3), C.params(cfg))
        runs[name] = ({k: np.asarray(v).tolist() for k, v in res._asdict().items()},
                      float(numerics.q_value_bound(cfg)), {k: v for k, v in cfg[section].items() if k != key})
    out[copy] = {"same": runs[original] == runs[copy], "successes": sum(runs[copy][0]["success"]),
                 "q": sum(map(abs, np.ravel(runs[copy][0]["q_tables"]).tolist()))}
    # Named anywhere a name list is asked for.
    out[copy]["listed"] = copy in C.SCHEMA[section][key].choices
print(json.dumps(out))
"""


@pytest.mark.slow
def test_a_copied_module_is_a_new_value_with_the_same_numbers(tmp_path):
    shutil.copytree(PACKAGE, tmp_path / "dmarl_jax", ignore=shutil.ignore_patterns("__pycache__"))
    for folder, original, name_line, copy in COPIES:
        text = (PACKAGE / folder / f"{original}.py").read_text()
        assert text.count(name_line) == 1
        (tmp_path / "dmarl_jax" / folder / f"{copy}.py").write_text(text.replace(name_line, f'name="{copy}"'))
    base = {
        "experiment": {"episodes": 6},
        "robot": {"name": "scara"},
        "env": {
            "max_steps": 40,
            "tolerance": 4.0,
            "goal": "annulus",
            "goal_r_low": 20.0,
            "goal_r_high": 30.0,
            "first_quadrant": True,
        },
        "actions": {"step": 0.2},
        "agent": {"epsilon": 0.2, "learner": "q_learning"},
        "reward": {"kind": "continuous", "goal_beta": 100.0, "step_beta": 0.01},
    }
    copies = [
        ("reward.kind" if folder == "core/rewards" else "agent.learner", original, copy)
        for folder, original, _, copy in COPIES
    ]
    env = {**os.environ, "PYTHONPATH": str(tmp_path), "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, json.dumps(base), json.dumps(copies)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert Path(out["file"]).resolve().is_relative_to(tmp_path.resolve())
    for *_, copy in COPIES:
        assert out[copy]["listed"] and out[copy]["same"] and out[copy]["q"] > 0, out
    assert not list(PACKAGE.rglob("*_copy.py"))  # the package itself is untouched
