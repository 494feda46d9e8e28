"""The ``testbed`` command (:mod:`~testbed.cli.main`, a thin layer) and what each of its
verbs does as library calls (:mod:`~testbed.cli.jobs`)."""
