"""The performance peers of bench/throughput.py against the library.

``bench/peers/numpy_batch.py`` (B runs vectorised in NumPy),
``bench/peers/python_loop.py`` (one run at a time, scalar Python),
``bench/peers/numba_loop.py`` (one run at a time compiled with Numba, a
bench extra) and ``bench/peers/numba_specialised.py`` (the same, one kernel
per paper protocol) are what the library's speed is compared with, so they
must do the library's work:
the same protocol, the same random words, the same decisions. On tiny
configs they must give the library's per-episode steps and successes
exactly, and its returns, distances and Q tables to float32 tolerance
(NumPy's and XLA's float32 sin/cos differ in the last ulps, and the peers
compute the kinematics in closed form).

Those ulps could flip a decision that lies within rounding of its threshold,
so each case's seed was picked with every decision far from it: the plain
NumPy reference (tests/numpy_reference.py, itself checked against the
library in tests/test_reference.py) replays the runs and reports its closest
calls, and a case that turns unstable fails with that message rather than
as a mismatch.
"""

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))  # bench/ is not installed, only importable from the checkout

import numpy_reference as ref  # noqa: E402

from bench.peers import common, numpy_batch, python_loop  # noqa: E402
from dmarl_jax import config, train  # noqa: E402
from dmarl_jax.core import kinematics  # noqa: E402

B = 4  # runs per case
# As tests/test_reference.py: far beyond the float32 rounding of positions
# (~1e-5 at a reach of 40, closed form vs DH chain) and of epsilon or Q.
MIN_MARGINS = {"goal_index": 1e-4, "tolerance": 1e-4, "explore": 1e-5, "tie": 1e-5, "leniency": 1e-5}

CASES = {
    # The paper's planar protocol (annulus goals in the first quadrant, home
    # start, goal index only, eq. (4)/(5) with beta 1, n 2, SARSA), shortened
    # and with larger steps so that some of the 40-step episodes succeed.
    "planar_paper_like": (
        {
            "experiment": {"episodes": 5},
            "env": {
                "max_steps": 40,
                "tolerance": 2.0,
                "goal": "annulus",
                "goal_r_low": 8.98,
                "goal_r_high": 23.375,
                "first_quadrant": True,
                "goal_z": 0.0,
            },
            "actions": {"step": 0.05},
            "agent": {"gamma": 0.9, "epsilon": 0.1},
        },
        10,
    ),
    # The authors' SCARA protocol (elbow-penalised reward 1e8/(1+d^2) and
    # -1e-4 d^5, success only with the elbow >= 0, goal z of the home pose,
    # gamma 1), with 2 bins per joint (the prismatic one over its range).
    "scara_authors_bins": (
        {
            "experiment": {"episodes": 5},
            "robot": {"name": "scara"},
            "env": {
                "max_steps": 40,
                "tolerance": 4.0,
                "goal": "annulus",
                "goal_r_low": 20.0,
                "goal_r_high": 38.0,
                "first_quadrant": True,
                "goal_z": "home",
            },
            "reward": {"kind": "authors", "goal_beta": 1e8, "goal_n": 2.0, "step_beta": 1e-4, "step_n": 5.0},
            "observation": {"joint_bins": 2},
            "actions": {"step": [0.05, 0.05, 0.05, 0.5]},
            "agent": {"epsilon": 0.1},
        },
        0,
    ),
    # The SCARA paper protocol as configs/paper_scara.toml runs it (the goal
    # reaching index only), shortened, with larger steps; the elbow blocks
    # some arrivals within the tolerance and the clipped joints reach their
    # limits.
    "scara_paper_like": (
        {
            "experiment": {"episodes": 5},
            "robot": {"name": "scara"},
            "env": {
                "max_steps": 40,
                "tolerance": 4.0,
                "goal": "annulus",
                "goal_r_low": 20.0,
                "goal_r_high": 38.0,
                "first_quadrant": True,
                "goal_z": "home",
            },
            "reward": {"kind": "authors", "goal_beta": 1e8, "goal_n": 2.0, "step_beta": 1e-4, "step_n": 5.0},
            "actions": {"step": [0.05, 0.05, 0.05, 0.5]},
            "agent": {"epsilon": 0.1},
        },
        6,
    ),
    # Clipped joints, joint-space goals from a box, episodes continuing from
    # the last pose, link-orientation bins, a dead zone, discrete rewards
    # (exact Q values: ties must be broken alike), Q-learning.
    "planar_discrete_continue_q_learning": (
        {
            "experiment": {"episodes": 5},
            "robot": {"joints": "clipped"},
            "env": {
                "max_steps": 40,
                "tolerance": 2.0,
                "start": "continue",
                "goal_q_low": [-1.5, -1.5, -1.5],
                "goal_q_high": [1.5, 1.5, 1.5],
            },
            "reward": {"kind": "discrete", "step_value": -0.1},
            "observation": {"joint_bins": 4, "angle": "absolute", "dead_zone": 0.5},
            "actions": {"step": 0.3, "increments": [-1.0, 0.0, 1.0]},
            "agent": {"learner": "q_learning", "epsilon": 0.3, "epsilon_decay": 0.8, "alpha": 0.5, "gamma": 0.9},
        },
        0,
    ),
}

