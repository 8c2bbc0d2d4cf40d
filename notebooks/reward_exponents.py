# %% [markdown]
# # The reward exponent: eq. (4) and (5) on both robots
#
# The paper shapes its reward with one exponent $n$ and one scale $\beta$:
#
# $$r_\text{goal} = \frac{\beta}{1 + d^n} \quad (4) \qquad\qquad r_\text{step} = -\beta d^n - \epsilon \quad (5)$$
#
# with $d$ the distance of the end effector to the goal, eq. (4) on the step
# that reaches the goal and eq. (5) on every other step. It gives neither $n$
# nor $\beta$; the authors' SCARA code uses $10^8/(1+d^2)$ and
# $-10^{-4} d^5$ (times an elbow penalty). This notebook asks what these
# numbers do:
#
# 1. the shapes of eq. (4) and (5) for several $n$ and $\beta$;
# 2. a sweep over $n$ and eq. (5)'s $\beta$ on both robots, one compiled
#    program per robot, with episodes to convergence and 95% CIs;
# 3. the learning curve of each $n$;
# 4. $\beta$ as a common scale of both equations;
# 5. discrete ($-1, 0, 1$) against continuous rewards;
# 6. conclusions, written from the numbers computed above.
#
# Everything runs through `dmarl_jax` (the protocol configs of the main job,
# `engine.execute.run_experiment`, `report.metrics`, `report.curves`,
# `report.sweeps`, and `report.exponents` and `report.exponent_text` for
# this notebook's analysis and the text of its conclusions). The full
# notebook takes one to two minutes on a 2-core CPU;
# `DMARL_NOTEBOOK_QUICK=1` shrinks it to a smoke test (4 restarts x 20
# episodes), whose numbers mean nothing. Its source is the percent-format
# script `notebooks/reward_exponents.py`, from which
# `notebooks/build_notebook.py` writes this notebook.

# %%
import os
import time

import matplotlib.pyplot as plt
import numpy as np
from IPython.display import Markdown, display

from dmarl_jax import config as C
from dmarl_jax.engine import execute
from dmarl_jax.report import exponent_text, exponents, metrics
from dmarl_jax.report.curves import compare_learning_curves, convergence_by_value
from dmarl_jax.report.sweeps import sweep_heatmap, sweep_matrix

QUICK = os.environ.get("DMARL_NOTEBOOK_QUICK", "") not in ("", "0")
T_START = time.perf_counter()
if QUICK:  # the test suite's setting: it checks that every cell runs, not the statistics
    RESTARTS, EPISODES = 4, 20
    N_VALUES = [0.0, 2.0, 5.0]
    PLANAR_STEP_BETAS, SCARA_STEP_BETAS = [1.0, 10.0], [1e-4, 1e-3]
    COMMON_BETAS = [1.0, 2.0, 100.0]
else:  # the paper's protocol: 30 restarts x 100 episodes
    RESTARTS, EPISODES = 30, 100
    N_VALUES = [0.0, 0.5, 1.0, 2.0, 3.0, 5.0, 8.0]
    PLANAR_STEP_BETAS, SCARA_STEP_BETAS = [0.1, 1.0, 10.0], [1e-5, 1e-4, 1e-3]
    COMMON_BETAS = [0.01, 0.5, 1.0, 2.0, 100.0]
N_SHAPES = [0.5, 1.0, 2.0, 3.0, 5.0]
HEAD = metrics.DEFAULT_DEFINITION
plt.rcParams.update({"figure.dpi": 72, "savefig.dpi": 72})

# The main job's protocols (docs/paper_setup.md), at this notebook's size.
base = {}
for robot, file in [("planar", "paper_planar.toml"), ("scara", "paper_scara.toml")]:
    cfg = C.load(C.shipped_path(file))
    cfg = C.set_value(cfg, "experiment.restarts", RESTARTS)
    base[robot] = C.set_value(cfg, "experiment.episodes", EPISODES)
print(f"QUICK={QUICK}: {RESTARTS} restarts x {EPISODES} episodes per setting; n in {N_VALUES}")
for robot, cfg in base.items():
    rw = cfg["reward"]
    keys = ["kind", "beta", "n", "goal_beta", "goal_n", "step_beta", "step_n"]
    print(f"{robot:>6} protocol: " + ", ".join(f"{k}={rw[k]}" for k in keys) + f", tolerance={cfg['env']['tolerance']}")

# %% [markdown]
# ## 1. The shapes of eq. (4) and (5)
#
# The library's own reward functions (`dmarl_jax.core.rewards`), vmapped over $n$.
# An episode ends as soon as $d \le$ tolerance, so eq. (4) is only ever
# evaluated on $[0, \text{tol}]$; eq. (5) sees every distance in the workspace
# (up to about 23 on the planar arm and 40 on the SCARA).

