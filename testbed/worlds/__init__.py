"""Worlds: world files read into a :class:`~testbed.config.types.World`
(:mod:`~testbed.worlds.loading`), their 2-D footprint (:mod:`~testbed.worlds.footprint`),
worlds generated from a seed (:mod:`~testbed.worlds.generate`), and worlds made from a ROS
map_server map (:mod:`~testbed.worlds.occupancy` reads the map, :mod:`~testbed.worlds.from_map`
turns the grid into boxes and poles)."""
