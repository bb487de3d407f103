"""Robots for the tests: non-default WorldSettings and the same world as the oracle's
keyword arguments, programs that use a robot's terminals, and rooms (bundled and
generated, small enough for the oracle)."""

from __future__ import annotations

import json

import numpy as np

from islandgp.common.gp import operators
from islandgp.common.program import FUNCTION_SETS, terminals_for, to_text
from islandgp.common.world.room import Room, load_room
from islandgp.common.world.world_settings import WorldSettings
from islandgp.rooms.catalog import rooms_dir

NOISE = {"sensor_relative": 0.05, "sensor_absolute": 0.01, "turn": 0.05, "step": 0.05}

# name -> world (budget aside); each stresses one rule of docs/robot-world.md
ROBOTS: dict[str, dict] = {
    # 8 sensors 45 degrees apart, 45-degree turns: half the rays off the lattice
    "eight-45": {"robot": {"sensors": [0, 45, 90, 135, 180, 225, 270, 315], "turn": 45}},
    # lattice sensors only, 60-degree turns and a 1.5 m range: the index serves every ray
    "lattice-range": {"robot": {"sensors": [0, 30, 90, 270, 330], "turn": 60, "range": 1.5}},
    # arbitrary angles (negative, above 180, fractional), 22.5-degree turns, a range
    "odd": {"robot": {"sensors": [0, 17.5, -40, 100, 200.25, 359], "turn": 22.5, "range": 3.0}},
    # 16 sensors (S12..S15 exist), 10-degree turns
    "sixteen": {"robot": {"sensors": [22.5 * k for k in range(16)], "turn": 10}},
    # one sensor, right-angle turns
    "one": {"robot": {"sensors": [0], "turn": 90}},
    # the spec's robot with sensor and actuator noise and slips, two trials
    "noisy": {"robot": {"noise": {**NOISE, "slip": 0.05}}, "trials": 2},
    # everything at once: off-lattice sensors, a range, noise, jittered turns
    "noisy-odd": {
        "robot": {
            "sensors": [0, 45, 100, 180, 260, 315],
            "turn": 35,
            "range": 2.5,
            "noise": {**NOISE, "slip": 0.02},
        },
        "trials": 2,
    },
}


def world_of(name: str, budget: int) -> WorldSettings:
    return WorldSettings.model_validate({**ROBOTS[name], "budget": budget})


def oracle_world(world: WorldSettings, seed: int = 0, generation: int = 0) -> dict:
    """The oracle's keyword arguments for the same world."""
    robot, noise = world.robot, world.robot.noise
    return {
        "radius": world.radius,
        "step_length": world.step_length,
        "cell_size": world.cell_size,
        "budget": world.budget,
        "no_hit_reading": world.no_hit_reading,
        "memory_offset": world.memory_offset,
        "sensors": list(robot.sensors),
        "sensor_range": robot.range,
        "turn": robot.turn,
        "sensor_relative": noise.sensor_relative,
        "sensor_absolute": noise.sensor_absolute,
        "turn_noise": noise.turn,
        "step_noise": noise.step,
        "slip": noise.slip,
        "trials": world.trials,
        "seed": seed,
        "generation": generation,
    }


# programs that act several times in one pass of the tree, and use both memories
MOVERS = [
    "(PROGN2 MF (PROGN2 TL MF))",
    "(IFLTE SS S00 (PROGN2 MF (PROGN2 TR MF)) (PROGN2 MB TL))",
    "(IFLTE S00 S01 (PROGN2 MF TR) (PROGN2 (PROGN2 TL MF) MB))",
    "(IMEM1 (PROGN2 TL (IMEM2 MF TL MF)) (IFLTE SS S00 (PROGN2 MF TR) (PROGN2 MF TL)))",
]


def programs_for(world: WorldSettings, count: int, seed: int) -> list[str]:
    """`count` random programs over every function set (full and grow, depths 3..5)
    drawn from the robot's terminals, then MOVERS."""
    rng = np.random.default_rng(seed)
    terminals = terminals_for(world.sensor_count)
    sets = sorted(FUNCTION_SETS)
    out = []
    for k in range(count):
        functions = sets[k % len(sets)]
        depth = 3 + (k // len(sets)) % 3
        if k % 2:
            out.append(to_text(operators.init_full(rng, functions, depth, terminals)))
        else:
            out.append(to_text(operators.init_grow(rng, functions, depth, 0.6, terminals)))
    usable = [m for m in MOVERS if all(int(t[1:]) < world.sensor_count for t in _sensors(m))]
    return out + usable


def _sensors(text: str) -> list[str]:
    return [t for t in text.replace("(", " ").replace(")", " ").split() if t[1:].isdigit()]


def bundled(name: str) -> Room:
    return load_room(rooms_dir() / f"{name}.json")


def generated_room(seed: int = 5) -> Room:
    """A small generated floor with enough walls for the wall index (> 9)."""
    from islandgp.rooms.indoor import indoor_room

    room = indoor_room([seed, 0], size=(5, 7))
    assert len(room.walls) > 9
    return room


def room_doc(room: Room) -> dict:
    return json.loads(json.dumps(room.to_json()))
