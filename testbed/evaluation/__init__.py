"""Judging runs: the error metrics (:mod:`~testbed.evaluation.metrics`), the typed results of
a run and of a sweep (:mod:`~testbed.evaluation.summary`), a scenario's ``[expect]`` and its
check (:mod:`~testbed.evaluation.expect`), and the regression gate between two sweeps
(:mod:`~testbed.evaluation.compare`). Nothing here runs a simulation."""
