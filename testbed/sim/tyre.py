"""The tyre-floor force: a brush model of combined slip, solved implicitly with the step.

Pure functions; :class:`testbed.sim.robot.Robot` applies the force at each point where a
wheel's tread meets the floor every physics step, with PyBullet's own friction at the tyre off.

**The model.** The brush model (Pacejka, *Tyre and Vehicle Dynamics*, 3rd ed., section 3.2:
the isotropic brush with a parabolic pressure distribution) gives a tyre's force from its
theoretical slip ``sigma`` (the slip velocity over the rolling speed, longitudinal and
lateral), its load ``N`` and the friction coefficient ``mu``. With ``C`` the slip stiffness
(force per unit slip) and ``theta = C / (3 mu N)``::

    |F| = mu N (3 theta s - 3 (theta s)^2 + (theta s)^3)   for theta s < 1, s = |sigma|
    |F| = mu N                                               beyond (the whole patch slides)

directed against the slip. It is linear, ``C s``, at small slip, and bends smoothly into the
friction limit: a graded curve with no cliff, where rigid Coulomb friction gives no slip at
all below the limit and full sliding at it.

**The solve.** Applied explicitly (the force from this step's slip velocity) the stiff small
slip end is unstable unless ``c dt w < 2``, with ``c = C / v`` the force per slip velocity
and ``w`` the contact's inverse effective mass (for this robot's wheel about 108 kg^-1, its
spin inertia dominating): at 250 Hz that bounds C / v below 4.6 N s/m, far below a rubber
tyre's. Solved implicitly, the force is the one that the slip velocity *after* the step,
``v_slip + dt w F``, gives: unconditionally stable, and exact at the end of the step for a
contact that nothing else pushes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from testbed.config.types import Tyre


def brush_force(sigma_x: float, sigma_y: float, mu: float, load: float, tyre: Tyre
                ) -> tuple[float, float]:
    """The force [N] on the tyre, longitudinal and lateral, from its theoretical slip
    ``(sigma_x, sigma_y)`` (slip velocity over rolling speed, each way), against the slip."""
    if load <= 0.0 or mu <= 0.0:
        return 0.0, 0.0
    cx, cy = tyre.longitudinal * load, tyre.cornering * load
    # the isotropic brush takes one stiffness; anisotropic: scale each way to it
    ux, uy = cx * sigma_x, cy * sigma_y  # [N] the force each way were the patch all grip
    linear = math.hypot(ux, uy)
    if linear == 0.0:
        return 0.0, 0.0
    limit = mu * load
    q = linear / (3.0 * limit)
    magnitude = limit if q >= 1.0 else limit * (3.0 * q - 3.0 * q * q + q * q * q)
    return -magnitude * ux / linear, -magnitude * uy / linear


def slip_of_force(share: float, tyre_stiffness: float, mu: float) -> float:
    """The analytic slip (longitudinal, alone) at which the brush gives ``share`` of its
    friction limit, ``F / (mu N)``, with stiffness ``tyre_stiffness`` per unit load: the curve
    a benchmark's measured slip is compared with. ``share`` must be below 1."""
    if not 0.0 <= share < 1.0:
        raise ValueError(f"share must lie in [0, 1), not {share}")
    # |F| / (mu N) = 1 - (1 - q)^3  =>  q = 1 - (1 - share)^(1/3), q = C s / (3 mu N)
    q = 1.0 - (1.0 - share) ** (1.0 / 3.0)
    return 3.0 * mu * q / tyre_stiffness


def implicit_force(slip_velocity: tuple[float, float], rolling_speed: float, mu: float,
                   load: float, inverse_mass: tuple[float, float], dt: float, tyre: Tyre,
                   iterations: int = 12, drift: tuple[float, float] = (0.0, 0.0)
                   ) -> tuple[float, float]:
    """The force [N] (longitudinal, lateral) the brush gives for the slip velocity at the end
    of the step, of a tyre meeting the floor at one point: :func:`implicit_tread_forces` of
    that one point."""
    return implicit_tread_forces((slip_velocity,), (drift,), rolling_speed, mu, load,
                                 inverse_mass, dt, tyre, iterations)[0]


