"""What each estimator costs per predict and per update, replaying one recorded sensor stream.

Run on demand: ``python benchmarks/estimators.py``. One run of the ``paper`` scenario records
the stream (encoder increments every tick; every scan, the landmark observations and the whole
scan); each estimator then replays it REPEATS times, the estimators taking turns (so that the
machine's speed, drifting during the run, weighs on all alike), and the median is printed. An
update is everything a scan costs the estimator: AMCL's is its scan's weighing (``update_scan``)
with the landmarks' NIS. Also: the FAUKF's cost against the UKF's (budget: at most 1.15
times), our UKF's predict-update cycle against filterpy's ``UnscentedKalmanFilter`` on the same
stream with the same sigma points (goal: at least 5 times cheaper), and AMCL's scan update at
500 particles and 60 beams (budget: at most 2 ms). All figures come from this one run.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from testbed import models
from testbed.estimators.ukf import state_mean
from testbed.loop.estimation import build_estimators
from testbed.loop.run import run_scenario
from testbed.models import range_bearing_mean, range_bearing_residual
from testbed.scenario.loading import find_scenario, load_scenario
from testbed.sensors.lidar import lidar_noise

REPEATS = 15


def record_stream(scenario):
    """Each control tick's wheel distances and, on a scan, the lidar's reading (its landmark
    measurement and its whole scan)."""
    result = run_scenario(scenario)
    scans = {round(r.t * scenario.rates.control_hz): r for r in result.readings["lidar"]}
    stream = [(u, scans.get(k)) for k, u in enumerate(result.encoders)]
    assert sum(m is not None for _, m in stream) == len(result.scans)
    return stream


def replay_once(estimator, stream) -> tuple[float, float, int, int]:
    """Seconds spent in predict and in update over the stream, and the call counts."""
    p_time = u_time = 0.0
    predicts = updates = 0
    weigh = getattr(estimator, "update_scan", None)
    for k, (u, reading) in enumerate(stream):
        if k > 0:
            began = time.perf_counter()
            estimator.predict(u)
            p_time += time.perf_counter() - began
            predicts += 1
        if reading is not None:
            began = time.perf_counter()
            estimator.update(reading.measurement)
            if weigh is not None:
                weigh(reading.scan)
            u_time += time.perf_counter() - began
            updates += 1
    return p_time, u_time, predicts, updates


def replay(makers: dict[str, Callable[[], object]], stream,
           ) -> dict[str, tuple[float, float, int, int]]:
    """Median seconds in predict and in update for each estimator, and the call counts. The
    estimators take turns, one replay each a round, so that the machine's speed drifting
    during the run weighs on all of them alike and their ratios hold."""
    times: dict[str, list[tuple[float, float, int, int]]] = {name: [] for name in makers}
    for _ in range(REPEATS):
        for name, make in makers.items():
            times[name].append(replay_once(make(), stream))
    return {name: (statistics.median(t[0] for t in runs), statistics.median(t[1] for t in runs),
                   runs[0][2], runs[0][3]) for name, runs in times.items()}


class FilterpyUKF:
    """filterpy's UKF set up as ours: same models, sigma points, means and residuals."""

    def __init__(self, ours) -> None:
        sigma = ours.sigma
        self.q = ours.process_cov

        def x_residual(a, b):
            d = a - b
            d[2] = models.wrap_angle(d[2])
            return d

        self.kf = UnscentedKalmanFilter(
            dim_x=3, dim_z=2, dt=0.02, fx=lambda x, dt, u: models.motion(x, u, ours.wheel_base),
            hx=lambda x, at: models.measure(x, at).ravel(),
            points=MerweScaledSigmaPoints(3, sigma.alpha, sigma.beta, sigma.kappa,
                                          subtract=x_residual),
            x_mean_fn=state_mean,
            z_mean_fn=lambda s, w: range_bearing_mean(s.reshape(len(s), -1, 2), w).ravel(),
            residual_x=x_residual,
            residual_z=lambda a, b: range_bearing_residual(a.reshape(-1, 2),
                                                           b.reshape(-1, 2)).ravel())
        self.kf.x, self.kf.P = ours.x.copy(), ours.P.copy()

    def predict(self, u) -> None:
        self.kf.Q = self.q(self.kf.x, u, u)  # speed_turn noise: no memory
        self.kf.predict(u=u)

    def update(self, measurement) -> None:
        if len(measurement):
            self.kf.update(measurement.z.ravel(),
                           R=np.kron(np.eye(len(measurement)), measurement.R),
                           at=measurement.args)


