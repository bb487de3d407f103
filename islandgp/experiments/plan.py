"""The study's four experiments, and the noise study its further work names, as runs:
every run a job spec, seeded by its repetition."""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from islandgp.common.learning_protocol import DEFAULT_LEARNING

STUDIES = ("depth", "memory", "islands", "generalisation", "noise")
POOL_DRAWN = "pool, drawn"  # generalisation: 8 pool rooms drawn every generation
INDOOR_DRAWN = "indoor, drawn"  # generalisation: clean indoor floors drawn every generation
# the pool of that row: the default pool when the generalisation studies were run (the
# default now mixes in rough floors); kept so that their run folders resume unchanged
INDOOR_POOL = "gen:indoor?size=6-16"

# population, generations, repetitions, rooms used for learning
SCALES: dict[str, dict[str, Any]] = {
    "smoke": {
        "population": 16,
        "generations": 3,
        "repetitions": 2,
        "rooms": ["rect-01", "doors-04"],
    },
    # a first look in minutes on a laptop (the small noise study of docs/results/noise.md)
    "small": {"population": 100, "generations": 25, "repetitions": 6, "rooms": "learning"},
    "standard": {"population": 300, "generations": 100, "repetitions": 10, "rooms": "learning"},
    "paper": {"population": 1000, "generations": 500, "repetitions": 10, "rooms": "learning"},
}

# The noise study (docs/results/noise.md): controllers evolved without noise and with
# noise of level EVOLVED_NOISE, each scored at every level of NOISE_LEVELS over
# NOISE_TRIALS[scale] trials per learning room. A level l is sensor noise of relative
# standard deviation l, turn and step noise of relative standard deviation l, and slips
# of probability l / 2 (`noise_world`).
NOISE_LEVELS = (0.0, 0.05, 0.1, 0.15, 0.2)
EVOLVED_NOISE = 0.1
EVOLVED_TRIALS = 2  # trials per room while evolving with noise
NOISE_TRIALS = {"smoke": 3, "small": 40, "standard": 40, "paper": 100}
NOISE_SEED = 4242  # the scoring noise: the same for every controller (a fair comparison)
NOISE_FREE = "evolved noise-free"
NOISY = f"evolved with {round(100 * EVOLVED_NOISE)}% noise"

# the study's averages of the best score (or steps), for the report
REFERENCE = {
    "depth": {"depth 3": 82.5, "depth 4": 95.8, "depth 5": 96.5, "depth 6": 97.3, "depth 7": 97.8},
    "memory": {"MEM0": 95.8, "MEM1": 93.6, "MEM2": 98.7, "MEM3": 98.6},
    "islands": {"1 x 2000": 536.95, "5 x 400": 359.55},
    "generalisation": {"1 room": 68.2, "2 rooms": 83.9, "5 rooms": 85.7, "10 rooms": 86.4},
    "noise": {},  # the study names noise as further work only
}

# what the study's figure in REFERENCE measures
REFERENCE_OF = {
    "depth": "best score",
    "memory": "best score",
    "islands": "steps of the best",
    "generalisation": "unseen-room score",
    "noise": "none: further work",
}


@dataclass(frozen=True)
class Run:
    config: str
    repetition: int
    spec: dict  # a JobSpec as JSON
    test_room: str | None = None  # generalisation: the unseen room
    noise_trials: int | None = None  # noise: trials per room at each level of NOISE_LEVELS

    @property
    def key(self) -> str:
        return f"{re.sub(r'[^A-Za-z0-9]+', '_', self.config)}-r{self.repetition}"


def plan(study: str, scale: str, repetitions: int | None, behaviour: str = "wall") -> list[Run]:
    """Every run of a study at a scale (deterministic: seeds come from the repetition),
    evolving `behaviour` (the study's is wall-following)."""
    from islandgp.rooms.catalog import read_set

    sc = SCALES[scale]
    reps = repetitions or sc["repetitions"]
    base = {
        "behaviour": behaviour,
        "rooms": sc["rooms"],
        "islands": 1,
        "population": sc["population"],
        "generations": sc["generations"],
        "checkpoint_every": max(1, sc["generations"]),
    }
    runs: list[Run] = []
    for k in range(reps):
        seed = 1000 + k
        if study == "depth":
            for d in (3, 4, 5, 6, 7):
                runs.append(
                    Run(
                        f"depth {d}",
                        k,
                        {**base, "seed": seed, "name": f"depth {d}", "gp": {"init_depth": [2, d]}},
                    )
                )
        elif study == "memory":
            for f in ("MEM0", "MEM1", "MEM2", "MEM3"):
                runs.append(Run(f, k, {**base, "seed": seed, "name": f, "gp": {"functions": f}}))
        elif study == "islands":
            total = 2 * sc["population"] if scale != "paper" else 2000
            runs.append(
                Run("1 x 2000", k, {**base, "seed": seed, "name": "1 x 2000", "population": total})
            )
            runs.append(
                Run(
                    "5 x 400",
                    k,
                    {
                        **base,
                        "seed": seed,
                        "name": "5 x 400",
                        "islands": 5,
                        "population": total // 5,
                        "migration": {
                            "interval": 5,
                            "fraction": 0.1,
                            "topology": "fully_connected",
                        },
                    },
                )
            )
        elif study == "generalisation":
            pool = read_set("pool")
            rng = np.random.default_rng([seed, 7])
            for n in (1, 2, 5, 10):
                picked = [pool[int(i)] for i in rng.choice(len(pool), size=n + 1, replace=False)]
                learn, test = picked[:n], picked[n]
                label = f"{n} room" + ("s" if n > 1 else "")
                runs.append(
                    Run(
                        label,
                        k,
                        {**base, "seed": seed, "name": label, "rooms": learn},
                        test_room=test,
                    )
                )
            # the new protocols, beside the study's: rooms drawn afresh every generation
            # from the same pool, and from the indoor generator (islandgp's default)
            test = pool[int(rng.integers(len(pool)))]
            rest = [r for r in pool if r != test]
            runs.append(
                Run(
                    POOL_DRAWN,
                    k,
                    {
                        **base,
                        "seed": seed,
                        "name": POOL_DRAWN,
                        "rooms": rest[5:],
                        "learning": {"resample": 1, "draw": 8, "validation": rest[:5]},
                    },
                    test_room=test,
                )
            )
            runs.append(
                Run(
                    INDOOR_DRAWN,
                    k,
                    {
                        **base,
                        "seed": seed,
                        "name": INDOOR_DRAWN,
                        "rooms": INDOOR_POOL,
                        "learning": DEFAULT_LEARNING,
                    },
                    test_room=test,
                )
            )
        elif study == "noise":
            for label, world in (
                (NOISE_FREE, {}),
                (NOISY, {**noise_world(EVOLVED_NOISE), "trials": EVOLVED_TRIALS}),
            ):
                spec = {**base, "seed": seed, "name": label, "world": world}
                runs.append(Run(label, k, spec, noise_trials=NOISE_TRIALS[scale]))
        else:
            raise ValueError(f"unknown study {study!r}; known: {', '.join(STUDIES)}")
    return runs


def noise_world(level: float) -> dict:
    """The world settings of a noise level: sensor, turn and step noise of relative
    standard deviation `level`, slips of probability `level / 2` (no noise at 0)."""
    if level == 0:
        return {}
    return {
        "robot": {
            "noise": {"sensor_relative": level, "turn": level, "step": level, "slip": level / 2}
        }
    }
