"""Many runs at once: Monte Carlo sweeps over seeds (:mod:`~testbed.experiments.sweep`),
``testbed check``'s suite of scenarios judged by their ``[expect]``
(:mod:`~testbed.experiments.suite`), and the calibration of a robot and its lidar against
ground truth (:mod:`~testbed.experiments.calibrate`, with the manoeuvres it drives:
:mod:`~testbed.experiments.manoeuvres`)."""
