"""Reporting: episodes to convergence and its statistics (:mod:`.metrics`),
tables (:mod:`.tables`), and figures: learning curves and histograms
(:mod:`.curves`), the arm and its traces (:mod:`.arms`), a sweep's heatmaps
and curves (:mod:`.sweeps`), the arm's animation (:mod:`.animation`), and
the PNGs of a results folder (:mod:`.writers`); every episode as one long
table (:mod:`.long_table`), written as CSV or parquet (:mod:`.episodes`);
the analysis of notebooks/reward_exponents.ipynb (:mod:`.exponents`) and
its conclusions as text (:mod:`.exponent_text`)."""