# %%
rp = C.params(base["planar"]).env.reward  # beta = 1, epsilon = 0
tol = base["planar"]["env"]["tolerance"]
d_goal = np.linspace(0.0, 1.5 * tol, 151)
d_far = np.geomspace(0.1, 40.0, 200)
goal = exponents.goal_curves(rp, d_goal, N_SHAPES)
pun = exponents.punishment_curves(rp, d_far, N_SHAPES)

fig, axes = plt.subplots(1, 3, figsize=(15, 4), layout="constrained")
for i, n in enumerate(N_SHAPES):
    axes[0].plot(d_goal, goal[i], label=f"n = {n:g}")
    axes[1].loglog(d_far, -pun[i], label=f"n = {n:g}")
axes[0].axvspan(tol, 1.5 * tol, color="gray", alpha=0.15, label="never seen (d > tol)")
axes[0].set(xlabel="distance d", ylabel=r"eq. (4) / $\beta$", title=r"goal reward $\beta/(1+d^n)$, $\beta=1$")
axes[1].set(xlabel="distance d", ylabel=r"$-$eq. (5) / $\beta$", title=r"step punishment $\beta d^n$ (log-log)")
for ax in axes[:2]:
    ax.legend(fontsize="small")

# How many steps of punishment one goal bonus is worth, per protocol and eq. (5) beta.
d_mid = np.linspace(1.0, 40.0, 200)
BONUS_D = 10.0
bonus = {}  # {(robot, eq. (5) beta): goal bonus / one step's punishment at d = BONUS_D}
for robot, betas in [("planar", PLANAR_STEP_BETAS), ("scara", SCARA_STEP_BETAS)]:
    p, robot_tol = C.params(base[robot]).env.reward, base[robot]["env"]["tolerance"]
    for b in betas:
        axes[2].semilogy(
            d_mid,
            exponents.bonus_per_step(p, robot_tol, d_mid, step_beta=b),
            ls="-" if robot == "planar" else "--",
            label=f"{robot}, eq. (5) beta {b:g}",
        )
        bonus[robot, b] = float(exponents.bonus_per_step(p, robot_tol, BONUS_D, step_beta=b))
axes[2].axhline(1.0, color="black", lw=0.8)
axes[2].set(
    xlabel="distance d",
    ylabel="goal bonus / one step's punishment",
    title="steps of punishment one goal bonus outweighs",
)
axes[2].legend(fontsize="x-small")
plt.show()

GOAL_RANGE = exponents.goal_range(rp, tol, N_SHAPES)
GROWTH = exponents.punishment_growth(rp, N_SHAPES, near=2.0, far=20.0)
print(
    f"eq. (4) on [0, tol = {tol:g}]: from {GOAL_RANGE[0]:.3f} beta to {GOAL_RANGE[1]:.3f} beta "
    f"for every n in {N_SHAPES}"
)
for n, g in zip(N_SHAPES, GROWTH):
    print(f"  n = {n:g}: eq. (5) at d = 20 is {g:.3g} x eq. (5) at d = 2")
for (robot, b), r in bonus.items():
    print(f"  {robot:>6}, eq. (5) beta {b:g}: one goal bonus = {r:.3g} steps of punishment at d = {BONUS_D:g}")

# %% [markdown]
# ## 2. A sweep over n and eq. (5)'s beta on both robots
#
# Each robot keeps its protocol and changes only the reward: $n$ in both
# equations, and eq. (5)'s $\beta$, i.e. the weight of the step punishments
# against the goal bonus (eq. (4)'s $\beta$ stays 1 on the planar arm and
# $10^8$ on the SCARA, whose elbow penalty also stays). Every value swept is a
# traced parameter, so `execute.run_experiment` runs all settings x restarts
# of a robot in lockstep as **one** compiled, vmapped program.
#
# Episodes to convergence use the headline definition (`sustained_success`,
# docs/convergence.md). Two summaries: the mean over the runs that converged, with its
# bootstrap 95% CI, and the *censored* mean, where a run that never converged
# counts as the number of episodes: one figure that penalises both slow and
# failed runs, also with a bootstrap 95% CI.

