"""Path planning: the configuration space (:mod:`~testbed.planning.cspace`), OMPL's planners
(:mod:`~testbed.planning.ompl`, the one module that imports ompl), and the exact shortest path
they are measured against (:mod:`~testbed.planning.visibility`)."""
