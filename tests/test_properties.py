"""Property tests (hypothesis): forward kinematics of random DH robots
against a float64 NumPy product, config parse-and-dump round trips and
validation of arbitrary input, and the convergence definitions on random
learning curves.

Examples are derandomized (the same ones on every run, so CI cannot flake)
and few; each FK test compiles once for its joint count and reuses it.
"""

import functools
import math
import tomllib

import jax
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra import numpy as hnp
from numpy_reference import dh_product64 as numpy_dh

from dmarl_jax import config as C
from dmarl_jax.agents import learners
from dmarl_jax.config import grids as grid
from dmarl_jax.config.files import toml_value
from dmarl_jax.config.values import F32_TINY
from dmarl_jax.core import robots
from dmarl_jax.core.kinematics import end_effector_position, forward_kinematics, link_transforms
from dmarl_jax.report import metrics
from dmarl_jax.train import run as run_mod

SETTINGS = settings(max_examples=40, deadline=None, derandomize=True, database=None)


def finite(lo, hi, width=64):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False, allow_subnormal=False, width=width)


def f32(lo, hi):
    """Floats a config accepts: float32-representable, 0 or normal."""
    lo, hi = float(np.float32(lo)), float(np.float32(hi))
    return finite(lo, hi, width=32)


# -- forward kinematics ------------------------------------------------------------


@st.composite
def dh_chain(draw, J):
    """Random DH rows of J joints and a batch of 3 joint vectors."""
    angle = finite(-math.pi, math.pi)
    vec = lambda el: hnp.arrays(np.float64, J, elements=el)
    rows = dict(
        theta=draw(vec(angle)),
        d=draw(vec(finite(-3, 3))),
        a=draw(vec(finite(0, 5))),
        alpha=draw(vec(angle)),
        prismatic=draw(hnp.arrays(np.bool_, J)),
    )
    q = draw(hnp.arrays(np.float64, (3, J), elements=angle))
    return rows, q


@functools.cache
def fk_fns():
    # The robot is a traced pytree argument: one compile per joint count.
    return (jax.jit(forward_kinematics), jax.jit(end_effector_position), jax.jit(link_transforms))


@pytest.mark.parametrize("J", [1, 4])
def test_fk_of_random_dh_chains_matches_numpy_float64(J):
    fk, pos_fn, frames_fn = fk_fns()

    @SETTINGS
    @given(dh_chain(J))
    def check(chain):
        rows, q = chain
        robot = robots.make_robot(**rows, lower=[-4.0] * J, upper=[4.0] * J, wrap=[False] * J, home=[0.0] * J)
        ref = np.stack([numpy_dh(rows["theta"], rows["d"], rows["a"], rows["alpha"], rows["prismatic"], x) for x in q])
        T = np.asarray(fk(robot, q.astype(np.float32)))
        # float32 error grows with the chain's size (lengths, offsets, slides).
        scale = 1 + np.abs(rows["a"]).sum() + np.abs(rows["d"]).sum() + np.abs(q).sum(-1).max()
        np.testing.assert_allclose(T, ref, atol=2e-6 * J * scale)
        np.testing.assert_allclose(
            np.asarray(pos_fn(robot, q.astype(np.float32))), ref[:, :3, 3], atol=2e-6 * J * scale
        )
        np.testing.assert_array_equal(np.asarray(frames_fn(robot, q.astype(np.float32)))[:, -1], T)
        np.testing.assert_allclose(np.linalg.det(T[:, :3, :3]), 1.0, atol=1e-5 * J)

    check()


# -- configs ---------------------------------------------------------------------------

NAMES = st.from_regex(r"[A-Za-z0-9][A-Za-z0-9._-]{0,12}", fullmatch=True)


