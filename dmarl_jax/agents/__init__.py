"""Tabular agents: TD errors and targets of one transition, epsilon-greedy
selection, schedules, and the learners and architectures as values
(:mod:`dmarl_jax.agents.learners`, :mod:`dmarl_jax.agents.architectures`)."""