# %%
sweep_cfg = {
    "planar": C.validate(
        {**base["planar"], "sweep": {"grid": {"reward.n": N_VALUES, "reward.step_beta": PLANAR_STEP_BETAS}}}
    ),
    # The SCARA protocol splits n between the equations; one n for both here.
    "scara": C.validate(
        {
            **C.set_value(C.set_value(base["scara"], "reward.goal_n", None), "reward.step_n", None),
            "sweep": {"grid": {"reward.n": N_VALUES, "reward.step_beta": SCARA_STEP_BETAS}},
        }
    ),
}
PROTOCOL_STEP_BETA = {"planar": 1.0, "scara": 1e-4}
sweep, stats = {}, {}
for robot, cfg in sweep_cfg.items():
    res = sweep[robot] = execute.run_experiment(cfg)
    stats[robot] = exponents.summaries(res, HEAD)
    print(
        f"{robot:>6}: {len(res.overrides)} settings x {RESTARTS} restarts = {len(res.overrides) * RESTARTS} runs; "
        f"compile {res.compile_s:.1f} s, run {res.run_s:.1f} s ({res.run_steps / res.run_s:.3g} steps/s)"
    )
for robot, res in sweep.items():
    print(f"\n{robot}: episodes to convergence ({HEAD})")
    print(
        exponents.convergence_table(
            {
                "n": [f"{ov['reward.n']:g}" for ov in res.overrides],
                "step beta": [f"{ov['reward.step_beta']:g}" for ov in res.overrides],
            },
            stats[robot],
        )
    )

# %%
fig, axes = plt.subplots(2, 2, figsize=(14, 9), layout="constrained")
for col, (robot, res) in enumerate(sweep.items()):
    betas = list(dict.fromkeys(ov["reward.step_beta"] for ov in res.overrides))
    for k, b in enumerate(betas):
        idx = [i for i, ov in enumerate(res.overrides) if ov["reward.step_beta"] == b]
        convergence_by_value(
            axes[0, col],
            [res.overrides[i]["reward.n"] for i in idx],
            [stats[robot][i] for i in idx],
            label=f"eq. (5) beta {b:g}",
            offset=0.08 * (k - 1),
        )
    axes[0, col].set(xlabel="n", title=f"{robot}: mean over converged runs (labels: fraction converged)")
    axes[0, col].legend(fontsize="small")
    vals, xs, ys = sweep_matrix(stats[robot], res.overrides, "reward.n", "reward.step_beta")
    sweep_heatmap(
        axes[1, col],
        vals,
        xs,
        ys,
        xlabel="n",
        ylabel="eq. (5) beta",
        label=f"censored mean (never = {EPISODES})",
        title=f"{robot}: censored mean episodes to convergence",
    )
plt.show()

# %% [markdown]
# ## 3. Learning curves for each n
#
# Mean steps per episode over the restarts (band: 95% CI of the mean), at each
# robot's protocol value of eq. (5)'s $\beta$.

# %%
fig, axes = plt.subplots(1, 2, figsize=(14, 4.5), layout="constrained")
at_protocol = {
    robot: [i for i, ov in enumerate(res.overrides) if ov["reward.step_beta"] == PROTOCOL_STEP_BETA[robot]]
    for robot, res in sweep.items()
}
for ax, (robot, res) in zip(axes, sweep.items()):
    curves = {f"n = {res.overrides[i]['reward.n']:g}": res.arrays["steps"][i] for i in at_protocol[robot]}
    compare_learning_curves(
        ax,
        curves,
        max_steps=base[robot]["env"]["max_steps"],
        band=len(curves) <= 4,
        title=f"{robot}, eq. (5) beta {PROTOCOL_STEP_BETA[robot]:g}",
    )
