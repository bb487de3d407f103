"""The evaluator: run programs in rooms and score them.

Three layers, as in stumpy/pynndescent:
- `Evaluator` (plain Python, here) validates, packs rooms and programs into flat arrays
  (`packing`), keeps the fitness cache, and unpacks results (`program_results`);
- `_evaluate_batch` and `_evaluate_batch_robot` (compiled, parallel) spread (program,
  room) pairs over the cores;
- `_run_room` (`spec_robot_kernel`, the spec's robot) and `_run_robot`
  (`any_robot_kernel`, any robot) are the kernels: one program in one room, exactly as
  the spec says.
"""

from __future__ import annotations

import threading
import time
from collections import OrderedDict

import numpy as np

from islandgp.common.evaluate.any_robot_kernel import _evaluate_batch_robot, _run_robot
from islandgp.common.evaluate.kernel_steps import _room
from islandgp.common.evaluate.packing import (
    PackedRooms,
    pack_programs,
    pack_rooms,
    robot_arrays,
    world_constants,
)
from islandgp.common.evaluate.program_results import BatchResult, ProgramResult, RoomResult, Trace
from islandgp.common.evaluate.spec_robot_kernel import _evaluate_batch, _run_room
from islandgp.common.program import check_program, to_text
from islandgp.common.program import key as program_key
from islandgp.common.world.geometry import HEADINGS
from islandgp.common.world.robot import noise_key
from islandgp.common.world.room import RoomGrid
from islandgp.common.world.world_settings import WorldSettings

# One batch at a time per process: a batch already uses every core, and numba's
# workqueue threading layer (the fallback when no OpenMP or TBB is found) must not be
# entered from two threads at once.
_BATCH_LOCK = threading.Lock()


