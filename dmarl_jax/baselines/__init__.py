"""Baselines the per-joint tabular learners are compared with (the ``baselines`` extra)."""