plt.show()
last = max(1, EPISODES // 5)
for robot, res in sweep.items():
    print(
        f"{robot}: mean steps over the last {last} episodes, by n:",
        ", ".join(
            f"n={res.overrides[i]['reward.n']:g}: {res.arrays['steps'][i][:, -last:].mean():.0f}"
            for i in at_protocol[robot]
        ),
    )

# %% [markdown]
# ## 4. beta as a common scale
#
# With $q_\text{init} = 0$ and one $\beta$ in both equations, every reward,
# every TD error and every Q value is multiplied by $\beta$: in exact arithmetic
# the argmax, hence every action and every run, would be the same for any
# $\beta > 0$. To see it, this cell runs the planar protocol for several
# $\beta$ with the *same* keys, as one batch
# (`report.exponents.common_scale_runs`); the keys are the main job's, so
# $\beta = 1$ here is exactly the main job's planar run. In float32 the
# rounding differs with $\beta$, and a learning run amplifies any difference,
# so a run that does diverge goes on like a run with another seed.

# %%
scale = exponents.common_scale_runs(base["planar"], COMMON_BETAS)
ref = COMMON_BETAS.index(1.0)
common_stats = [exponents.censored_summary(scale.success[i], scale.steps[i], HEAD) for i in range(len(COMMON_BETAS))]
diverged = exponents.divergence(scale.steps, ref)
for b, s, (same, first) in zip(COMMON_BETAS, common_stats, diverged):
    print(
        f"beta = {b:>6g}: mean {s['mean']:5.1f}, censored mean {exponent_text.ci_text(s)}, "
        f"converged {s['converged']:.2f}; runs step-for-step identical to beta = 1: {same}/{RESTARTS}"
        + (f" (the others first differ at episode(s) {first})" if first else "")
    )

# %% [markdown]
# ## 5. Discrete against continuous rewards
#
# The paper's conclusion: continuous rewards make "tractable some learning
# problems in which a classical RL with discrete rewards (-1, 0, 1) does not
# work". Per robot, the protocol's continuous reward against two discrete
# ones: $+1$ at the goal and $-1$ on the step that hits the limit, with $0$ or
# $-1$ on every other step. The SCARA's protocol reward (`authors`) also
# requires the elbow angle to be $\ge 0$ at the goal, which a discrete reward
# cannot express, so the SCARA also gets the plain eq. (4)/(5) reward with the
# authors' constants and no elbow rule: that is the like-for-like comparison
# (same success test as the discrete rewards).

# %%
DISCRETE = [
    {"reward.kind": "discrete", "reward.step_value": 0.0},
    {"reward.kind": "discrete", "reward.step_value": -1.0},
]
kinds_cfg = {
    "planar": C.validate({**base["planar"], "sweep": {"settings": [{"reward.kind": "continuous"}, *DISCRETE]}}),
    "scara": C.validate(
        {**base["scara"], "sweep": {"settings": [{"reward.kind": "authors"}, {"reward.kind": "continuous"}, *DISCRETE]}}
    ),
}
kinds, kind_stats, kind_labels = {}, {}, {}
for robot, cfg in kinds_cfg.items():
    res = kinds[robot] = execute.run_experiment(cfg)
    kind_stats[robot] = exponents.summaries(res, HEAD)
    kind_labels[robot] = [exponent_text.kind_label(ov) for ov in res.overrides]
    print(f"\n{robot} ({res.compile_s:.1f} s compile, {res.run_s:.1f} s run)")
    print(exponents.convergence_table({"reward": kind_labels[robot]}, kind_stats[robot], success=True))

fig, axes = plt.subplots(1, 2, figsize=(14, 4.5), layout="constrained")
for ax, (robot, res) in zip(axes, kinds.items()):
    compare_learning_curves(
        ax,
        dict(zip(kind_labels[robot], res.arrays["steps"])),
        max_steps=base[robot]["env"]["max_steps"],
        title=f"{robot}: reward kinds",
    )
plt.show()

# %% [markdown]
# ## 6. Conclusions
#
# Written by the cell below from the numbers above (rerun the notebook and the
# text follows the new numbers). "Detectable" means disjoint 95% CIs of the
# censored mean: a conservative reading, not a formal test, and with several
# settings compared some disjoint pairs can arise by chance.

# %%
paragraphs = [exponent_text.quick_note(RESTARTS, EPISODES)] if QUICK else []
paragraphs.append(exponent_text.shapes_paragraph(*GOAL_RANGE, N_SHAPES, GROWTH))
paragraphs.append(
    exponent_text.bonus_paragraph({robot: bonus[robot, PROTOCOL_STEP_BETA[robot]] for robot in base}, BONUS_D)
)
protocol = {
    robot: exponents.setting_index(res.overrides, {"reward.n": 2.0, "reward.step_beta": PROTOCOL_STEP_BETA[robot]})
    for robot, res in sweep.items()
}
for robot, res in sweep.items():
    paragraphs.append(exponent_text.sweep_paragraph(robot, stats[robot], res.overrides, protocol[robot], RESTARTS))
paragraphs.append(exponent_text.common_beta_paragraph(COMMON_BETAS, common_stats, diverged, RESTARTS))
paragraphs.append(
    exponent_text.noise_paragraph(
        "the planar protocol (n = 2, beta = 1)",
        {
            "section 2": stats["planar"][protocol["planar"]],
            "section 4, with the main job's keys": common_stats[ref],
            "section 5": kind_stats["planar"][kind_labels["planar"].index("continuous eq. (4)/(5)")],
        },
        RESTARTS,
    )
)
for robot in kinds:
    paragraphs.append(exponent_text.kinds_paragraph(robot, kind_labels[robot], kind_stats[robot]))
display(Markdown("\n\n".join(paragraphs)))
print(f"notebook ran in {time.perf_counter() - T_START:.0f} s (QUICK={QUICK})")
