"""Builds notebooks/reward_exponents.ipynb from the cell sources below.

    python notebooks/build_notebook.py            # write the notebook, no outputs
    python notebooks/build_notebook.py --execute  # write it with its outputs (about 1-2 min)

The notebook is generated so that its code lives in one reviewable Python
file; edit the cells here, not in the .ipynb.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

HERE = Path(__file__).resolve().parent
TARGET = HERE / "reward_exponents.ipynb"

CELLS: list[tuple[str, str]] = []


def md(text: str):
    CELLS.append(("md", text.strip("\n")))


def code(text: str):
    CELLS.append(("code", text.strip("\n")))


md(r"""
# The reward exponent: eq. (4) and (5) on both robots

The paper shapes its reward with one exponent $n$ and one scale $\beta$:

$$r_\text{goal} = \frac{\beta}{1 + d^n} \quad (4) \qquad\qquad r_\text{step} = -\beta d^n - \epsilon \quad (5)$$

with $d$ the distance of the end effector to the goal, eq. (4) on the step
that reaches the goal and eq. (5) on every other step. It gives neither $n$
nor $\beta$; the authors' SCARA code uses $10^8/(1+d^2)$ and
$-10^{-4} d^5$ (times an elbow penalty). This notebook asks what these
numbers do:

1. the shapes of eq. (4) and (5) for several $n$ and $\beta$;
2. a sweep over $n$ and eq. (5)'s $\beta$ on both robots, one compiled
   program per robot, with episodes to convergence and 95% CIs;
3. the learning curve of each $n$;
4. $\beta$ as a common scale of both equations;
5. discrete ($-1, 0, 1$) against continuous rewards;
6. conclusions, written from the numbers computed above.

Everything runs through `dmarl_jax` (the protocol configs of the main job,
`engine.execute.run_experiment`, `report.metrics`, `report.curves`,
`report.sweeps`). The full notebook takes one to two minutes on a 2-core
CPU; `DMARL_NOTEBOOK_QUICK=1` shrinks it to a smoke test (4 restarts x 20
episodes), whose numbers mean nothing.
""")

code(r"""
import os
import time

import numpy as np
import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
from IPython.display import Markdown, display

from dmarl_jax import config as C, train
from dmarl_jax.core import rewards
from dmarl_jax.engine import execute, plan
from dmarl_jax.report import metrics
from dmarl_jax.report.curves import compare_learning_curves, convergence_by_value
from dmarl_jax.report.sweeps import sweep_heatmap, sweep_matrix
from dmarl_jax.sweep import builtin_config_path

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
    cfg = C.load(builtin_config_path(file))
    cfg = C.set_value(cfg, "experiment.restarts", RESTARTS)
    base[robot] = C.set_value(cfg, "experiment.episodes", EPISODES)
print(f"QUICK={QUICK}: {RESTARTS} restarts x {EPISODES} episodes per setting; n in {N_VALUES}")
for robot, cfg in base.items():
    rw = cfg["reward"]
    print(f"{robot:>6} protocol: kind={rw['kind']}, beta={rw['beta']}, n={rw['n']}, "
          f"goal_beta={rw['goal_beta']}, goal_n={rw['goal_n']}, step_beta={rw['step_beta']}, "
          f"step_n={rw['step_n']}, tolerance={cfg['env']['tolerance']}")
""")

md(r"""
## 1. The shapes of eq. (4) and (5)

The library's own reward functions (`dmarl_jax.core.rewards`), vmapped over $n$.
An episode ends as soon as $d \le$ tolerance, so eq. (4) is only ever
evaluated on $[0, \text{tol}]$; eq. (5) sees every distance in the workspace
(up to about 23 on the planar arm and 40 on the SCARA).
""")

code(r"""
rp = C.params(base["planar"]).env.reward  # beta = 1, epsilon = 0
tol = base["planar"]["env"]["tolerance"]
ns = jnp.asarray(N_SHAPES, jnp.float32)
d_goal = jnp.linspace(0.0, 1.5 * tol, 151)
d_far = jnp.geomspace(0.1, 40.0, 200)
goal = np.asarray(jax.vmap(lambda n: rewards.goal_reward(d_goal, rp._replace(goal_n=n)))(ns))
pun = np.asarray(jax.vmap(lambda n: rewards.punishment(d_far, rp._replace(step_n=n)))(ns))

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
d_mid = jnp.linspace(1.0, 40.0, 200)
ratio_rows = []
for robot, betas in [("planar", PLANAR_STEP_BETAS), ("scara", SCARA_STEP_BETAS)]:
    p = C.params(base[robot]).env.reward
    for b in betas:
        q = p._replace(step_beta=jnp.float32(b))
        ratio = rewards.goal_reward(jnp.float32(tol), q) / -rewards.punishment(d_mid, q)
        axes[2].semilogy(d_mid, ratio, ls="-" if robot == "planar" else "--",
                         label=f"{robot}, eq. (5) beta {b:g}")
        ratio_rows.append((robot, b, float(ratio[np.searchsorted(d_mid, 10.0)])))
