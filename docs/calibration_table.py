"""The table of the shipped calibrations, made from the files themselves
(``docs/model/calibration.md``): ``python docs/calibration_table.py`` prints it, and
``docs/results.py`` writes it into the page."""

from __future__ import annotations

import tomllib

from testbed.config import resources
from testbed.scenario.loading import calibration_named


def table() -> list[str]:
    """One row per shipped calibration: what it measured, and the scenarios that use it."""
    users: dict[str, list[str]] = {}
    for name in resources.shipped_names("scenario"):
        named = calibration_named(resources.data_dir("scenario") / f"{name}.toml")
        if named is not None:
            users.setdefault(named, []).append(f"`{name}`")
    lines = ["| calibration (used by) | range sd [mm] | bearing sd [deg] | range, bearing bias | "
             "wheel radii l, r [mm] | wheel base [mm] | floor [um], k, c, common | "
             "scales (slip, common) | replayed NEES pos, pose (unscaled) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for name in resources.shipped_names("calibration"):
        with (resources.data_dir("calibration") / f"{name}.toml").open("rb") as handle:
            c = tomllib.load(handle)
        lidar, kin, q = c["lidar"], c["kinematics"], c["process_noise"]
        fit = c["fit"]["process_noise"]
        pos, pose = fit["replayed_nees_position_pose"]
        pos0, pose0 = fit["replayed_nees_position_pose_unscaled"]
        slip, common = fit["variance_scales_slip_common"]
        lines.append(f"| `{name}` ({', '.join(users.get(name, []))}) "
              f"| {1e3 * lidar['range_sigma_m']:.1f} | {lidar['bearing_sigma_deg']:.3f} "
              f"| {1e3 * lidar['range_bias_m']:+.1f} mm, {lidar['bearing_bias_deg']:+.3f} deg "
              f"| {1e3 * kin['wheel_radius_l_m']:.4f}, {1e3 * kin['wheel_radius_r_m']:.4f} "
              f"| {1e3 * kin['wheel_base_m']:.3f} "
              f"| {1e6 * q['wheel_floor_m']:.1f}, {q['wheel_k']:.2g}, {q['wheel_c']:.3g}, "
              f"{q['wheel_common']:.3g} | {slip:g}, {common:g} "
              f"| {pos:.2f}, {pose:.2f} ({pos0:.2f}, {pose0:.2f}) |")
    return lines


def main() -> None:
    print("\n".join(table()))


if __name__ == "__main__":
    main()
