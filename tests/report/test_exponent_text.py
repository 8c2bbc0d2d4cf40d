"""dmarl_jax.report.exponent_text: the labels and the paragraphs the
notebook's conclusions are made of, read from statistics given by hand."""

from dmarl_jax.report import exponent_text as T


def stat(mean, low, high, converged=1.0):
    return {"mean_censored": mean, "cens_low": low, "cens_high": high, "converged": converged}


def test_labels_and_ci_text():
    assert T.ci_text(stat(52.14, 38.5, 65.25)) == "52.1 [38.5, 65.2]"
    assert T.setting_label({"reward.n": 2.0, "reward.step_beta": 1e-4}) == "n = 2, eq. (5) beta 0.0001"
    assert T.kind_label({"reward.kind": "discrete", "reward.step_value": -1.0}) == "discrete (1, -1, -1)"
    assert T.kind_label({"reward.kind": "authors"}) == "authors (elbow rule)"
    assert T.kind_label({"reward.kind": "continuous"}) == "continuous eq. (4)/(5)"
    assert "4 restarts x 20 episodes" in T.quick_note(4, 20)


def test_shapes_and_bonus_paragraphs():
    text = T.shapes_paragraph(0.5, 1.0, [0.5, 5.0], [3.1623, 1e5])
    assert "between 0.50 beta and 1.00 beta" in text and "3.16x to 1e+05x from d = 2 to d = 20" in text
    assert "n goes from 0.5 to 5" in text
    text = T.bonus_paragraph({"planar": 0.005, "scara": 5e6, "other": 1.0}, 10.0)
    assert "0.005 on the planar protocol, 5e+06 on the scara protocol" in text
    assert "the planar agents' returns are almost all eq. (5)" in text
    assert "the scara agents' almost all eq. (4) whenever they reach the goal" in text
    assert "the other agents' a mix of both equations" in text


def test_sweep_paragraph():
    ovs = [{"reward.n": n, "reward.step_beta": 1.0} for n in (0.0, 2.0, 5.0)]
    text = T.sweep_paragraph("planar", [stat(80, 70, 90), stat(50, 40, 60), stat(45, 35, 55)], ovs, 1, 30)
    assert text.startswith(
        "**planar, n x beta.** Censored mean episodes to convergence ranges from 45.0 [35.0, 55.0]"
        " (n = 5, eq. (5) beta 1) to 80.0 [70.0, 90.0] (n = 0, eq. (5) beta 1) over 3 settings"
    )
    assert "the reference n = 2, eq. (5) beta 1 gives 50.0 [40.0, 60.0]" in text
    assert text.endswith("1 of 2 settings differ detectably: faster none; slower n = 0, eq. (5) beta 1.")
    same = T.sweep_paragraph("scara", [stat(50, 40, 60)] * 3, ovs, 1, 30)
    assert "No setting differs detectably from it at 30 restarts: over n = 0 to 5" in same
    assert "ranges from 50.0 [40.0, 60.0] (n = 0, eq. (5) beta 1) to 50.0 [40.0, 60.0] (n = 5" in same  # ties: index


def test_common_beta_paragraph():
    s = stat(40.9, 29.8, 52.7)
    text = T.common_beta_paragraph([0.5, 1.0, 2.0], [s, s, s], [(30, []), (30, []), (29, [11])], 30)
    assert "in [0.5, 1.0, 2.0] left every run step-for-step identical to beta = 1 except 1/30 runs at beta 2" in text
    assert text.endswith("only the ratio of eq. (4)'s beta to eq. (5)'s can matter.")
    odd = T.common_beta_paragraph([1.0, 2.0], [s, stat(90, 80, 95)], [(30, []), (30, [])], 30)
    assert "identical to beta = 1, as" in odd and "inspect these runs" in odd


def test_noise_paragraph():
    text = T.noise_paragraph(
        "the planar protocol (n = 2, beta = 1)",
        {"section 2": stat(56.8, 43.6, 69.1), "section 4": stat(40.9, 29.8, 52.7)},
        30,
    )
    assert text.startswith("**Noise.** The planar protocol (n = 2, beta = 1) ran 2 times above")
    assert "56.8 [43.6, 69.1] (section 2), 40.9 [29.8, 52.7] (section 4)" in text
    assert "A spread of 15.9 episodes" in text and "30 restarts cannot resolve" in text


def test_kinds_paragraph_reads_the_claim():
    labels = ["authors (elbow rule)", "continuous eq. (4)/(5)", "discrete (1, 0, -1)", "discrete (1, -1, -1)"]
    cont, slow, same, fast = stat(50, 40, 60, 0.8), stat(90, 80, 95, 0.2), stat(55, 45, 65, 0.6), stat(10, 5, 20)
    both = T.kinds_paragraph("planar", labels, [same, cont, slow, slow])
    assert both.startswith("**planar, discrete vs continuous.** Continuous eq. (4)/(5): 50.0 [40.0, 60.0], 80% of runs")
    assert "discrete (1, 0, -1): 90.0 [80.0, 95.0], 20% converged (slower)" in both
    assert "the paper's claim holds: every discrete reward" in both
    assert both.endswith("(The protocol's elbow-rule reward: 55.0 [45.0, 65.0], 60% converged.)")
    part = T.kinds_paragraph("scara", labels[1:], [cont, same, slow])
    assert "(not detectably different)" in part and "elbow-rule" not in part
    assert (
        "holds only in part here: discrete (1, -1, -1) is detectably slower, the other discrete reward is not." in part
    )
    none = T.kinds_paragraph("scara", labels[1:], [cont, same, fast])
    assert "(faster)" in none and "the data do not support the paper's claim" in none
