"""experiments/search_best.py's static groups and ranking: per-joint bins
on the command line, the angle mode as a static choice without groups that
bin the same values twice, and the two stage orders."""

import itertools

import pytest
from builders import load_script


@pytest.fixture(scope="module")
def sb():
    return load_script("experiments/search_best.py")


def test_joint_bins_arg_reads_a_count_or_one_per_joint(sb):
    assert sb.joint_bins_arg("2") == 2
    assert sb.joint_bins_arg("3,3,0,0") == [3, 3, 0, 0]
    with pytest.raises(ValueError):
        sb.joint_bins_arg("3,x")


def test_angle_matters_only_where_a_later_joint_is_binned(sb):
    assert not sb.angle_matters(0)
    assert not sb.angle_matters(1)
    assert sb.angle_matters(2)
    assert not sb.angle_matters([3, 0, 0, 0])
    assert not sb.angle_matters([4, 1, 1, 1])
    assert sb.angle_matters([0, 3, 0, 0])
    assert sb.angle_matters([3, 3, 0, 0])


def test_static_groups_without_angles_are_the_full_product(sb):
    static = dict(sb.STATIC)
    groups = sb.static_groups(static)
    assert groups == [dict(zip(static, c)) for c in itertools.product(*static.values())]


def test_static_groups_drop_angle_modes_that_bin_the_same_values(sb):
    static = {
        "agent.learner": ["q_learning", "sarsa"],
        "observation.joint_bins": [0, [3, 0, 0, 0], [3, 3, 0, 0]],
        "observation.angle": ["relative", "absolute"],
    }
    groups = sb.static_groups(static)
    # Per learner: bins 0 and [3, 0, 0, 0] once (relative), [3, 3, 0, 0] twice.
    assert len(groups) == 2 * (1 + 1 + 2)
    for g in groups:
        if g["observation.angle"] == "absolute":
            assert g["observation.joint_bins"] == [3, 3, 0, 0]
    assert len({repr(sorted(g.items())) for g in groups}) == len(groups)


def test_rank_key_orders_by_censored_mean_or_converged_fraction(sb):
    rows = [
        {"converged": 0.90, "mean_censored": 25.0},
        {"converged": 0.95, "mean_censored": 30.0},
        {"converged": 0.95, "mean_censored": 28.0},
    ]
    by_censored = sorted(rows, key=sb.rank_key("censored"))
    assert [r["mean_censored"] for r in by_censored] == [25.0, 28.0, 30.0]
    by_converged = sorted(rows, key=sb.rank_key("converged"))
    assert [(r["converged"], r["mean_censored"]) for r in by_converged] == [(0.95, 28.0), (0.95, 30.0), (0.9, 25.0)]


def test_the_pose_search_keeps_the_task_and_spans_the_tuned_protocol(sb):
    base = sb.base_config("puma560_pose", 4, 101, "search")
    tuned = sb.C.load("puma560_pose_tuned")
    for section, key in [("env", "goal"), ("env", "tolerance"), ("env", "angle_tolerance"), ("env", "max_steps")]:
        assert base[section][key] == tuned[section][key]
    assert base["experiment"]["restarts"] == 4 and base["experiment"]["seed"] == 101
    floats = {**sb.FLOATS, **sb.REWARD_FLOATS["puma560_pose"]}
    for k, (lo, hi) in floats.items():
        section, name = k.split(".")
        assert lo <= tuned[section][name] <= hi, k
    # The dead zone stays within the position tolerance.
    assert floats["observation.dead_zone"][1] <= tuned["env"]["tolerance"]