class Evaluator:
    """Scores programs on a fixed set of rooms, with a cache keyed by program encoding.

    `seed` seeds the noise of a noisy world (docs/robot-world.md, Noise): generation g's
    run of room q in trial j draws from (seed, g, q, j), the same for every program."""

    def __init__(
        self,
        grids: list[RoomGrid],
        behaviour: str,
        world: WorldSettings | None = None,
        cache_size: int = 200_000,
        seed: int = 0,
        packed: PackedRooms | None = None,
    ):
        """`packed`: the grids' `pack_rooms(grids, behaviour, world)`, made elsewhere."""
        self.world = world or grids[0].world
        self.behaviour = behaviour
        self.grids = list(grids)
        if packed is not None and packed.ntargets.shape != (len(self.grids),):
            raise ValueError(f"packed rooms for {packed.ntargets.shape[0]} rooms, not {len(grids)}")
        self.rooms = packed if packed is not None else pack_rooms(self.grids, behaviour, self.world)
        self.constants = world_constants(self.world)
        self.robot = robot_arrays(self.world)
        self.general = not self.world.default_robot  # the general kernel (else the fast one)
        self.noisy = self.world.noisy
        self.trials = self.world.trials
        self.seed = int(seed)
        self.total_targets = int(self.rooms.ntargets.sum())
        # program key -> (score, steps, targets visited per room over the trials)
        self.cache: OrderedDict[bytes, tuple[float, int, np.ndarray]] = OrderedDict()
        self.cache_size = cache_size
        self._cache_generation = 0

    def _check(self, program: np.ndarray) -> np.ndarray:
        return check_program(program, sensors=self.world.sensor_count)

    def evaluate(
        self,
        programs: list[np.ndarray],
        record_visits: bool = False,
        validate: bool = True,
        generation: int = 0,
    ) -> BatchResult:
        """Run every program in every room (and trial) in one compiled, parallel batch."""
        if validate:
            programs = [self._check(p) for p in programs]
        code, ends, offs = pack_programs(programs)
        rm = self.rooms
        vstride = int(rm.coff[-1])
        visits = np.zeros(len(programs) * vstride if record_visits else 0, dtype=np.bool_)
        # without noise every trial is the same run: run one, count it K times
        runs = self.trials if self.noisy else 1
        with _BATCH_LOCK:
            if self.general:
                noise = (self.seed, int(generation), runs)
                tv, ts, tn = _evaluate_batch_robot(
                    code, ends, offs, rm, self.constants, self.robot, noise, record_visits, visits
                )
            else:
                v, st, nd = _evaluate_batch(
                    code, ends, offs, rm, self.constants, record_visits, visits, vstride
                )
                tv, ts, tn = v[:, None, :], st[:, None, :], nd[:, None, :]
        if runs != self.trials:
            tv, ts, tn = (np.repeat(a, self.trials, axis=1) for a in (tv, ts, tn))
        visited = tv.sum(axis=1)
        steps = ts.sum(axis=1)
        nodes = tn.sum(axis=1)
        score = 100.0 * visited.sum(axis=1) / (self.trials * self.total_targets)
        masks = None
        if record_visits:
            per = visits.reshape(len(programs), vstride) if programs else visits.reshape(0, 0)
            masks = [
                [per[p, rm.coff[q] : rm.coff[q + 1]].copy() for q in range(len(self.grids))]
                for p in range(len(programs))
            ]
        return BatchResult(
            score=score,
            steps=steps.sum(axis=1),
            visited=visited,
            room_steps=steps,
            nodes=nodes,
            targets=rm.ntargets.copy(),
            visit_masks=masks,
            trials=self.trials,
            trial_visited=tv if self.trials > 1 else None,
            trial_steps=ts if self.trials > 1 else None,
        )

    def results(self, programs: list[np.ndarray], generation: int = 0) -> list[ProgramResult]:
        """Score, steps and per-room figures of each program, in one compiled batch."""
        res = self.evaluate(programs, generation=generation)
        k_ = self.trials
        many = k_ > 1
        out = []
        for k, program in enumerate(programs):
            rooms = []
            for q, grid in enumerate(self.grids):
                per_trial = None
                if many and res.trial_visited is not None:
                    per_trial = 100.0 * res.trial_visited[k, :, q] / int(res.targets[q])
                rooms.append(
                    RoomResult(
                        room=grid.room.name,
                        score=100.0 * int(res.visited[k, q]) / (k_ * int(res.targets[q])),
                        steps=int(res.room_steps[k, q]),
                        visited=int(res.visited[k, q]),
                        targets=k_ * int(res.targets[q]),
                        node_evaluations=int(res.nodes[k, q]),
                        score_min=float(per_trial.min()) if per_trial is not None else None,
                        score_spread=float(per_trial.std()) if per_trial is not None else None,
                    )
                )
            out.append(
                ProgramResult(
                    program=to_text(program),
                    score=float(res.score[k]),
                    steps=int(res.steps[k]),
                    visited=int(res.visited[k].sum()),
                    targets=k_ * int(res.targets.sum()),
                    node_evaluations=int(res.nodes[k].sum()),
                    rooms=tuple(rooms),
                    trials=k_,
                    score_min=float(res.score_min[k]) if many else None,
                    score_spread=float(res.score_spread[k]) if many else None,
                )
            )
        return out

    def fitness(
        self, programs: list[np.ndarray], generation: int = 0
    ) -> tuple[np.ndarray, np.ndarray, dict]:
        """(scores, steps, counts) for a population: each distinct program is run once,
        and programs seen before come from the cache (in a noisy world, only within the
        generation: each generation meets its own noise). counts: distinct, evaluated,
        seconds."""
        t0 = time.perf_counter()
        keys, evaluated = self._cached(programs, generation)
        scores = np.empty(len(programs))
        steps = np.empty(len(programs), dtype=np.int64)
        for i, k in enumerate(keys):
            s, st, _ = self.cache[k]
            self.cache.move_to_end(k)
            scores[i] = s
            steps[i] = st
        self._trim()
        counts = {
            "distinct": len(set(keys)),
            "evaluated": evaluated,
            "seconds": time.perf_counter() - t0,
        }
        return scores, steps, counts

    def cases(self, programs: list[np.ndarray], generation: int = 0) -> np.ndarray:
        """(P, R): each program's share of each room's targets (the mean over the trials),
        the cases of lexicase selection; from the cache where the programs were scored."""
        keys, _ = self._cached(programs, generation)
        per_room = self.trials * self.rooms.ntargets.astype(np.float64)
        out = np.empty((len(programs), len(self.grids)))
        for i, k in enumerate(keys):
            out[i] = self.cache[k][2] / per_room
        self._trim()
        return out

    def _cached(self, programs: list[np.ndarray], generation: int) -> tuple[list[bytes], int]:
        """The programs' cache keys, after running those not in the cache (in a noisy
        world the cache holds one generation: each generation meets its own noise)."""
        if self.noisy and generation != self._cache_generation:
            self.cache.clear()
            self._cache_generation = generation
        keys = [program_key(p) for p in programs]
        todo: dict[bytes, np.ndarray] = {}
        for k, p in zip(keys, programs, strict=True):
            if k not in self.cache and k not in todo:
                todo[k] = p
        if todo:
            res = self.evaluate(list(todo.values()), validate=False, generation=generation)
            for j, (k, s, st) in enumerate(
                zip(todo, res.score.tolist(), res.steps.tolist(), strict=True)
            ):
                self.cache[k] = (s, st, res.visited[j].copy())
        return keys, len(todo)

    def _trim(self) -> None:
        while len(self.cache) > self.cache_size:
            self.cache.popitem(last=False)

    def trace(
        self,
        program: np.ndarray,
        room_index: int = 0,
        *,
        generation: int = 0,
        trial: int = 0,
        readings: bool = False,
        general: bool | None = None,
    ) -> Trace:
        """Record the path of one program in one room (the batch's kernel), in trial
        `trial` of generation `generation`; with `readings`, also what the program saw
        and did before each action. `general` forces the kernel (tests)."""
        program = self._check(program)
        code, ends, offs = pack_programs([program])
        grid = self.grids[room_index]
        budget = self.world.budget
        path = np.zeros((budget + 1, 3))
        vout = np.zeros(grid.cells, dtype=np.bool_)
        room = _room(self.rooms, room_index)
        use_general = (self.general or readings) if general is None else general
        tr_read = np.zeros((budget if readings else 1, self.robot.n))
        tr_act = np.zeros(budget if readings else 1, dtype=np.int8)
        if use_general:
            key = np.uint64(noise_key(self.seed, int(generation), int(room_index), int(trial)))
            v, s, nd = _run_robot(
                code,
                ends,
                0,
                room,
                self.constants,
                self.robot,
                key,
                (vout, True),
                (path, True),
                (tr_read, tr_act, readings),
            )
            angle = path[: s + 1, 2].copy()
        else:
            v, s, nd = _run_room(code, ends, 0, room, self.constants, vout, True, path, True)
            angle = 30.0 * path[: s + 1, 2]
        return Trace(
            room=grid.room.name,
            x=path[: s + 1, 0].copy(),
            y=path[: s + 1, 1].copy(),
            heading=np.rint(angle / 30.0).astype(np.int64) % HEADINGS,
            visited_mask=vout,
            targets_mask=grid.targets(self.behaviour).copy(),
            visited=int(v),
            targets=int(self.rooms.ntargets[room_index]),
            steps=int(s),
            nodes=int(nd),
            angle=angle,
            readings=tr_read[:s].copy() if readings else None,
            actions=tr_act[:s].copy() if readings else None,
        )
