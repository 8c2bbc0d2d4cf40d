"""Reporting: episodes to convergence and its statistics (:mod:`.metrics`),
tables (:mod:`.tables`), and one set of figures (:mod:`.figures`)."""
