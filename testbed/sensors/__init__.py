"""Sensors: what a sensor is and gives (:mod:`~testbed.sensors.base`), the wheel encoders
(:mod:`~testbed.sensors.encoders`) and the ray-cast lidar (:mod:`~testbed.sensors.lidar`)."""