def implicit_tread_forces(slip_velocities: Sequence[tuple[float, float]],
                          drifts: Sequence[tuple[float, float]], rolling_speed: float,
                          mu: float, point_load: float, inverse_mass: tuple[float, float],
                          dt: float, tyre: Tyre, iterations: int = 12
                          ) -> list[tuple[float, float]]:
    """The forces [N] (longitudinal, lateral) at each point where one tyre meets the floor,
    each with ``point_load``, for the slip velocities at the end of the step.

    ``slip_velocities`` [m/s] are each point's now, ``drifts`` what the motor and the rest of
    the robot do to each over the step, ``inverse_mass`` [1/kg] the wheel contact's, each way,
    and ``rolling_speed`` [m/s] the speed the slip is taken over. The points share one wheel:
    every point's force moves every point's slip alike, so the slips at the end differ by what
    they differ now, and one slip is unknown, that of the first point ``e``::

        e = v_0 + d_0 + dt w sum_i brush(e + (v_i + d_i) - (v_0 + d_0))

    solved by Newton's method, its Jacobian the brush's own derivative, from ``e = v_0 + d_0``.
    The brush's force never grows against the slip, so the equation has one root; a step that
    would not reduce the residual is halved. ``iterations`` bounds the work."""
    speed = max(abs(rolling_speed), tyre.rolling_floor_m_s)
    if point_load <= 0.0 or mu <= 0.0:
        return [(0.0, 0.0)] * len(slip_velocities)
    free = [(vx + dx, vy + dy) for (vx, vy), (dx, dy) in zip(slip_velocities, drifts,
                                                             strict=True)]
    bx, by = free[0]
    apart = [(fx - bx, fy - by) for fx, fy in free]
    if all(fx == 0.0 and fy == 0.0 for fx, fy in free):
        return [(0.0, 0.0)] * len(slip_velocities)
    wx, wy = inverse_mass

    def forces(ex: float, ey: float) -> list[tuple[float, float]]:
        return [brush_force((ex + ax) / speed, (ey + ay) / speed, mu, point_load, tyre)
                for ax, ay in apart]

    # the residual and its Jacobian run a few times a step for each tyre: the brush written
    # out in them as F = -(1 - q + q^2 / 3) u below the limit (mu N q (3 - 3 q + q^2) along
    # u / |u|, as brush_force has it) and -mu N u / |u| beyond, with u the force were the
    # patch all grip and q = |u| / (3 mu N)
    gain_x = tyre.longitudinal * point_load / speed  # [N s/m] u per slip velocity, each way
    gain_y = tyre.cornering * point_load / speed
    limit = mu * point_load
    third = 3.0 * limit
    kx, ky = dt * wx, dt * wy  # [m/s per N] slip velocity per force over the step

    def residual(ex: float, ey: float) -> tuple[float, float, float, float, float, float]:
        fx = fy = 0.0  # the tread's force
        dxx = dxy = dyy = 0.0  # its derivatives by u (symmetric), each point's summed
        for ax, ay in apart:
            ux, uy = gain_x * (ex + ax), gain_y * (ey + ay)
            linear = math.sqrt(ux * ux + uy * uy)
            q = linear / third
            if q >= 1.0:  # the whole patch slides: F = -limit u / |u|
                h = limit / linear
                slope = -h / linear  # dh/d|u|
            else:
                h = 1.0 - q + q * q / 3.0
                slope = (2.0 * q / 3.0 - 1.0) / third
            fx -= h * ux
            fy -= h * uy
            # dF/du = -(h I + (dh/d|u|) u u^T / |u|); at u = 0, -I
            bend = slope / linear if linear > 0.0 else 0.0
            dxx -= h + bend * ux * ux
            dxy -= bend * ux * uy
            dyy -= h + bend * uy * uy
        return (ex - bx - kx * fx, ey - by - ky * fy,
                1.0 - kx * dxx * gain_x, -kx * dxy * gain_y,
                -ky * dxy * gain_x, 1.0 - ky * dyy * gain_y)

    # Newton from where it starts matters: from a sliding tyre's slip (the force at its limit,
    # the residual's slope near one) a step overshoots far past a root that the grip puts near
    # zero. So it starts from the better of the slip as it is and the root were every point
    # all grip (F = -u, a linear equation)
    n = len(apart)
    grip = ((bx - kx * gain_x * sum(ax for ax, _ in apart)) / (1.0 + n * kx * gain_x),
            (by - ky * gain_y * sum(ay for _, ay in apart)) / (1.0 + n * ky * gain_y))
    scale = max(abs(fx) + abs(fy) for fx, fy in free)
    ex, ey = newton_root(residual, ((bx, by), grip), 1e-13 * scale, iterations)
    return forces(ex, ey)


Residual = Callable[[float, float], tuple[float, float, float, float, float, float]]


def newton_root(residual: Residual, starts: Sequence[tuple[float, float]], tolerance: float,
                iterations: int) -> tuple[float, float]:
    """The root of a 2-D ``residual`` by Newton's method, from whichever of ``starts`` has the
    smallest residual: ``residual(x, y)`` gives ``(rx, ry, j11, j12, j21, j22)``, the residual
    and its Jacobian. Stops once ``|rx| + |ry|`` is within ``tolerance``, after
    ``iterations``, or at a singular Jacobian; a step that would not reduce the residual is
    halved (up to 30 times)."""
    tried = [(residual(x, y), (x, y)) for x, y in starts]
    (rx, ry, j11, j12, j21, j22), (ex, ey) = min(tried, key=lambda t: abs(t[0][0]) + abs(t[0][1]))
    for _ in range(iterations):
        size = abs(rx) + abs(ry)
        if size <= tolerance:
            break
        det = j11 * j22 - j12 * j21
        if det == 0.0:
            break
        step_x = -(j22 * rx - j12 * ry) / det
        step_y = -(-j21 * rx + j11 * ry) / det
        for _ in range(30):  # halve a step that does not reduce the residual
            found = residual(ex + step_x, ey + step_y)
            if abs(found[0]) + abs(found[1]) < size:
                break
            step_x, step_y = 0.5 * step_x, 0.5 * step_y
        ex, ey = ex + step_x, ey + step_y
        rx, ry, j11, j12, j21, j22 = found
    return ex, ey
