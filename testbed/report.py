"""Plain-text tables of run results, for the terminal."""

from __future__ import annotations

from typing import Any


def summary_table(summary: dict[str, Any]) -> str:
    """The run's headline numbers and one row of errors per estimator."""
    lidar = summary["lidar"]
    head = [
        f"scenario {summary['scenario']} (world {summary['world']}, seed {summary['seed']}): "
        f"{summary['sim_s']:.2f} s simulated in {summary['wall_s']:.2f} s, "
        f"{summary['distance_m']:.2f} m driven",
        f"goal reached: {'yes' if summary['goal_reached'] else 'no'} "
        f"({summary['goal_distance_m']:.3f} m from the goal), collisions: {summary['collisions']}, "
        f"in the loop: {summary['estimator_in_loop']}",
        f"lidar: {lidar['scans']} scans, {lidar['observations']} landmark observations, "
        f"longest stretch without one {lidar['longest_blind_s']:.1f} s",
        "",
    ]
    columns = ("rmse_x", "rmse_y", "rmse_theta", "rmse_pos", "mae_x", "mae_y", "mae_theta",
               "final_error_m", "cpu_s")
    titles = ("estimator", "rmse x", "rmse y", "rmse th", "rmse pos", "mae x", "mae y",
              "mae th", "final", "cpu s")
    rows = [titles] + [(name, *(f"{e[c]:.4f}" for c in columns))
                       for name, e in summary["estimators"].items()]
    widths = [max(len(row[i]) for row in rows) for i in range(len(titles))]
    lines = ["  ".join(cell.rjust(w) if i else cell.ljust(w)
                       for i, (cell, w) in enumerate(zip(row, widths, strict=True)))
             for row in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    units = "errors in m and rad; final: position error at the end [m]; cpu s: estimator time"
    return "\n".join(head + lines + ["", units])