# Checked against the reference only (no library compile, to keep the file
# fast).
REFERENCE_ONLY = {
    # A 4-link chain, hysteretic rates, split betas with a non-integer step
    # exponent, eq. (5)'s epsilon and an optimistic q_init.
    "chain_hysteretic": (
        {
            "experiment": {"episodes": 5},
            "robot": {"name": "planar_chain", "n_links": 4},
            "env": {"max_steps": 40, "tolerance": 2.0, "goal_q_low": [-1.0] * 4, "goal_q_high": [1.0] * 4},
            "reward": {"beta": 0.01, "step_n": 1.5, "epsilon": 1.0, "goal_beta": 10.0},
            "observation": {"joint_bins": 3, "angle": "relative"},
            "actions": {"step": 0.3},
            "agent": {"learner": "hysteretic", "alpha": 0.4, "alpha_neg": 0.05, "epsilon": 0.1, "q_init": 1.0},
        },
        3,
    ),
    # Increments of up to 4 rad (the fast wrap's wide range) and of 10 rad
    # (beyond it: NumPy's mod), with a dead zone.
    "planar_wide_wrap": (
        {
            "experiment": {"episodes": 5},
            "env": {"max_steps": 40, "tolerance": 3.0},
            "observation": {"dead_zone": 0.5},
            "actions": {"step": [0.05, 0.5, 2.0]},
            "agent": {"epsilon": 0.2},
        },
        0,
    ),
    "planar_mod_wrap": (
        {
            "experiment": {"episodes": 5},
            "env": {"max_steps": 40, "tolerance": 3.0},
            "actions": {"step": [0.05, 0.5, 5.0]},
            "agent": {"epsilon": 0.2},
        },
        0,
    ),
}


def _keys(seed):
    keys = jax.random.split(jax.random.key(seed), B)
    return keys, np.asarray(jax.random.key_data(keys), np.uint32)


def _library(cfg, keys):
    """The library's batch of runs, as NumPy."""
    spec = config.train_spec(cfg, return_q=True)
    params = config.params(cfg)
    batched = jax.tree.map(lambda x: jnp.broadcast_to(x, (B,) + x.shape), params)
    return jax.tree.map(np.asarray, jax.jit(train.make_train_batch(spec))(keys, batched))


def _references(cfg, keys, label):
    """The reference's runs, each checked to be far from every threshold;
    returns them and their branch counts summed."""
    runs, events = [], {}
    for key in keys:
        r = ref.run_reference(cfg, np.asarray(jax.random.key_data(key)))
        close = {k: v for k, v in r.margins.items() if v < MIN_MARGINS[k]}
        assert not close, f"{label}: a decision lies within rounding of its threshold {close}; pick another seed"
        runs.append(r)
        for name, count in r.events.items():
            events[name] = events.get(name, 0) + count
    return runs, events


