"""experiments/ppo_search.py's choice of the best candidate: the lowest
censored score, ties (no seed converged) broken by the final success."""

import pytest
from builders import load_script


@pytest.fixture(scope="module")
def ps():
    return load_script("experiments/ppo_search.py")


def test_the_lowest_score_wins_whatever_the_final_success(ps):
    assert ps.best_of([300.0, 100.0, 200.0], [0.9, 0.1, 0.5]) == 1


def test_equal_scores_go_to_the_higher_final_success_then_the_lower_index(ps):
    assert ps.best_of([500.0, 500.0, 500.0], [0.2, 0.6, 0.4]) == 1
    assert ps.best_of([500.0, 500.0, 500.0], [0.3, 0.3, 0.3]) == 0


def test_a_censored_score_counts_unconverged_seeds_as_the_budget(ps):
    s = {"converged": 0.5, "env_steps_mean": 200.0}
    assert ps.censored_steps(s, 1000) == pytest.approx(0.5 * 200 + 0.5 * 1000)
    assert ps.censored_steps({"converged": 0.0, "env_steps_mean": float("nan")}, 1000) == 1000
