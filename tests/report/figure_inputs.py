"""Small inputs the figure tests share: tiny configs, made-up learning curves,
an Axes on the Agg canvas, and a check that a figure writes a PNG."""

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from dmarl_jax import config as C

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def tiny_cfg(robot="planar_3link", **sections):
    raw = {
        "experiment": {"name": f"tiny_{robot}", "restarts": 3, "episodes": 6},
        "robot": {"name": robot},
        "env": {
            "max_steps": 30,
            "tolerance": 3.0,
            "goal": "annulus",
            "first_quadrant": True,
            "goal_r_low": 10.0 if robot == "planar_3link" else 22.0,
            "goal_r_high": 20.0 if robot == "planar_3link" else 36.0,
        },
        "actions": {"step": 0.05},
        "agent": {"epsilon": 0.1},
    }
    for k, v in sections.items():
        raw.setdefault(k, {}).update(v)
    if robot == "planar_3link":
        raw["env"]["goal_z"] = 0.0
    return C.validate(raw)


def fake_runs(R=4, K=12, seed=0):
    rng = np.random.default_rng(seed)
    success = rng.random((R, K)) < np.linspace(0.2, 1.0, K)
    steps = np.where(success, rng.integers(5, 60, (R, K)), 100)
    return success, steps


def save_png(fig, path):
    fig.savefig(path)
    data = path.read_bytes()
    assert data.startswith(PNG_MAGIC) and len(data) > 1000
    return path


def new_ax(projection=None):
    fig = Figure(figsize=(5, 4))
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot(projection=projection)