def _assert_same(out, expect, label):
    """Equal discrete outcomes, float32-close continuous ones."""
    np.testing.assert_array_equal(out.steps, expect.steps, err_msg=label)
    np.testing.assert_array_equal(out.success, expect.success, err_msg=label)
    np.testing.assert_array_equal(out.total_steps, expect.total_steps, err_msg=label)
    for name in ("returns", "final_distance", "start_distance"):
        np.testing.assert_allclose(
            getattr(out, name), getattr(expect, name), rtol=1e-4, atol=1e-4, err_msg=f"{label} {name}"
        )
    scale = max(float(np.max(np.abs(expect.q_tables))), 1.0)
    np.testing.assert_allclose(out.q_tables, expect.q_tables, rtol=1e-4, atol=1e-5 * scale, err_msg=f"{label} q_tables")


def _stack(runs):
    """The reference's runs as one result with a batch axis."""
    get = lambda name: np.stack([getattr(r, name) for r in runs])
    return common.PeerResult(
        steps=get("steps"),
        success=get("success"),
        returns=get("returns"),
        final_distance=get("final_distance"),
        start_distance=get("start_distance"),
        total_steps=np.asarray([r.total_steps for r in runs]),
        q_tables=get("q_tables"),
    )


def _assert_not_vacuous(result, events, label):
    # Both episode endings (no bootstrap vs bootstrap), exploration and
    # informed greedy choices must occur, or a case could pass vacuously.
    assert result.success.any() and not result.success.all(), (label, result.success)
    assert events["explored"] and events["informed_greedy"], (label, events)


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES))
def test_peers_match_library(case):
    """Both peers give the library's episodes from the library's draws."""
    raw, seed = CASES[case]
    cfg = config.validate(raw, case)
    keys, key_data = _keys(seed)
    lib = _library(cfg, keys)
    _, events = _references(cfg, keys, case)
    _assert_not_vacuous(lib, events, case)
    _assert_same(numpy_batch.train_batch(cfg, key_data, return_q=True), lib, f"{case} numpy_batch")
    _assert_same(python_loop.train_runs(cfg, key_data, return_q=True), lib, f"{case} python_loop")


def _reference_episodes(cases, case):
    """(cfg, key data, the reference's stacked runs) of a case, checked to
    take the branches it is named after."""
    raw, seed = cases[case]
    cfg = config.validate(raw, case)
    keys, key_data = _keys(seed)
    runs, events = _references(cfg, keys, case)
    expect = _stack(runs)
    _assert_not_vacuous(expect, events, case)
    return cfg, key_data, expect


@pytest.mark.slow
@pytest.mark.parametrize("case", list(CASES) + list(REFERENCE_ONLY))
def test_numba_peer_matches_the_reference(case):
    """The Numba peer (bench extra; skipped without numba), one run at a
    time and spread over the cores, gives the reference's episodes."""
    numba_loop = pytest.importorskip("bench.peers.numba_loop", reason="numba is a bench extra")
    cfg, key_data, expect = _reference_episodes({**CASES, **REFERENCE_ONLY}, case)
    _assert_same(numba_loop.train_runs(cfg, key_data, return_q=True), expect, f"{case} numba")
    _assert_same(numba_loop.train_runs(cfg, key_data, parallel=True, return_q=True), expect, f"{case} numba prange")


# The specialised Numba kernels (bench/peers/numba_specialised.py), each fixed
# to one paper protocol, and the cases that run that protocol's structure
# with shortened numbers.
SPECIALISED = {"planar_paper_like": "planar", "scara_paper_like": "scara"}


def _specialised():
    return pytest.importorskip("bench.peers.numba_specialised", reason="numba is a bench extra")


@pytest.mark.slow
@pytest.mark.parametrize("case", list(SPECIALISED))
def test_specialised_numba_peer_matches_library(case):
    """The protocol's specialised kernel, one run at a time and spread over
    the cores, gives the library's episodes from the library's draws:
    steps, successes and total steps exactly; returns, distances and Q
    tables to float32 tolerance."""
    numba_specialised = _specialised()
    raw, seed = CASES[case]
    cfg = config.validate(raw, case)
    keys, key_data = _keys(seed)
    lib = _library(cfg, keys)
    _, events = _references(cfg, keys, case)
    _assert_not_vacuous(lib, events, case)
    peer = numba_specialised.SpecialisedPeer(cfg)
    assert peer.protocol == SPECIALISED[case]
    _assert_same(peer.run(key_data, return_q=True), lib, f"{case} numba specialised")
    _assert_same(peer.run(key_data, parallel=True, return_q=True), lib, f"{case} numba specialised prange")


