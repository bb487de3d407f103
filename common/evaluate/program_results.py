"""What a run of programs gives back: the batch figures (`BatchResult`), a traced path
(`Trace`), and the per-program and per-room results of the public API (`ProgramResult`,
`RoomResult`)."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from islandgp.common.program import NAMES


@dataclass
class BatchResult:
    """Figures for P programs over R rooms and K trials (score and steps summed over the
    rooms; with K > 1, visited, steps and nodes add up every trial and the score is the
    mean trial score)."""

    score: np.ndarray  # (P,) 100 * sum(visited) / (K * sum(targets)): the mean trial score
    steps: np.ndarray  # (P,) summed steps
    visited: np.ndarray  # (P, R) targets visited
    room_steps: np.ndarray  # (P, R)
    nodes: np.ndarray  # (P, R) node evaluations
    targets: np.ndarray  # (R,) targets of each room (in one trial)
    visit_masks: list[list[np.ndarray]] | None = None  # [p][r] bool over the room's cells
    trials: int = 1
    trial_visited: np.ndarray | None = None  # (P, K, R)
    trial_steps: np.ndarray | None = None  # (P, K, R)

    @property
    def trial_scores(self) -> np.ndarray:
        """(P, K): each trial's score over every room."""
        if self.trial_visited is None:
            return self.score[:, None]
        return 100.0 * self.trial_visited.sum(axis=2) / int(self.targets.sum())

    @property
    def score_min(self) -> np.ndarray:
        return self.trial_scores.min(axis=1)

    @property
    def score_spread(self) -> np.ndarray:
        """The standard deviation of the trial scores (0 for one trial)."""
        return self.trial_scores.std(axis=1)


@dataclass
class Trace:
    """The path of one program in one room: (x, y, heading) at time 0 and after each step.

    `heading` is the index 0..11 of the spec's lattice heading (round(angle / 30) mod 12,
    exact for the spec's robot), `angle` the heading in degrees. With readings recorded,
    `readings[s]` holds the sensor values the program saw before action s and `actions[s]`
    that action's opcode."""

    room: str
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    visited_mask: np.ndarray
    targets_mask: np.ndarray
    visited: int
    targets: int
    steps: int
    nodes: int
    angle: np.ndarray | None = None
    readings: np.ndarray | None = None  # (steps, n)
    actions: np.ndarray | None = None  # (steps,) opcodes

    def action_records(self) -> list[dict]:
        """One record per action, what `islandgp trace --json` prints: step, pose before
        the action (heading in degrees), the readings the program saw, the action."""

        if self.readings is None or self.actions is None or self.angle is None:
            raise ValueError("this trace was recorded without readings")
        return [
            {
                "step": s,
                "x": float(self.x[s]),
                "y": float(self.y[s]),
                "heading": float(self.angle[s]),
                "readings": [float(v) for v in self.readings[s]],
                "action": NAMES[int(self.actions[s])],
            }
            for s in range(self.steps)
        ]


@dataclass(frozen=True)
class RoomResult:
    """One program in one room (with trials > 1: visited, targets, steps and node
    evaluations add up every trial, score is their mean)."""

    room: str
    score: float
    steps: int
    visited: int
    targets: int
    node_evaluations: int
    score_min: float | None = None  # with trials > 1: the worst trial's score
    score_spread: float | None = None  # and the standard deviation of the trial scores


@dataclass(frozen=True)
class ProgramResult:
    """One program over a set of rooms: the figures `islandgp eval --json` prints (with
    trials > 1, visited, targets, steps and node evaluations add up every trial, and
    score is the mean trial score, 100 * visited / targets)."""

    program: str
    score: float
    steps: int
    visited: int
    targets: int
    node_evaluations: int
    rooms: tuple[RoomResult, ...]
    trials: int = 1
    score_min: float | None = None  # the worst trial's score over all rooms
    score_spread: float | None = None  # the standard deviation of the trial scores

    def to_json(self) -> dict:
        doc = asdict(self)
        doc["rooms"] = [asdict(r) for r in self.rooms]
        if self.trials == 1:  # one trial: the figures as they always were
            for d in [doc, *doc["rooms"]]:
                for k in ("trials", "score_min", "score_spread"):
                    d.pop(k, None)
        return doc
