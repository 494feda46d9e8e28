"""The closed loop, as stages with one job each; :func:`testbed.loop.run.run_scenario` calls them
in turn every control tick.

- :mod:`~testbed.loop.sensing`: the sensors, each at its own rate (encoders, lidar, noise);
- :mod:`~testbed.loop.estimation`: every estimator's predict and update on the same readings,
  its CPU time and its diagnostics;
- :mod:`~testbed.loop.navigation`: the first plan, the replanning policy and the controller;
- :mod:`~testbed.loop.actuation`: wheel commands, physics steps, and monitoring the truth
  (pose, collisions, tilt);
- :mod:`~testbed.loop.trace`: each tick's rows, gathered into the
  :class:`~testbed.loop.trace.RunResult` and its summary.
"""
