"""Draw the ANEES of a sweep over time, with its 95% interval (``docs/results/index.md``).

    python docs/plot_anees.py RUNS_DIR OUT.png

RUNS_DIR is the ``--out`` folder of ``testbed sweep`` (it reads ``anees.csv`` and
``summary.json``). Needs matplotlib (``pip install '.[docs]'``).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np


def main(runs_dir: Path, out: Path) -> None:
    data = np.genfromtxt(runs_dir / "anees.csv", delimiter=",", names=True)
    summary = json.loads((runs_dir / "summary.json").read_text(encoding="utf-8"))
    figure, axes = plt.subplots(1, 2, figsize=(11, 3.6), sharex=True)
    for axis, key, title in ((axes[0], "anees", "position (2 dof)"),
                             (axes[1], "anees3", "pose (3 dof)")):
        lowest = np.inf
        for name in summary["estimators"]:  # every estimator of the sweep, plug-ins too
            axis.plot(data["t"], data[f"{name}{key}"], lw=1.2, label=name)
            lowest = min(lowest, float(np.nanmin(data[f"{name}{key}"])))
        e = next(iter(summary["estimators"].values()))
        axis.axhspan(e[f"{key}_low"], e[f"{key}_high"], color="#2a9d2a", alpha=0.15,
                     label="95% interval")
        axis.set_yscale("log")
        axis.set_ylim(max(1e-2, 0.5 * min(lowest, e[f"{key}_low"])), None)
        axis.set_xlabel("sim time [s]")
        axis.set_title(f"ANEES of the {title}, {summary['runs']} runs of {summary['scenario']}")
    axes[0].legend(fontsize=8, ncol=2)
    figure.tight_layout()
    figure.savefig(out, dpi=110)


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