@st.composite
def raw_configs(draw):
    """A random valid raw config (a TOML-level dict), with an optional sweep."""
    name = draw(st.sampled_from(["planar_3link", "scara", "planar_chain"]))
    robot = {"name": name}
    J = {"planar_3link": 3, "scara": 4}.get(name)
    if name == "planar_chain":
        J = robot["n_links"] = draw(st.integers(1, 8))
    if name == "scara":
        robot["d4_max"] = draw(f32(0.1, 5))
    elif draw(st.booleans()):
        robot["lengths"] = draw(st.lists(f32(0.1, 10), min_size=J, max_size=J))
        robot["joints"] = draw(st.sampled_from(["continuous", "clipped"]))
    # Annulus goals within the arm's reach (farther ones are refused): the SCARA's 40, a planar
    # arm's summed link lengths (23.375 by default); goal heights the tool reaches.
    reach = sum(robot["lengths"]) if "lengths" in robot else (40.0 if name == "scara" else 23.375)
    r_lo, r_hi = sorted(draw(st.lists(f32(0, reach), min_size=2, max_size=2)))
    goal_z = f32(-robot["d4_max"], 0.0) if name == "scara" else st.just(0.0)
    env = {
        "max_steps": draw(st.integers(1, 2000)),
        "tolerance": draw(f32(1e-3, 10)),
        "start": draw(st.sampled_from(["home", "continue"])),
        "goal": draw(st.sampled_from(["joints", "annulus"])),
        "goal_r_low": r_lo,
        "goal_r_high": r_hi,
        "first_quadrant": draw(st.booleans()),
        "goal_z": draw(st.one_of(st.just("home"), goal_z)),
    }
    if draw(st.booleans()):
        lo = draw(st.lists(f32(-3, 0), min_size=J, max_size=J))
        env["goal_q_low"], env["goal_q_high"] = lo, [x + draw(f32(0, 3)) for x in lo]
    step = draw(st.one_of(f32(1e-4, 1), st.lists(f32(1e-4, 1), min_size=J, max_size=J)))
    raw = {
        "experiment": {
            "name": draw(NAMES),
            "seed": draw(st.integers(0, 2**31 - 1)),
            "restarts": draw(st.integers(1, 100)),
            "episodes": draw(st.integers(1, 1000)),
        },
        "robot": robot,
        "env": env,
        "observation": {
            "joint_bins": draw(st.integers(0, 16)),
            "angle": draw(st.sampled_from(["relative", "absolute"])),
            "dead_zone": draw(f32(0, 1)),
        },
        # At least one increment that moves a joint (all zeros are refused), first so that a cut keeps it.
        "actions": {"increments": [draw(f32(0.1, 5)), *draw(st.lists(f32(-5, 5), max_size=6))], "step": step},
        "reward": {
            "kind": draw(st.sampled_from(["continuous", "discrete", "authors"])),
            "beta": draw(f32(1e-6, 1e6)),
            "n": draw(f32(0, 8)),
            "epsilon": draw(f32(0, 10)),
            "elbow_joint": draw(st.integers(0, J - 1)),
        },
        "agent": {
            "learner": draw(st.sampled_from(learners.NAMES)),
            "architecture": "per_joint",
            "tie_break": draw(st.sampled_from(["random", "first"])),
            "bootstrap_terminal": draw(st.booleans()),
            "alpha": draw(f32(1e-3, 1)),
            "gamma": draw(f32(0, 1)),
            "epsilon": draw(f32(0, 1)),
            "q_init": draw(f32(-1e6, 1e6)),
        },
        "metrics": {"definition": draw(st.sampled_from(list(metrics.DEFINITIONS)))},
    }
    if J <= 3 and draw(st.booleans()):
        # A centralized table small enough to be accepted (27 x 2^3 x 5^3 at most).
        raw["agent"]["architecture"] = "centralized"
        raw["observation"]["joint_bins"] = draw(st.integers(0, 2))
        raw["actions"]["increments"] = raw["actions"]["increments"][:5]
    if draw(st.booleans()):
        raw["sweep"] = {
            "grid": {
                "agent.alpha": draw(st.lists(f32(1e-3, 1), min_size=1, max_size=3, unique=True)),
                "reward.n": draw(st.lists(f32(0, 8), min_size=1, max_size=2, unique=True)),
            }
        }
    return raw


@pytest.mark.slow
@SETTINGS
@given(raw_configs())
def test_config_dump_and_parse_round_trip(raw):
    cfg = C.validate(raw, "random")
    assert_one_step_traces(cfg)
    text = C.dumps(cfg)
    again = C.validate(tomllib.loads(text), "dumped")
    assert again == cfg
    assert C.dumps(again) == text
    # What dumps wrote is what params() sees: floats survive TOML exactly.
    assert C.static_key(again) == C.static_key(cfg)


@SETTINGS
@given(finite(-3e38, 3e38).filter(lambda x: x == 0 or abs(x) >= F32_TINY))
def test_any_float32_range_value_survives_set_and_parse(x):
    cfg = C.validate({})  # continuous rewards: reward.goal_value is free
    out = C.set_value(cfg, "reward.goal_value", C.parse_value(toml_value(x)))
    assert out["reward"]["goal_value"] == x


REAL_KEYS = [(s, k) for s, fields in C.SCHEMA.items() for k in fields]
CHOICES = sorted({str(c) for f in (f for fs in C.SCHEMA.values() for f in fs.values()) for c in f.choices or ()})
SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.integers(0, 12),
    st.floats(),
    finite(0, 1),
    st.text(max_size=4),
    st.sampled_from(["home", *CHOICES]),
)
VALUES = st.one_of(
    SCALARS,
    st.lists(SCALARS, max_size=4),
    st.dictionaries(st.sampled_from(["alpha", "agent", "x"]), SCALARS, max_size=2),
)


