"""Colours, one palette for the PyBullet bodies and the Rerun recordings alike: RGB 0-255."""

from __future__ import annotations

Colour = tuple[int, int, int]

TRUTH: Colour = (40, 200, 60)
WALL: Colour = (140, 140, 155)
OBSTACLE: Colour = (190, 140, 90)
LANDMARK: Colour = (245, 190, 25)
BOUNDS: Colour = (90, 90, 90)
ROUTE: Colour = (220, 60, 60)
TARGET: Colour = (255, 60, 60)
OBSERVATION: Colour = (255, 0, 200)
ZONE_RGBA = (80, 150, 255, 90)
FOOTPRINT_RGBA = (255, 120, 60, 160)
TREE_RGBA = (120, 120, 160, 90)
RAY_HIT_RGBA = (255, 60, 60, 110)
RAY_MISS_RGBA = (255, 140, 140, 40)
FAULT: Colour = (255, 120, 0)  # a fault: where it struck, the robot's path while it lasted
FALSE_RETURN: Colour = (255, 255, 255)  # a false detection (a chair's leg, a fault's return)
WRONG_PAIRING: Colour = (255, 40, 40)  # a detection the in-loop estimator paired wrongly
UNPAIRED: Colour = (150, 150, 150)  # a detection of a pole that it left unpaired
PERSON: Colour = (120, 200, 255)  # someone walking through the world
BEAM_RGBA: tuple[int, int, int, int] = (255, 120, 200, 160)  # a beam AMCL weighed
RELOCALISED: Colour = (255, 230, 0)  # the in-loop estimate moved by a relocalisation
LEFT: Colour = (235, 120, 30)  # the left wheel's series: measured
LEFT_LIGHT: Colour = (250, 200, 140)  # and commanded
RIGHT: Colour = (40, 120, 230)  # the right wheel's
RIGHT_LIGHT: Colour = (150, 200, 250)

# the shipped estimators' own colours, and those handed in turn to estimators without one
ODOMETRY: Colour = (235, 235, 235)
EKF: Colour = (230, 140, 20)
UKF: Colour = (60, 120, 230)
FAUKF: Colour = (0, 200, 220)
AUKF: Colour = (170, 60, 200)
AMCL: Colour = (60, 190, 110)
MORE_ESTIMATORS: tuple[Colour, ...] = ((240, 90, 120), (150, 210, 70), (250, 210, 60),
                                       (120, 110, 255), (120, 70, 30), (255, 150, 200))


def unit_rgba(colour: Colour, alpha: float = 1.0) -> tuple[float, float, float, float]:
    """A colour as PyBullet takes it: four floats in [0, 1]."""
    return colour[0] / 255.0, colour[1] / 255.0, colour[2] / 255.0, alpha
