"""The tyres' slip against the force they give: measured launches beside the model's curve.

Run on demand: ``python benchmarks/slip.py [SCENARIO] [--rate HZ]`` (about 10 seconds). The
nominal robot of ``benchmarks/slip.toml`` launches straight from rest on uniform floors of
friction 0.8, 0.4 and 0.2: first past the floor's limit, which measures the most the robot can
accelerate there (the rear caster takes load as it does), then at fixed accelerations of 10% to
97% of that. For each launch it prints the measured force per unit load F/N,
its share of the limit, the measured slip ratio and the brush model's slip at that F/N
(:func:`testbed.sim.tyre.slip_of_force`), and their ratio. Measured from the simulator's truth
(:mod:`testbed.experiments.slip`), not from the tyre model's own numbers.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
from pathlib import Path

from testbed.experiments.slip import Launch, slip_curve
from testbed.scenario.loading import load_scenario
from testbed.sim.tyre import slip_of_force

FLOORS = (0.8, 0.4, 0.2)
SLIDING = 0.995  # of the limit: the tyre slides, and the slip is the launch's, not the curve's


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", nargs="?", type=Path,
                        default=Path(__file__).with_name("slip.toml"))
    parser.add_argument("--rate", type=int, default=None, help="physics rate [Hz]")
    args = parser.parse_args()
    base = load_scenario(args.scenario)
    if args.rate:
        base = dataclasses.replace(base, rates=dataclasses.replace(base.rates,
                                                                   physics_hz=args.rate))
    stiffness = base.robot.tyre.longitudinal
    print(f"physics {base.rates.physics_hz} Hz, longitudinal slip stiffness {stiffness} per "
          "unit load")
    print(f"{'mu':>4} {'a [m/s^2]':>9} {'F/N':>6} {'F/muN':>6} {'slip %':>8} {'model %':>8} "
          f"{'ratio':>6}")
    worst, graded = 0.0, True
    for mu in FLOORS:
        launches, sliding = slip_curve(base, mu)
        for measured in (*launches, sliding):
            print(row(measured, stiffness))
        for measured in launches:
            if measured.share_of_limit <= 0.9:
                model = slip_of_force(measured.share_of_limit, stiffness, measured.friction)
                worst = max(worst, abs(measured.slip_ratio / model - 1.0))
        slips = [m.slip_ratio for m in (*launches, sliding)]
        graded = graded and all(b > a for a, b in itertools.pairwise(slips))
    print(f"up to 90% of the limit the measured slip is within {worst:.1%} of the model's; "
          f"{'it grows with every launch, no cliff' if graded else 'it is NOT graded'}")


def row(measured: Launch, stiffness: float) -> str:
    """One launch's line of the table."""
    used = measured.share_of_limit
    if used < SLIDING:
        model = slip_of_force(used, stiffness, measured.friction)
        model_text, ratio = f"{100 * model:8.3f}", f"{measured.slip_ratio / model:6.3f}"
    else:
        model_text, ratio = f"{'sliding':>8}", f"{'':>6}"
    return (f"{measured.friction:4.2f} {measured.acceleration_m_s2:9.3f} "
            f"{measured.force_per_load:6.3f} {used:6.1%} {100 * measured.slip_ratio:8.3f} "
            f"{model_text} {ratio}")

if __name__ == "__main__":
    main()