@pytest.mark.parametrize("case", [c for c in {**CASES, **REFERENCE_ONLY} if c not in SPECIALISED])
def test_specialised_numba_peer_refuses_other_protocols(case):
    """A config off both paper protocols' structure (another learner, reward,
    robot, goal, start or state) gets no kernel rather than a wrong run."""
    numba_specialised = _specialised()
    cfg = config.validate({**CASES, **REFERENCE_ONLY}[case][0], case)
    with pytest.raises(NotImplementedError, match="kernel runs the paper"):
        numba_specialised.SpecialisedPeer(cfg)


def test_specialised_numba_peer_accepts_the_paper_configs():
    """The shipped paper configs are the protocols the kernels are for."""
    numba_specialised = _specialised()
    for name, protocol in (("paper_planar", "planar"), ("paper_scara", "scara")):
        cfg = config.load(ROOT / "configs" / f"{name}.toml")
        assert numba_specialised.SpecialisedPeer(cfg).protocol == protocol


def test_specialised_words_are_the_librarys():
    """The written-out Threefry of the specialised kernels gives
    ``dmarl_jax.train.draw_words`` bit for bit (two, three and four words:
    the goals', the planar arm's and the SCARA's draws)."""
    numba_specialised = _specialised()
    keys = jax.random.split(jax.random.key(5), 4)
    key_data = np.asarray(jax.random.key_data(keys), np.uint32)
    index = [0, 1, 2, 1000, 2**31, 2**31 + 99, 2**32 - 1]
    lib = jax.jit(jax.vmap(train.draw_words, in_axes=(0, None, None)), static_argnums=2)
    for n_words in (2, 3, 4):
        for idx in index:
            expect = np.asarray(lib(keys, np.uint32(idx), n_words))
            got = np.stack([numba_specialised.threefry_words(k0, k1, idx, n_words) for k0, k1 in key_data])
            np.testing.assert_array_equal(got, expect, err_msg=f"draw {idx}, {n_words} words")


def test_specialised_wrap_is_numpy_mod():
    """The specialised kernels' wrap is ``mod(x + pi, 2 pi) - pi`` bit for bit
    on its range (|x| < 3 pi: a wrapped joint plus an increment below pi)."""
    numba_specialised = _specialised()
    x = _angles()
    x = x[np.abs(x) < np.float32(2.9 * np.pi)]
    expect = np.mod(x + common.PI, common.TWO_PI) - common.PI
    np.testing.assert_array_equal(numba_specialised.wrap_many(x).view(np.uint32), expect.view(np.uint32))


@pytest.mark.slow
@pytest.mark.parametrize("case", list(REFERENCE_ONLY))
def test_peers_match_reference(case):
    """Branches the library cases leave out, against the reference."""
    cfg, key_data, expect = _reference_episodes(REFERENCE_ONLY, case)
    _assert_same(numpy_batch.train_batch(cfg, key_data, return_q=True), expect, f"{case} numpy_batch")
    _assert_same(python_loop.train_runs(cfg, key_data, return_q=True), expect, f"{case} python_loop")


def test_wrap_paths_are_the_cases():
    """The wrap cases above take the wrap paths they are named after."""
    kinds = {
        case: numpy_batch.BatchPeer(config.validate(REFERENCE_ONLY[case][0])).wrap_kind
        for case in ("planar_wide_wrap", "planar_mod_wrap")
    }
    assert kinds == {"planar_wide_wrap": "wide", "planar_mod_wrap": "mod"}
    assert numpy_batch.BatchPeer(config.validate(CASES["planar_paper_like"][0])).wrap_kind == "narrow"


def test_tie_breaking_without_tables_is_the_same():
    """The cumulative-sum tie-breaking (more than 12 actions) gives the
    tables' actions."""
    cfg = config.validate(CASES["planar_discrete_continue_q_learning"][0])
    _, key_data = _keys(0)
    peer = numpy_batch.BatchPeer(cfg)
    with_tables = peer.run(key_data, return_q=True)
    peer.table_ties = False
    without = peer.run(key_data, return_q=True)
    for a, b in zip(with_tables, without):
        np.testing.assert_array_equal(a, b)


