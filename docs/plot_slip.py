"""Draw the tyres' measured slip against the brush model's curve (``docs/model/tyre.md``).

    python docs/plot_slip.py OUT.png

Launches the nominal robot of ``benchmarks/slip.toml`` on uniform floors of friction 0.8, 0.4
and 0.2 (:func:`testbed.experiments.slip.slip_curve`, what ``benchmarks/slip.py`` prints) and
draws each launch's measured slip ratio against its force per unit load, over the model's
analytic curve for each floor. Needs matplotlib (``pip install '.[docs]'``); about ten seconds.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from testbed.experiments.slip import slip_curve
from testbed.scenario.loading import load_scenario
from testbed.sim.tyre import slip_of_force

ROOT = Path(__file__).resolve().parent.parent
FLOORS = ((0.8, "#1f77b4"), (0.4, "#2a9d2a"), (0.2, "#d62728"))


def main(out: Path) -> None:
    scenario = load_scenario(ROOT / "benchmarks" / "slip.toml")
    stiffness = scenario.robot.tyre.longitudinal
    figure, axis = plt.subplots(figsize=(7.5, 4.2))
    for mu, colour in FLOORS:
        launches, sliding = slip_curve(scenario, mu)
        friction = sliding.friction
        shares = np.linspace(0.0, 0.999, 200)
        axis.plot([100 * slip_of_force(s, stiffness, friction) for s in shares],
                  shares * friction, color=colour, lw=1.2,
                  label=f"brush model, mu {friction:g}")
        axis.plot([100 * m.slip_ratio for m in launches], [m.force_per_load for m in launches],
                  "o", color=colour, ms=5, label=f"measured launches, mu {friction:g}")
        axis.axhline(friction, color=colour, lw=0.6, ls=":")
    axis.set_xlim(0.0, 15.0)
    axis.set_ylim(0.0, 0.85)
    axis.set_xlabel("slip ratio (rim speed - ground speed) / ground speed [%]")
    axis.set_ylabel("drive force per unit load F / N")
    axis.set_title(f"Launches of the nominal robot at {scenario.rates.physics_hz} Hz: "
                   "slip against force")
    axis.legend(fontsize=8, ncol=2, loc="lower right")
    figure.tight_layout()
    figure.savefig(out, dpi=110)


if __name__ == "__main__":
    main(Path(sys.argv[1]))