def main() -> None:
    scenario = load_scenario(find_scenario("paper"))
    stream = record_stream(scenario)
    config = scenario.estimators
    start = np.array(scenario.start)

    noise = {models.RANGE_BEARING.name: lidar_noise(scenario)}

    def make(name):
        return lambda: build_estimators(config, start, 0.05, 0.02, noise, 0,
                                        scenario.path, world=scenario.world)[name]

    scans = [r.measurement for _, r in stream if r is not None]
    print(f"stream: {len(stream)} ticks, {len(scans)} scans, "
          f"{sum(len(m) for m in scans)} landmark observations; median of {REPEATS} replays")
    print(f"{'estimator':<10} {'us/predict':>10} {'us/update':>10} {'total ms':>9}")
    makers: dict[str, Callable[[], object]] = {name: make(name) for name in config.names}
    makers["filterpy"] = lambda: FilterpyUKF(make("ukf")())
    totals, per_update = {}, {}
    for name, (p, u, n_p, n_u) in replay(makers, stream).items():
        totals[name] = p + u
        per_update[name] = u / n_u
        print(f"{name:<10} {p / n_p * 1e6:>10.1f} {u / n_u * 1e6:>10.1f} {(p + u) * 1e3:>9.2f}")
    ratio = totals["faukf"] / totals["ukf"]
    print(f"\nFAUKF / UKF time: {ratio:.3f} (budget 1.15: {'ok' if ratio <= 1.15 else 'OVER'}; "
          f"the paper's was 4.4)")
    speedup = totals["filterpy"] / totals["ukf"]
    print(f"filterpy UKF / our UKF time: {speedup:.2f} (goal >= 5: "
          f"{'ok' if speedup >= 5 else 'SHORT'})")
    cost = amcl_scan_update_ms(scenario)
    print(f"AMCL scan update, 500 particles and 60 beams: {cost:.2f} ms (budget 2: "
          f"{'ok' if cost <= 2.0 else 'OVER'}), {cost / 1e3 / per_update['ukf']:.0f} times the "
          "UKF's update")


def amcl_scan_update_ms(scenario) -> float:
    """Median milliseconds of one AMCL scan update (motion, weighing, resampling) at exactly
    500 particles and 60 beams that all return, in the scenario's world."""
    from testbed.config.types import AmclParams
    from testbed.estimators.amcl import AMCL
    from testbed.worlds.grid import world_grid

    params = AmclParams(min_particles=500, max_particles=500, max_beams=60, update_min_d=0.0)
    grid = world_grid(scenario.world, scenario.estimators.map_resolution)
    angles = np.linspace(-np.pi / 4, np.pi / 4, 60)
    scan = models.LaserScan(0.0, angles, np.full(60, 0.3), np.ones(60, dtype=bool), 0.5,
                            np.tile([0.02, 0.0, 0.0], (60, 1)))
    times = []
    for _ in range(REPEATS):
        amcl = AMCL(np.array(scenario.start), np.diag([1e-4, 1e-4, 3e-4]), 0.05, grid, params,
                    np.random.default_rng(0))
        amcl.update_scan(scan)
        began = time.perf_counter()
        for _ in range(50):
            amcl.predict(np.array([0.005, 0.005]))
            amcl.update_scan(scan)
        times.append((time.perf_counter() - began) / 50)
    return 1e3 * statistics.median(times)


if __name__ == "__main__":
    main()
