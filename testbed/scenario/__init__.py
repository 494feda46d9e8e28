"""Scenario files read into a :class:`~testbed.config.types.Scenario`
(:mod:`~testbed.scenario.loading`), with the calibration file a scenario names
(:mod:`~testbed.scenario.calibration_file`)."""
