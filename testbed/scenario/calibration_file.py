"""Calibration files: what ``testbed calibrate`` measured, read back for the estimators.

A file holds ``[lidar]`` (each landmark observation's range and bearing error: standard
deviation and bias), ``[kinematics]`` (the wheel radii and wheel base of the odometry as the
robot really drives), ``[process_noise]`` (the wheel-slip model and its fitted parameters) and
``[fit]``: how the fit was made (scenario, routes, robots, residuals), which is for people and
is not read. A scenario names one with ``estimators.calibration``; explicit keys in the
scenario still override what it sets (``docs/model/calibration.md``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from testbed.config.fields import Fields, load_toml
from testbed.config.toml_writer import toml_text
from testbed.config.types import DEFAULT_PROCESS_NOISE, Calibration, Kinematics, ProcessNoiseConfig


def read_calibration(path: Path) -> Calibration:
    """Read and check a calibration file; a problem is a one-line ConfigError."""
    root = Fields(load_toml(path), path)
    lidar = root.table("lidar", required=True)
    range_sigma = lidar.number("range_sigma_m", positive=True, maximum=1e3)
    bearing_sigma = lidar.number("bearing_sigma_deg", positive=True, maximum=180.0)
    range_bias = lidar.number("range_bias_m", minimum=-1e3, maximum=1e3)
    bearing_bias = lidar.number("bearing_bias_deg", minimum=-180.0, maximum=180.0)
    lidar.finish()
    kin = root.table("kinematics", required=True)
    kinematics = Kinematics(kin.number("wheel_radius_l_m", positive=True, maximum=10.0),
                            kin.number("wheel_radius_r_m", positive=True, maximum=10.0),
                            kin.number("wheel_base_m", positive=True, maximum=100.0))
    kin.finish()
    noise = root.table("process_noise", required=True)
    process = ProcessNoiseConfig(
        model=noise.string("model", choices=("wheel",)),
        sigma_v=DEFAULT_PROCESS_NOISE.sigma_v, sigma_gamma=DEFAULT_PROCESS_NOISE.sigma_gamma,
        wheel_k=noise.number("wheel_k", minimum=0.0, maximum=1e3),
        wheel_floor=noise.number("wheel_floor_m", positive=True, maximum=1e3),
        wheel_c=noise.number("wheel_c", minimum=0.0, maximum=1e3),
        wheel_common=noise.number("wheel_common", minimum=0.0, maximum=1e3),
        per_friction=noise.boolean("per_friction"))
    noise.finish()
    root.table("fit")  # how it was made: for people, not read
    root.finish()
    return Calibration(path, range_sigma, math.radians(bearing_sigma), range_bias,
                       math.radians(bearing_bias), kinematics, process)


def calibration_text(header: str, tables: dict[str, dict[str, Any]]) -> str:
    """A calibration file's text: ``header`` as comment lines, then each table in order
    (nested dicts become sub-tables)."""
    return toml_text(header, tables=tables)