axes[2].axhline(1.0, color="black", lw=0.8)
axes[2].set(xlabel="distance d", ylabel="goal bonus / one step's punishment",
            title="steps of punishment one goal bonus outweighs")
axes[2].legend(fontsize="x-small")
plt.show()

goal_in_tol = goal[:, np.asarray(d_goal) <= tol]
GOAL_RANGE = (float(goal_in_tol.min()), float(goal_in_tol.max()))
print(f"eq. (4) on [0, tol = {tol:g}]: from {GOAL_RANGE[0]:.3f} beta to {GOAL_RANGE[1]:.3f} beta for every n in {N_SHAPES}")
for n in N_SHAPES:
    print(f"  n = {n:g}: eq. (5) at d = 20 is {20.0 ** n / 2.0 ** n:.3g} x eq. (5) at d = 2")
for robot, b, r in ratio_rows:
    print(f"  {robot:>6}, eq. (5) beta {b:g}: one goal bonus = {r:.3g} steps of punishment at d = 10")
""")

md(r"""
## 2. A sweep over n and eq. (5)'s beta on both robots

Each robot keeps its protocol and changes only the reward: $n$ in both
equations, and eq. (5)'s $\beta$, i.e. the weight of the step punishments
against the goal bonus (eq. (4)'s $\beta$ stays 1 on the planar arm and
$10^8$ on the SCARA, whose elbow penalty also stays). Every value swept is a
traced parameter, so `execute.run_experiment` runs all settings x restarts
of a robot in lockstep as **one** compiled, vmapped program.

Episodes to convergence use the headline definition (`sustained_success`,
docs/convergence.md). Two summaries: the mean over the runs that converged, with its
bootstrap 95% CI, and the *censored* mean, where a run that never converged
counts as the number of episodes: one figure that penalises both slow and
failed runs, also with a bootstrap 95% CI.
""")

code(r"""
sweep_cfg = {
    "planar": C.validate({**base["planar"], "sweep": {"grid": {
        "reward.n": N_VALUES, "reward.step_beta": PLANAR_STEP_BETAS}}}),
    # The SCARA protocol splits n between the equations; one n for both here.
    "scara": C.validate({**C.set_value(C.set_value(base["scara"], "reward.goal_n", None), "reward.step_n", None),
                         "sweep": {"grid": {"reward.n": N_VALUES, "reward.step_beta": SCARA_STEP_BETAS}}}),
}
PROTOCOL_STEP_BETA = {"planar": 1.0, "scara": 1e-4}
sweep = {}
for robot, cfg in sweep_cfg.items():
    res = execute.run_experiment(cfg)
    sweep[robot] = res
    print(f"{robot:>6}: {len(res.overrides)} settings x {RESTARTS} restarts = {len(res.overrides) * RESTARTS} runs; "
          f"compile {res.compile_s:.1f} s, run {res.run_s:.1f} s ({res.run_steps / res.run_s:.3g} steps/s)")


def censored_stats(succ, steps):
    # metrics.summarize of [R, K] runs, plus a bootstrap CI of the censored mean (never = K).
    e = metrics.episodes_to_convergence(succ, steps, HEAD)
    cens = np.where(e >= 0, e, succ.shape[-1]).astype(float)
    s = metrics.summarize(succ, steps, HEAD)
    s["cens_low"], s["cens_high"] = metrics.bootstrap_ci(cens)
    return s


stats = {robot: [censored_stats(res.arrays["success"][i], res.arrays["steps"][i]) for i in range(len(res.overrides))]
         for robot, res in sweep.items()}
