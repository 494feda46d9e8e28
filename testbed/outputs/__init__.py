"""What a run writes: Rerun recordings (:mod:`~testbed.outputs.recording`, the one module that
imports rerun, with :mod:`~testbed.outputs.legends` placing its plots' legends), results JSON,
TUM and CSV files written atomically (:mod:`~testbed.outputs.export`), and terminal tables
(:mod:`~testbed.outputs.report`)."""