@st.composite
def junk_configs(draw):
    """Real sections and keys with arbitrary values, and arbitrary sweeps."""
    raw = {}
    for section, key in draw(st.lists(st.sampled_from(REAL_KEYS), max_size=5)):
        raw.setdefault(section, {})[key] = draw(VALUES)
    if draw(st.booleans()):
        dotted = draw(
            st.lists(st.sampled_from([f"{s}.{k}" for s, k in REAL_KEYS] + ["agent", "a.b.c"]), min_size=1, max_size=3)
        )
        mode = draw(st.sampled_from(["grid", "settings", "random", "other"]))
        if mode == "grid":
            raw["sweep"] = {"grid": {d: draw(st.one_of(st.lists(SCALARS, max_size=3), SCALARS)) for d in dotted}}
        elif mode == "settings":
            raw["sweep"] = {
                "settings": draw(
                    st.one_of(st.lists(st.fixed_dictionaries({d: SCALARS for d in dotted}), max_size=2), SCALARS)
                )
            }
        elif mode == "random":
            # None bounds included: the Python API can pass them (TOML has no null).
            raw["sweep"] = {
                "random": {d: draw(st.lists(SCALARS, max_size=3)) for d in dotted},
                "samples": draw(st.one_of(st.integers(-1, 5), SCALARS)),
            }
        else:
            raw["sweep"] = draw(st.dictionaries(st.sampled_from(list(grid.SWEEP_KEYS) + ["gird"]), VALUES, max_size=2))
    return raw


@settings(SETTINGS, max_examples=200)
@given(st.one_of(junk_configs(), st.dictionaries(st.text(max_size=3), VALUES, max_size=2)))
def test_arbitrary_input_is_accepted_or_refused_in_one_line(raw):
    try:
        cfg = C.validate(raw, "fuzz.toml")
    except C.ConfigError as err:
        msg = str(err)
        assert msg.startswith("fuzz.toml: ") and "\n" not in msg, msg
        return
    # An accepted config builds a run whose first iteration traces (a shape
    # or type error would show here, before any compile), for every setting.
    for ov in grid.expand(cfg)[:2]:
        assert_one_step_traces(C.with_overrides(cfg, ov) if ov else cfg)


def assert_one_step_traces(cfg):
    """The config's spec and params build, and one loop iteration of a run
    traces to a state of the initial state's shapes (jax.eval_shape: no
    compile)."""
    base = {k: v for k, v in cfg.items() if k != "sweep"}
    spec, params = C.train_spec(base), C.params(base)
    key = jax.random.key(0)
    st0 = jax.eval_shape(run_mod.make_init(spec), key, params)
    st1 = jax.eval_shape(lambda k, p: run_mod.make_step(spec)(run_mod.make_init(spec)(k, p), p), key, params)
    assert jax.tree.map(lambda a: (a.shape, a.dtype), st0) == jax.tree.map(lambda a: (a.shape, a.dtype), st1)


TEXTS = st.one_of(
    st.text(max_size=8),
    st.sampled_from(["nan", "inf", "-inf", "1e400", "[]", "[1, 2]", "{}", "true", "1_000", "0x10", '"home"', "1e-50"]),
)


@settings(SETTINGS, max_examples=200)
@given(st.sampled_from([f"{s}.{k}" for s, k in REAL_KEYS] + ["agent.alpah", "sweep.grid", "x"]), TEXTS)
def test_any_set_text_is_accepted_or_refused_in_one_line(dotted, text):
    try:
        C.set_value(C.validate({}), dotted, C.parse_value(text), source=f"--set {dotted}")
    except C.ConfigError as err:
        assert str(err).startswith(f"--set {dotted}: ") and "\n" not in str(err)


# -- convergence definitions -----------------------------------------------------------

K_MAX = 40
SUCCESS_BASED = ("sustained_success", "success_thereafter", "first_streak")


def curves(min_size=1):
    return st.lists(st.booleans(), min_size=min_size, max_size=K_MAX)


def converge(success, steps=None, name=metrics.DEFAULT_DEFINITION):
    success = np.asarray(success, bool)
    steps = np.where(success, 10, 400) if steps is None else np.asarray(steps)
    return int(metrics.episodes_to_convergence(success, steps, name))


@SETTINGS
@given(st.integers(1, K_MAX), st.integers(1, 400))
def test_success_from_the_first_episode_converges_at_0(K, steps):
    ok = np.ones(K, bool)
    for name in metrics.DEFINITIONS:
        # steps_plateau looks at steps: a flat curve of successes is converged.
        assert converge(ok, np.full(K, steps), name) == 0, name