def test_goal_draw_is_the_librarys():
    assert common.GOAL_DRAW == train.GOAL_DRAW


def test_words_are_the_librarys():
    """NumPy Threefry words equal ``dmarl_jax.train.draw_words`` bit for bit,
    one draw of many runs and many consecutive draws at once, at the loop's
    first draws, the goals' and the top of the counter."""
    keys = jax.random.split(jax.random.key(3), 5)
    key_data = np.asarray(jax.random.key_data(keys), np.uint32)
    index = np.asarray([0, 1, 2, 1000, 2**31, 2**31 + 7, 2**32 - 3, 2**32 - 2, 2**32 - 1], np.uint32)
    per_key = jax.vmap(train.draw_words, in_axes=(None, 0, None))
    lib_words = jax.jit(jax.vmap(per_key, in_axes=(0, None, None)), static_argnums=2)
    for n_words in (1, 3, 4, 9):
        lib = np.asarray(lib_words(keys, index, n_words))  # [runs, draws, words]
        for i, idx in enumerate(index):
            np.testing.assert_array_equal(common.draw_words(key_data, int(idx), n_words), lib[:, i])
        # Chunks of three consecutive draws: [draws, words, runs].
        for first in (0, 6):
            chunk = common.draw_chunk(key_data[:, 0], key_data[:, 1], int(index[first]), 3, n_words)
            np.testing.assert_array_equal(chunk.transpose(2, 0, 1), lib[:, first : first + 3])


def _angles():
    """float32 angles in (-5 pi, 5 pi): random, the multiples of pi and
    their float32 neighbours, signed zeros."""
    rng = np.random.default_rng(0)
    x = rng.uniform(-5 * np.pi, 5 * np.pi, 200_000).astype(np.float32)
    k = np.arange(-4, 5, dtype=np.float32)
    edges = np.concatenate(
        [k * common.PI, (k + np.float32(0.5)) * common.PI, k * common.TWO_PI, [np.float32(0.0), np.float32(-0.0)]]
    ).astype(np.float32)
    edges = edges[np.abs(edges) < np.float32(4.9 * np.pi)]
    near, up, down = [edges], edges, edges
    for _ in range(4):
        up, down = np.nextafter(up, np.float32(np.inf)), np.nextafter(down, np.float32(-np.inf))
        near += [up, down]
    return np.concatenate([x] + near).astype(np.float32)


def test_wrap_angle_is_numpy_mod_and_the_librarys():
    """The peers' wraps are the library's bit for bit."""
    x = _angles()
    expect = np.mod(x + common.PI, common.TWO_PI) - common.PI
    lib = np.asarray(jax.jit(kinematics.wrap_angle)(x))
    np.testing.assert_array_equal(expect.view(np.uint32), lib.view(np.uint32))
    np.testing.assert_array_equal(numpy_batch.wrap_angle(x).view(np.uint32), expect.view(np.uint32))
    narrow = np.abs(x) < np.float32(2.9 * np.pi)
    np.testing.assert_array_equal(
        numpy_batch.wrap_angle(x[narrow], wide=False).view(np.uint32), expect[narrow].view(np.uint32)
    )
    sample = x[::50]
    loop = np.asarray([python_loop.wrap_angle(float(v)) for v in sample], np.float32)
    np.testing.assert_array_equal(loop.view(np.uint32), expect[::50].view(np.uint32))


@pytest.mark.parametrize("n_actions", [1, 2, 3, 5, 9])
def test_tie_tables(n_actions):
    """The tables give the k-th tied action of every tie pattern."""
    popcount, kth = numpy_batch._tie_tables(n_actions)
    for mask in range(1 << n_actions):
        tied = [a for a in range(n_actions) if mask >> a & 1]
        assert popcount[mask] == len(tied)
        for k in range(n_actions):
            assert kth[k * (1 << n_actions) + mask] == (tied[k] if k < len(tied) else 0)
