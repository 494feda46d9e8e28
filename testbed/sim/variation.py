"""A slightly different robot in every run, as real robots built to one drawing differ.

:func:`draw_deviation` draws how the robot of one run differs from the nominal one (wheel radii,
effective wheel base, tyre friction and stiffness, mass, centre of mass, motor gains) from the
run's robot stream (:func:`testbed.core.streams.stream`), so that changing a sensor's noise never
changes the robot. :func:`varied_urdf` writes the per-run copy of the URDF with the geometric
and mass deviations built in; the tyres and motor gains are applied by
:class:`testbed.sim.robot.Robot` at run time. The estimators and the controller keep the nominal
values, as the software of a real robot keeps the values of its drawing until someone
calibrates it.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from testbed.config.types import RobotDeviation, RobotVariation
from testbed.core.files import read_bounded

MAX_URDF_BYTES = 16_000_000  # a robot's URDF, at most (PyBullet reads it whole)
CLIP_SD = 3.0  # draws are clipped to this many standard deviations: no robot is built absurd


def draw_deviation(variation: RobotVariation, rng: np.random.Generator) -> RobotDeviation:
    """One robot's deviations. Always thirteen draws in a fixed order, whatever the standard
    deviations, so that setting one to zero leaves the others' draws where they were (the
    tyres' stiffness came last, so the first eleven are the draws they always were).

    The two wheels share one radius deviation (``wheel_radius``: wheels of one batch) and add
    each its own (``wheel_mismatch``), which alone turns the robot: on a 5 cm wheel base a
    left-right difference of 0.1% turns it 1.1 degrees a metre."""
    z = np.clip(rng.standard_normal(13), -CLIP_SD, CLIP_SD)
    v = variation

    def factor(*terms: tuple[int, float]) -> float:
        return float(1.0 + sum(sd * z[i] for i, sd in terms))

    return RobotDeviation(
        wheel_radius=(factor((0, v.wheel_radius), (1, v.wheel_mismatch)),
                      factor((0, v.wheel_radius), (2, v.wheel_mismatch))),
        wheel_base=factor((3, v.wheel_base)),
        tyre_friction=(factor((4, v.tyre_friction)), factor((5, v.tyre_friction))),
        mass=factor((6, v.mass)),
        com_offset=(float(v.com_offset * z[7]), float(v.com_offset * z[8])),
        motor_gain=(factor((9, v.motor_gain)), factor((10, v.motor_gain))),
        tyre_stiffness=(factor((11, v.tyre_stiffness)), factor((12, v.tyre_stiffness))),
    )


def _floats(text: str | None, count: int, what: str) -> list[float]:
    values = [float(t) for t in (text or " ".join(["0"] * count)).split()]
    if len(values) != count:
        raise ValueError(f"{what}: expected {count} numbers, not {text!r}")
    return values


def _format(values: list[float]) -> str:
    return " ".join(repr(float(v)) for v in values)


def varied_urdf(urdf: Path, deviation: RobotDeviation, wheel_joints: tuple[str, str]) -> str:
    """The text of a copy of ``urdf`` with ``deviation`` built in:
    - each wheel's collision sphere (and its visual cylinder) scaled by its radius factor;
    - the two wheel joints moved apart or together about their midpoint by the wheel-base
      factor, keeping the midpoint (the base frame's origin) where it was;
    - every link's mass and inertia scaled by the mass factor;
    - the parent link's (the chassis') centre of mass moved by the offset.
    Relative mesh file names are made absolute, so the copy may live anywhere.

    Raises ValueError naming what it cannot find.
    """
    root = ET.fromstring(read_bounded(urdf, MAX_URDF_BYTES))
    for mesh in root.iter("mesh"):
        name = mesh.get("filename", "")
        if name and "://" not in name and not Path(name).is_absolute():
            mesh.set("filename", str((urdf.parent / name).resolve()))
    links = {link.get("name"): link for link in root.iter("link")}
    joints = {joint.get("name"): joint for joint in root.iter("joint")}
    wheel_joints_found = []
    for name in wheel_joints:
        joint = joints.get(name)
        if joint is None:
            raise ValueError(f"no joint {name!r}")
        wheel_joints_found.append(joint)
    origins = []
    for joint in wheel_joints_found:
        origin = joint.find("origin")
        if origin is None:
            origin = ET.SubElement(joint, "origin")
        origins.append((origin, _floats(origin.get("xyz"), 3, f"joint {joint.get('name')} xyz")))
    mid = [(a + b) / 2 for a, b in zip(origins[0][1], origins[1][1], strict=True)]
    for origin, xyz in origins:
        origin.set("xyz", _format([m + (c - m) * deviation.wheel_base
                                   for m, c in zip(mid, xyz, strict=True)]))
    for joint, scale in zip(wheel_joints_found, deviation.wheel_radius, strict=True):
        child = joint.find("child")
        link = links.get(child.get("link") if child is not None else None)
        if link is None:
            raise ValueError(f"joint {joint.get('name')!r} has no child link")
        for part in (*link.findall("collision"), *link.findall("visual")):
            for shape in part.iter():
                if shape.tag in ("sphere", "cylinder") and shape.get("radius") is not None:
                    shape.set("radius", repr(float(shape.get("radius", "0")) * scale))
    for link in links.values():
        inertial = link.find("inertial")
        if inertial is None:
            continue
        mass = inertial.find("mass")
        if mass is not None:
            mass.set("value", repr(float(mass.get("value", "0")) * deviation.mass))
        inertia = inertial.find("inertia")
        if inertia is not None:
            for key in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"):
                if inertia.get(key) is not None:
                    inertia.set(key, repr(float(inertia.get(key, "0")) * deviation.mass))
    parent = wheel_joints_found[0].find("parent")
    chassis = links.get(parent.get("link") if parent is not None else None)
    if chassis is None:
        raise ValueError(f"joint {wheel_joints[0]!r} has no parent link")
    inertial = chassis.find("inertial")
    if inertial is None:
        raise ValueError(f"link {chassis.get('name')!r} has no inertial")
    origin = inertial.find("origin")
    if origin is None:
        origin = ET.SubElement(inertial, "origin")
    x, y, z = _floats(origin.get("xyz"), 3, f"link {chassis.get('name')} inertial xyz")
    origin.set("xyz", _format([x + deviation.com_offset[0], y + deviation.com_offset[1], z]))
    return ET.tostring(root, encoding="unicode")