@SETTINGS
@given(st.lists(st.integers(1, 400), min_size=1, max_size=K_MAX))
def test_a_run_that_never_succeeds_never_converges(steps):
    fail = np.zeros(len(steps), bool)
    for name in metrics.DEFINITIONS:
        assert converge(fail, steps, name) == metrics.NEVER, name


@SETTINGS
@given(curves(), st.integers(1, 20))
def test_appending_successes_never_makes_convergence_later(success, m):
    # steps_plateau is left out: its threshold follows the final steps, so
    # appended short successes can move it later by design.
    longer = success + [True] * m
    for name in SUCCESS_BASED:
        before, after = converge(success, name=name), converge(longer, name=name)
        if before != metrics.NEVER:
            assert after != metrics.NEVER and after <= before, (name, before, after)


@SETTINGS
@given(st.lists(curves(min_size=K_MAX), min_size=1, max_size=6))
def test_definitions_treat_runs_independently(rows):
    success = np.asarray(rows, bool)
    steps = np.where(success, 10, 400)
    for name in metrics.DEFINITIONS:
        batch = metrics.episodes_to_convergence(success, steps, name)
        alone = [converge(s, t, name) for s, t in zip(success, steps)]
        assert batch.tolist() == alone
        # A converged episode is a valid index, and for success-based
        # definitions a successful one.
        for e, s in zip(alone, success):
            assert -1 <= e < K_MAX
            if e >= 0 and name in SUCCESS_BASED:
                assert s[e]


def test_grid_expansion_counts_match():
    # grid.count is what the size checks use without expanding.
    cfg = C.validate({"sweep": {"grid": {"agent.alpha": [0.1, 0.2, 0.3], "reward.n": [1.0, 2.0]}}})
    assert grid.count(cfg) == len(grid.expand(cfg)) == 6


# -- invariants of the learners, whatever the code's layout ----------------------------


def _runs(cfg, n=4, seed=9, **kw):
    from builders import batch, build

    from dmarl_jax.train import make_train_batch

    spec, p = build(cfg, return_q=True, **kw)
    keys, pb = batch(p, n, seed=seed)
    return jax.tree.map(np.asarray, jax.jit(make_train_batch(spec))(keys, pb))


def _tiny(over):
    from builders import tiny

    return tiny({"experiment.episodes": 5, "env.max_steps": 30, "observation.joint_bins": 2, **over})


def test_hysteretic_q_with_equal_rates_is_q_learning_bit_for_bit():
    a = _runs(_tiny({"agent.learner": "hysteretic_q", "agent.alpha": 0.3, "agent.alpha_neg": 0.3}))
    b = _runs(_tiny({"agent.learner": "q_learning", "agent.alpha": 0.3}))
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert a.success.any() and not a.success.all()


def test_shaping_with_gamma_s_1_changes_a_return_by_the_potential_difference():
    """With epsilon = 1 the actions do not depend on Q, so shaping leaves the
    trajectory alone; with gamma_s = 1 its terms telescope over an episode to
    Phi(d_T) - Phi(d_0), with Phi(d_T) = 0 at a reached goal."""
    over = {"agent.epsilon": 1.0, "agent.epsilon_decay": 1.0, "env.tolerance": 4.0}
    plain = _runs(_tiny(over))
    shaped = _runs(
        _tiny(
            {
                **over,
                "reward.shaping": True,
                "reward.shaping_gamma": 1.0,
                "reward.shaping_beta": 0.5,
                "reward.shaping_n": 1.5,
            }
        )
    )
    np.testing.assert_array_equal(plain.steps, shaped.steps)
    np.testing.assert_array_equal(plain.final_distance, shaped.final_distance)
    phi = lambda d: -0.5 * np.asarray(d, np.float64) ** 1.5
    want = np.where(plain.success, 0.0, phi(plain.final_distance)) - phi(plain.start_distance)
    # Up to the float32 rounding of the two returns' sums (one ulp of the
    # running sum per step).
    slack = 4 * np.finfo(np.float32).eps * plain.steps * (np.abs(plain.returns) + np.abs(shaped.returns) + 1)
    assert np.all(np.abs((shaped.returns.astype(np.float64) - plain.returns) - want) <= slack)
    assert plain.success.any() and not plain.success.all()


def test_centralized_on_one_joint_learns_exactly_like_per_joint():
    """One joint: the product state is the joint's own state and the joint
    action its action; the exploration draw is word 0 in both. The random
    tie-break reads another word in each architecture, so it is the first
    action here."""
    over = {
        "robot.name": "planar_chain",
        "robot.n_links": 1,
        "agent.tie_break": "first",
        "env.tolerance": 4.0,
        "actions.step": 0.3,
    }
    a = _runs(_tiny({**over, "agent.architecture": "centralized"}))
    b = _runs(_tiny(over))
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert a.q_tables.shape == b.q_tables.shape == (4, 1, 54, 5)
