"""The robot world's constants as settings: the robot's size, step and sensors, its
turns and noise, the grid, the budget (docs/robot-world.md; defaults are the spec's)."""

from __future__ import annotations

from pydantic import Field, field_validator, model_validator

from islandgp.common.frozen_model import FrozenModel

DEFAULT_SENSORS = tuple(30.0 * k for k in range(12))  # the spec's 12 sensors, S00 ahead


class NoiseSettings(FrozenModel):
    """Gaussian noise on the sensors and actuators, and slips (docs/robot-world.md,
    Noise). All zero by default: the spec's noise-free robot."""

    sensor_relative: float = Field(
        0.0, ge=0, le=1, description="sensor noise: standard deviation as a share of the distance"
    )
    sensor_absolute: float = Field(
        0.0, ge=0, le=100, description="sensor noise: standard deviation in metres"
    )
    turn: float = Field(
        0.0, ge=0, le=1, description="turn noise: standard deviation as a share of the turn angle"
    )
    step: float = Field(
        0.0, ge=0, le=1, description="step noise: standard deviation as a share of the step length"
    )
    slip: float = Field(0.0, ge=0, le=1, description="probability that a move does not move")

    @property
    def any(self) -> bool:
        return any(v > 0 for v in self.model_dump().values())

    @property
    def sensors(self) -> bool:
        return self.sensor_relative > 0 or self.sensor_absolute > 0


class RobotSettings(FrozenModel):
    """The robot's sensors and turns (docs/robot-world.md, The robot as settings).
    Defaults are the spec's robot: 12 sensors 30 degrees apart, no range, 30-degree turns."""

    sensors: tuple[float, ...] = Field(
        DEFAULT_SENSORS,
        description="sensor directions in degrees counter-clockwise from the heading, 1 to 32; "
        "terminal Sk reads sensor k (S00 first: IMEM1 looks along it, motors return the "
        "smallest of the last, first and second readings)",
    )
    range: float | None = Field(
        None,
        gt=0,
        le=1e9,
        description="readings saturate at this distance (none: the spec's no-hit reading)",
    )
    turn: float = Field(30.0, gt=0, le=180, description="TL/TR turn angle (degrees)")
    noise: NoiseSettings = Field(default_factory=NoiseSettings)

    @field_validator("sensors")
    @classmethod
    def _sensor_list(cls, value: tuple[float, ...]) -> tuple[float, ...]:
        if not 1 <= len(value) <= 32:
            raise ValueError(f"a robot has 1 to 32 sensors, got {len(value)}")
        for a in value:
            if not -360 <= a <= 360:
                raise ValueError(f"sensor angle {a} is outside -360..360 degrees")
        return tuple(float(a) for a in value)


class WorldSettings(FrozenModel):
    """The robot world's constants (spec: robot-world.md). Defaults are the spec's."""

    HASHED_WHEN_SET = {"robot": None, "trials": None}  # since the robot and noise came

    radius: float = Field(0.2, gt=0, le=10, description="robot disc radius r (m)")
    step_length: float = Field(0.3, gt=0, le=20, description="MF/MB step length L (m)")
    cell_size: float = Field(
        0.5, ge=0.05, le=10, description="grid cell side g (m); at most 4 million per room"
    )
    budget: int = Field(600, ge=1, le=1_000_000, description="step budget B per room")
    sensor_count: int = Field(
        12, ge=1, le=32, description="distance sensors: the length of robot.sensors"
    )
    no_hit_reading: float = Field(
        100.0, gt=0, le=1e9, description="reading of a ray that hits no wall"
    )
    memory_offset: float = Field(
        1e-6, ge=0, le=1, description="IMEM1 marks the cell of the point this far short of a hit"
    )
    robot: RobotSettings = Field(
        default_factory=RobotSettings, description="sensors, turns and noise"
    )
    trials: int = Field(
        1,
        ge=1,
        le=1000,
        description="runs of each (program, room), each with its own noise; the score is the mean",
    )

    @model_validator(mode="before")
    @classmethod
    def _count_from_sensors(cls, data: object) -> object:
        """sensor_count follows robot.sensors when only the robot is given."""
        if isinstance(data, dict) and "sensor_count" not in data:
            robot = data.get("robot")
            sensors = robot.get("sensors") if isinstance(robot, dict) else None
            if isinstance(robot, RobotSettings):
                sensors = robot.sensors
            if isinstance(sensors, list | tuple) and 1 <= len(sensors) <= 32:
                data = {**data, "sensor_count": len(sensors)}
        return data

    @model_validator(mode="after")
    def _no_wall_jump(self) -> WorldSettings:
        if not self.step_length < 2 * self.radius:
            raise ValueError(
                f"step_length ({self.step_length}) must be less than 2 * radius "
                f"({2 * self.radius}) so that no wall can be jumped"
            )
        if self.sensor_count != len(self.robot.sensors):
            raise ValueError(
                f"sensor_count ({self.sensor_count}) must equal the number of "
                f"robot.sensors ({len(self.robot.sensors)})"
            )
        return self

    @property
    def near_wall(self) -> float:
        """r + g: the range of IMEM1 marks and of wall-following targets."""
        return self.radius + self.cell_size

    @property
    def default_robot(self) -> bool:
        """The spec's robot (the kernel's fast path): 12 sensors, no range, no noise."""
        return self.robot == RobotSettings()

    @property
    def noisy(self) -> bool:
        return self.robot.noise.any