for robot, res in sweep.items():
    print(f"\n{robot}: episodes to convergence ({HEAD})")
    print(f"{'n':>5} {'step beta':>9} {'conv.':>6} {'mean':>6} {'95% CI':>14} {'censored':>9} {'95% CI':>14}")
    for ov, s in zip(res.overrides, stats[robot]):
        print(f"{ov['reward.n']:>5g} {ov['reward.step_beta']:>9g} {s['converged']:>6.2f} {s['mean']:>6.1f} "
              f"{'[%5.1f, %5.1f]' % (s['ci_low'], s['ci_high']):>14} {s['mean_censored']:>9.1f} "
              f"{'[%5.1f, %5.1f]' % (s['cens_low'], s['cens_high']):>14}")
""")

code(r"""
fig, axes = plt.subplots(2, 2, figsize=(14, 9), layout="constrained")
for col, (robot, res) in enumerate(sweep.items()):
    betas = list(dict.fromkeys(ov["reward.step_beta"] for ov in res.overrides))
    for k, b in enumerate(betas):
        idx = [i for i, ov in enumerate(res.overrides) if ov["reward.step_beta"] == b]
        convergence_by_value(axes[0, col], [res.overrides[i]["reward.n"] for i in idx],
                             [stats[robot][i] for i in idx], label=f"eq. (5) beta {b:g}",
                             offset=0.08 * (k - 1))
    axes[0, col].set(xlabel="n", title=f"{robot}: mean over converged runs (labels: fraction converged)")
    axes[0, col].legend(fontsize="small")
    vals, xs, ys = sweep_matrix(stats[robot], res.overrides, "reward.n", "reward.step_beta")
    sweep_heatmap(axes[1, col], vals, xs, ys, xlabel="n", ylabel="eq. (5) beta",
                  label=f"censored mean (never = {EPISODES})", title=f"{robot}: censored mean episodes to convergence")
plt.show()
""")

md(r"""
## 3. Learning curves for each n

Mean steps per episode over the restarts (band: 95% CI of the mean), at each
robot's protocol value of eq. (5)'s $\beta$.
""")

code(r"""
fig, axes = plt.subplots(1, 2, figsize=(14, 4.5), layout="constrained")
for ax, (robot, res) in zip(axes, sweep.items()):
    curves = {f"n = {ov['reward.n']:g}": res.arrays["steps"][i] for i, ov in enumerate(res.overrides)
              if ov["reward.step_beta"] == PROTOCOL_STEP_BETA[robot]}
    compare_learning_curves(ax, curves, max_steps=base[robot]["env"]["max_steps"], band=len(curves) <= 4,
                            title=f"{robot}, eq. (5) beta {PROTOCOL_STEP_BETA[robot]:g}")
