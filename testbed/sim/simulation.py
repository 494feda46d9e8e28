"""One simulation: a PyBullet client of its own with a world, the robot and the people.

:class:`Simulation` owns the client id and closes it; everything in it gets the id passed
explicitly, never PyBullet's implicit global client. The sensors that read it are built by the
sensing stage (:mod:`testbed.loop.sensing`).
"""

from __future__ import annotations

from types import TracebackType

from testbed.config.types import Scenario
from testbed.core.streams import stream
from testbed.sim.people import Crowd
from testbed.sim.physics import Physics, connect, disconnect, pybullet
from testbed.sim.robot import Robot
from testbed.sim.scene import SceneBodies, build_scene
from testbed.sim.variation import draw_deviation


class Simulation:
    """The physics of one scenario, with the robot of run ``seed`` (default: the scenario's;
    its deviations drawn from the seed's robot stream) resting at the start pose (or
    ``start``) after settling on its wheels for ``robot.settle_s``; :attr:`steps` counts from
    then."""

    def __init__(self, scenario: Scenario, seed: int | None = None,
                 start: tuple[float, float, float] | None = None) -> None:
        self.scenario = scenario
        self.seed = scenario.seed if seed is None else seed
        rates = scenario.rates
        time_step = 1.0 / rates.physics_hz
        self.client = connect(Physics(time_step=time_step,
                                      solver_iterations=rates.solver_iterations,
                                      cone_friction=rates.cone_friction))
        try:
            self.scene: SceneBodies = build_scene(self.client, scenario.world)
            deviation = draw_deviation(scenario.robot.variation, stream(self.seed, "robot"))
            self.robot = Robot(self.client, scenario.robot, scenario.world,
                               start or scenario.start, time_step, deviation)
            self.crowd = Crowd(self.client, scenario.world.people,
                               stream(self.seed, "people"))
            self.steps = 0
            self._clock = False  # the people stand still while the robot settles
            self.step(round(scenario.robot.settle_s * rates.physics_hz))
            self.steps = 0
            self._clock = True
        except BaseException:
            disconnect(self.client)
            raise

    def step(self, count: int = 1) -> None:
        """Advance the physics ``count`` steps, keeping each tyre's friction that of the floor
        beneath it and the motors driving."""
        p = pybullet()
        robot = self.robot
        floor, dt = self.scene.floor, 1.0 / self.scenario.rates.physics_hz
        people = self.crowd if self.crowd.walks else None
        for i in range(count):
            if people is not None:
                if self._clock:
                    x, y, _ = robot.base_state()[0]
                    people.place((self.steps + i) * dt, (x, y))
                else:
                    people.place(0.0)
            robot.update_floor_friction()
            robot.drive_motors()
            robot.apply_tyre_forces(floor, dt)
            p.stepSimulation(physicsClientId=self.client)
        self.steps += count

    def close(self) -> None:
        disconnect(self.client)

    def __enter__(self) -> Simulation:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        self.close()
