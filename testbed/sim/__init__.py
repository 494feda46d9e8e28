"""The physics: the PyBullet connection (:mod:`~testbed.sim.physics`, the one module that
imports pybullet), a world's bodies (:mod:`~testbed.sim.scene`), the robot with its motors and
tyres (:mod:`~testbed.sim.robot`), how the robot of one run differs from the drawing
(:mod:`~testbed.sim.variation`), the effects of a scenario's faults
(:mod:`~testbed.sim.faults`), and one simulation that owns its client
(:mod:`~testbed.sim.simulation`)."""