plt.show()
last = max(1, EPISODES // 5)
for robot, res in sweep.items():
    print(f"{robot}: mean steps over the last {last} episodes, by n:",
          ", ".join(f"n={ov['reward.n']:g}: {res.arrays['steps'][i][:, -last:].mean():.0f}"
                    for i, ov in enumerate(res.overrides) if ov["reward.step_beta"] == PROTOCOL_STEP_BETA[robot]))
""")

md(r"""
## 4. beta as a common scale

With $q_\text{init} = 0$ and one $\beta$ in both equations, every reward,
every TD error and every Q value is multiplied by $\beta$: in exact arithmetic
the argmax, hence every action and every run, would be the same for any
$\beta > 0$. To see it, this cell runs the planar protocol for several
$\beta$ with the *same* keys, one batch through the library's lower-level
API (`plan.stack_params`, `plan.run_keys`, `train.make_train_batch`);
the keys are the main job's, so $\beta = 1$ here is exactly the main job's
planar run. In float32 the rounding differs with $\beta$, and a learning run
amplifies any difference, so a run that does diverge goes on like a run
with another seed.
""")

code(r"""
from dmarl_jax.config import grids

pcfg = base["planar"]
spec = C.train_spec(pcfg)
params = plan.stack_params([C.params(C.set_value(pcfg, "reward.beta", b)) for b in COMMON_BETAS], RESTARTS)
keys = plan.run_keys(pcfg["experiment"]["seed"], [grids.setting_id({})] * len(COMMON_BETAS), RESTARTS)
out = jax.block_until_ready(jax.jit(train.make_train_batch(spec))(keys, params))  # [len(COMMON_BETAS) * R] runs
c_steps = np.asarray(out.steps).reshape(len(COMMON_BETAS), RESTARTS, -1)
c_succ = np.asarray(out.success).reshape(len(COMMON_BETAS), RESTARTS, -1)
ref = COMMON_BETAS.index(1.0)
common_stats = [censored_stats(c_succ[i], c_steps[i]) for i in range(len(COMMON_BETAS))]
n_identical = []
for i, (b, s) in enumerate(zip(COMMON_BETAS, common_stats)):
    same = np.all(c_steps[i] == c_steps[ref], axis=-1)
    first = np.argmax(c_steps[i] != c_steps[ref], axis=-1)[~same]
    n_identical.append(int(same.sum()))
    print(f"beta = {b:>6g}: mean {s['mean']:5.1f}, censored mean {s['mean_censored']:5.1f} "
          f"[{s['cens_low']:.1f}, {s['cens_high']:.1f}], converged {s['converged']:.2f}; runs step-for-step identical to beta = 1: {int(same.sum())}/{RESTARTS}"
          + ("" if same.all() else f" (the others first differ at episode(s) {sorted(first.tolist())})"))
""")

md(r"""
## 5. Discrete against continuous rewards

The paper's conclusion: continuous rewards make "tractable some learning
problems in which a classical RL with discrete rewards (-1, 0, 1) does not
work". Per robot, the protocol's continuous reward against two discrete
ones: $+1$ at the goal and $-1$ on the step that hits the limit, with $0$ or
$-1$ on every other step. The SCARA's protocol reward (`authors`) also
requires the elbow angle to be $\ge 0$ at the goal, which a discrete reward
cannot express, so the SCARA also gets the plain eq. (4)/(5) reward with the
authors' constants and no elbow rule: that is the like-for-like comparison
(same success test as the discrete rewards).
""")

code(r"""
DISCRETE = [{"reward.kind": "discrete", "reward.step_value": 0.0},
            {"reward.kind": "discrete", "reward.step_value": -1.0}]
kinds_cfg = {
    "planar": C.validate({**base["planar"], "sweep": {"settings": [{"reward.kind": "continuous"}] + DISCRETE}}),
    "scara": C.validate({**base["scara"], "sweep": {"settings": [{"reward.kind": "authors"},
                                                                 {"reward.kind": "continuous"}] + DISCRETE}}),
}


def kind_label(ov):
    if ov["reward.kind"] == "discrete":
        return f"discrete (1, {ov['reward.step_value']:g}, -1)"
    return {"authors": "authors (elbow rule)", "continuous": "continuous eq. (4)/(5)"}[ov["reward.kind"]]


kinds, kind_stats = {}, {}
for robot, cfg in kinds_cfg.items():
    kinds[robot] = execute.run_experiment(cfg)
    kind_stats[robot] = [censored_stats(kinds[robot].arrays["success"][i], kinds[robot].arrays["steps"][i])
                         for i in range(len(kinds[robot].overrides))]
    print(f"\n{robot} ({kinds[robot].compile_s:.1f} s compile, {kinds[robot].run_s:.1f} s run)")
    print(f"{'reward':<26} {'conv.':>6} {'mean':>6} {'95% CI':>14} {'censored':>9} {'95% CI':>14} {'success':>8}")
    for ov, s in zip(kinds[robot].overrides, kind_stats[robot]):
        print(f"{kind_label(ov):<26} {s['converged']:>6.2f} {s['mean']:>6.1f} "
              f"{'[%5.1f, %5.1f]' % (s['ci_low'], s['ci_high']):>14} {s['mean_censored']:>9.1f} "
              f"{'[%5.1f, %5.1f]' % (s['cens_low'], s['cens_high']):>14} {s['success_rate']:>8.2f}")

fig, axes = plt.subplots(1, 2, figsize=(14, 4.5), layout="constrained")
for ax, (robot, res) in zip(axes, kinds.items()):
    compare_learning_curves(ax, {kind_label(ov): res.arrays["steps"][i] for i, ov in enumerate(res.overrides)},
                            max_steps=base[robot]["env"]["max_steps"], title=f"{robot}: reward kinds")
plt.show()
""")

md(r"""
## 6. Conclusions

Written by the cell below from the numbers above (rerun the notebook and the
text follows the new numbers). "Detectable" means disjoint 95% CIs of the
censored mean: a conservative reading, not a formal test, and with several
settings compared some disjoint pairs can arise by chance.
""")

code(r"""
def ci_text(s):
    return f"{s['mean_censored']:.1f} [{s['cens_low']:.1f}, {s['cens_high']:.1f}]"


def disjoint(a, b):
    return a["cens_high"] < b["cens_low"] or b["cens_high"] < a["cens_low"]


lines = []
if QUICK:
    lines.append(f"**Quick setting ({RESTARTS} restarts x {EPISODES} episodes): the sentences below are "
                 "generated as in the full run, but these numbers carry no statistical weight.**")

lines.append(
    f"**Shapes.** Within the tolerance the goal reward of eq. (4) lies between {GOAL_RANGE[0]:.2f} beta and "
    f"{GOAL_RANGE[1]:.2f} beta for every n tried, so n barely changes what reaching the goal is worth; it "
    f"reshapes eq. (5), whose punishment grows {10.0 ** min(N_SHAPES):.3g}x to "
    f"{10.0 ** max(N_SHAPES):.3g}x from d = 2 to d = 20 as n goes from {min(N_SHAPES):g} to {max(N_SHAPES):g}.")
rr = {(r, b): x for r, b, x in ratio_rows}
lines.append(
    f"On the planar protocol one goal bonus is worth {rr[('planar', PROTOCOL_STEP_BETA['planar'])]:.3g} steps of "
    f"punishment at d = 10, on the SCARA protocol {rr[('scara', PROTOCOL_STEP_BETA['scara'])]:.3g}: the planar "
    "agents' returns are almost all eq. (5), the SCARA agents' almost all eq. (4) whenever they reach the goal."
    if rr[("planar", PROTOCOL_STEP_BETA["planar"])] < 1 < rr[("scara", PROTOCOL_STEP_BETA["scara"])] else
    f"One goal bonus is worth {rr[('planar', PROTOCOL_STEP_BETA['planar'])]:.3g} (planar) and "
    f"{rr[('scara', PROTOCOL_STEP_BETA['scara'])]:.3g} (SCARA) steps of punishment at d = 10.")

for robot, res in sweep.items():
    st = stats[robot]
    at_proto = [i for i, ov in enumerate(res.overrides) if ov["reward.step_beta"] == PROTOCOL_STEP_BETA[robot]]
    proto_n = 2.0
    ref_i = next((i for i in at_proto if res.overrides[i]["reward.n"] == proto_n), at_proto[0])
    best = min(range(len(st)), key=lambda i: (st[i]["mean_censored"], i))
    worst = max(range(len(st)), key=lambda i: (st[i]["mean_censored"], -i))
    n_disjoint = sum(disjoint(st[i], st[ref_i]) for i in range(len(st)) if i != ref_i)
    faster = [i for i in range(len(st)) if disjoint(st[i], st[ref_i]) and st[i]["mean_censored"] < st[ref_i]["mean_censored"]]
    slower = [i for i in range(len(st)) if disjoint(st[i], st[ref_i]) and st[i]["mean_censored"] > st[ref_i]["mean_censored"]]
    fmt = lambda i: f"n = {res.overrides[i]['reward.n']:g}, eq. (5) beta {res.overrides[i]['reward.step_beta']:g}"
    text = (f"**{robot}, n x beta.** Censored mean episodes to convergence ranges from {ci_text(st[best])} "
            f"({fmt(best)}) to {ci_text(st[worst])} ({fmt(worst)}) over {len(st)} settings; the reference "
            f"n = {proto_n:g} at the protocol's beta gives {ci_text(st[ref_i])}. ")
    if n_disjoint == 0:
        text += (f"No setting differs detectably from it at {RESTARTS} restarts: over n = {min(N_VALUES):g} "
                 f"to {max(N_VALUES):g} and this range of eq. (5)'s beta, the sweep detects no effect of the reward's shape.")
    else:
        text += (f"{n_disjoint} of {len(st) - 1} settings differ detectably: faster "
                 f"{'; '.join(fmt(i) for i in faster) or 'none'}; slower {'; '.join(fmt(i) for i in slower) or 'none'}.")
    lines.append(text)

cs = common_stats
any_disjoint = any(disjoint(cs[i], cs[j]) for i in range(len(cs)) for j in range(i + 1, len(cs)))
diverged = {b: RESTARTS - k for b, k in zip(COMMON_BETAS, n_identical) if k < RESTARTS}
inv = "left every run step-for-step identical to beta = 1"
if diverged:
    inv += (" except " + ", ".join(f"{d}/{RESTARTS} runs at beta {b:g}" for b, d in diverged.items())
            + " (float32 rounding, amplified by learning)")
lines.append(
    f"**Common beta.** With the same keys, scaling both equations by beta in {COMMON_BETAS} {inv}, as the exact "
    "scale invariance predicts; the censored means are "
    + ", ".join(f"{ci_text(s)} (beta {b:g})" for b, s in zip(COMMON_BETAS, cs))
    + (". beta alone is no tuning knob; only the ratio of eq. (4)'s beta to eq. (5)'s can matter."
       if not any_disjoint else ". Some CIs are disjoint, which the invariance does not predict: inspect these runs."))

proto_runs = [stats["planar"][next(i for i, ov in enumerate(sweep["planar"].overrides)
                                   if ov["reward.n"] == 2.0 and ov["reward.step_beta"] == 1.0)],
              cs[ref], kind_stats["planar"][0]]
spread = max(s["mean_censored"] for s in proto_runs) - min(s["mean_censored"] for s in proto_runs)
lines.append(
    "**Noise.** The planar protocol itself (n = 2, beta = 1) ran three times above under different keys: "
    + ", ".join(ci_text(s) for s in proto_runs)
    + f" (section 2, section 4 with the main job's keys, section 5). A spread of {spread:.1f} episodes between "
    f"estimates of one setting is the size of difference that {RESTARTS} restarts cannot resolve.")

for robot, res in kinds.items():
    st = kind_stats[robot]
    labels = [kind_label(ov) for ov in res.overrides]
    cont = labels.index("continuous eq. (4)/(5)")
    parts = []
    for i, lab in enumerate(labels):
        if lab.startswith("discrete"):
            verdict = ("slower" if st[i]["mean_censored"] > st[cont]["mean_censored"] else "faster") \
                if disjoint(st[i], st[cont]) else "not detectably different"
            parts.append(f"{lab}: {ci_text(st[i])}, {st[i]['converged']:.0%} converged ({verdict})")
    text = (f"**{robot}, discrete vs continuous.** Continuous eq. (4)/(5): {ci_text(st[cont])}, "
            f"{st[cont]['converged']:.0%} of runs converged; " + "; ".join(parts) + ". ")
    worse = [i for i, lab in enumerate(labels) if lab.startswith("discrete") and disjoint(st[i], st[cont])
             and st[i]["mean_censored"] > st[cont]["mean_censored"]]
    n_disc = sum(lab.startswith("discrete") for lab in labels)
    if len(worse) == n_disc:
        text += "On this robot the paper's claim holds: every discrete reward learns detectably slower."
    elif worse:
        text += ("The paper's claim holds only in part here: " + ", ".join(labels[i] for i in worse)
                 + " is detectably slower, the other discrete reward is not.")
    else:
        text += "On this robot the data do not support the paper's claim: no discrete reward is detectably slower."
    if "authors (elbow rule)" in labels:
        a = labels.index("authors (elbow rule)")
        text += f" (The protocol's elbow-rule reward: {ci_text(st[a])}, {st[a]['converged']:.0%} converged.)"
    lines.append(text)

display(Markdown("\n\n".join(lines)))
print(f"notebook ran in {time.perf_counter() - T_START:.0f} s (QUICK={QUICK})")
""")


def build() -> nbformat.NotebookNode:
    cells = [new_markdown_cell(src) if kind == "md" else new_code_cell(src) for kind, src in CELLS]
    nb = new_notebook(cells=cells)
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    nb.metadata["language_info"] = {"name": "python"}
    return nb


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--execute", action="store_true", help="run it and keep the outputs")
    p.add_argument("--out", default=str(TARGET))
    args = p.parse_args()
    nb = build()
    if args.execute:
        from nbclient import NotebookClient  # noqa: PLC0415

        t0 = time.perf_counter()
        NotebookClient(nb, timeout=600, kernel_name="python3",
                       resources={"metadata": {"path": str(HERE)}}).execute()
        print(f"executed in {time.perf_counter() - t0:.1f} s")
    nbformat.validate(nb)
    nbformat.write(nb, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
