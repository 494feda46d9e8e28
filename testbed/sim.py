"""One simulation: a PyBullet client of its own with a world, the robot and its lidar.

:class:`Simulation` owns the client id and closes it; everything in it gets the id passed
explicitly, never PyBullet's implicit global client.
"""

from __future__ import annotations

from types import TracebackType

from testbed.errors import ConfigError
from testbed.lidar import Lidar
from testbed.physics import Physics, connect, disconnect, pybullet
from testbed.robot import Robot
from testbed.scenario import Scenario
from testbed.scene import SceneBodies, build_scene

SETTLE_S = 0.1  # [s] the robot settles on its wheels before the clock starts


class Simulation:
    """The physics of one scenario, with the robot resting at the start pose."""

    def __init__(self, scenario: Scenario,
                 start: tuple[float, float, float] | None = None) -> None:
        self.scenario = scenario
        rates = scenario.rates
        self.client = connect(Physics(time_step=1.0 / rates.physics_hz,
                                      solver_iterations=rates.solver_iterations))
        try:
            self.scene: SceneBodies = build_scene(self.client, scenario.world)
            self.robot = Robot(self.client, scenario.robot, scenario.world,
                               start or scenario.start)
            if start is None:
                self._check_clearance()
            self.lidar = Lidar(self.client, self.robot, self.scene, scenario.lidar)
            self.steps = 0
            self.step(round(SETTLE_S * rates.physics_hz))
            self.steps = 0
            self.robot.read_encoders()
        except BaseException:
            disconnect(self.client)
            raise

    def _check_clearance(self) -> None:
        footprint = self.scenario.world.footprint()
        radius = self.robot.geometry.radius
        for key, xy in (("start", self.scenario.start[:2]), ("goal", self.scenario.goal)):
            if not footprint.is_free([xy], radius)[0]:
                raise ConfigError(self.scenario.path, key,
                                  f"{list(xy)}: the robot (radius {radius:.3f} m) does not "
                                  f"fit there: it would touch an obstacle or leave the bounds")

    def step(self, count: int = 1) -> None:
        """Advance the physics ``count`` steps, keeping each tyre's friction that of the floor
        beneath it."""
        p = pybullet()
        for _ in range(count):
            self.robot.update_floor_friction()
            p.stepSimulation(physicsClientId=self.client)
        self.steps += count

    def close(self) -> None:
        disconnect(self.client)

    def __enter__(self) -> Simulation:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        self.close()
