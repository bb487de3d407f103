"""Pictures: a room with its targets, a program's path, convergence curves (PNG or SVG).

matplotlib is imported here only, with the Agg backend, so the engine never needs it.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection, PolyCollection  # noqa: E402
from matplotlib.colors import to_rgba  # noqa: E402

from islandgp.common.evaluate.program_results import Trace  # noqa: E402
from islandgp.common.world.room import RoomGrid  # noqa: E402


def _draw_room(ax, grid: RoomGrid, targets: np.ndarray | None, visited: np.ndarray | None):
    """Cells and walls as two collections (one artist each, not one per cell and wall:
    a real floor has thousands of both)."""
    g = grid.world.cell_size
    cells = np.arange(grid.cells)
    reachable = np.asarray(grid.reachable, dtype=bool)
    is_target = np.zeros(grid.cells, dtype=bool) if targets is None else np.asarray(targets, bool)
    colours = np.full(grid.cells, "", dtype=object)
    colours[reachable] = "#f2f2f2"
    if visited is None:
        colours[is_target] = "#a8c8f0"
    else:
        hit = np.asarray(visited, dtype=bool)
        colours[is_target & hit] = "#7fd17f"
        colours[is_target & ~hit] = "#f4a3a3"
    shown = colours != ""
    x0 = grid.xmin + (cells % grid.ncols)[shown] * g
    y0 = grid.ymin + (cells // grid.ncols)[shown] * g
    squares = np.stack(
        [
            np.stack([x0, y0], axis=1),
            np.stack([x0 + g, y0], axis=1),
            np.stack([x0 + g, y0 + g], axis=1),
            np.stack([x0, y0 + g], axis=1),
        ],
        axis=1,
    )
    alphas = np.where(is_target[shown], 0.8, 1.0)
    ax.add_collection(
        PolyCollection(
            list(squares),
            facecolors=[to_rgba(c, a) for c, a in zip(colours[shown], alphas, strict=True)],
            edgecolors="none",
        )
    )
    walls = np.asarray(grid.room.walls, dtype=float).reshape(-1, 2, 2)
    ax.add_collection(
        LineCollection(list(walls), colors="black", linewidths=2.2, capstyle="round", zorder=2)
    )
    ax.autoscale_view()
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def _save(fig, out: str | Path) -> Path:
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() not in (".png", ".svg"):
        raise ValueError(f"{out}: the picture must be .png or .svg")
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return out


def render_room(grid: RoomGrid, behaviour: str, out: str | Path) -> Path:
    """The room, its reachable cells and its targets for a behaviour, with the start."""
    fig, ax = plt.subplots(figsize=(5, 5))
    targets = grid.targets(behaviour)
    _draw_room(ax, grid, targets, None)
    r = grid.room
    ax.plot([r.start_x], [r.start_y], "o", color="tab:orange", markersize=8)
    ax.set_title(
        f"{r.name}: {int(targets.sum())} {behaviour} targets, "
        f"{int(grid.reachable.sum())} reachable cells",
        fontsize=9,
    )
    return _save(fig, out)


def render_trace(trace: Trace, grid: RoomGrid, out: str | Path, title: str | None = None) -> Path:
    """The path of a program: targets visited (green) and missed (red), start and end."""
    fig, ax = plt.subplots(figsize=(5, 5))
    _draw_room(ax, grid, trace.targets_mask, trace.visited_mask)
    ax.plot(trace.x, trace.y, color="tab:blue", linewidth=1.0, alpha=0.8)
    ax.plot([trace.x[0]], [trace.y[0]], "o", color="tab:orange", markersize=8, label="start")
    ax.plot([trace.x[-1]], [trace.y[-1]], "s", color="tab:purple", markersize=7, label="end")
    ax.legend(loc="upper right", fontsize=7, framealpha=0.7)
    ax.set_title(
        title or f"{trace.room}: {trace.visited}/{trace.targets} targets, {trace.steps} steps",
        fontsize=9,
    )
    return _save(fig, out)


def render_convergence(
    history: Sequence[dict], out: str | Path, title: str = "", picked: str = "validation"
) -> Path:
    """convergence_figure, saved to `out`."""
    return _save(convergence_figure(history, title, picked), out)


def convergence_figure(history: Sequence[dict], title: str = "", picked: str = "validation"):
    """Best and mean score on the learning rooms and, when the run has validation rooms,
    the `picked` score of the generation's best and of the champion (the best by it so
    far: the run's result; "pick" where `learning.pick_with` adds rooms to the
    validation rooms); and the best program's steps, over generations."""
    gens = [h["generation"] for h in history]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    a1.plot(gens, [h["best_score"] for h in history], label="best score (learning rooms)")
    a1.plot(gens, [h["mean_score"] for h in history], label="mean score (learning rooms)")
    a1.plot(gens, [h["median_score"] for h in history], label="median score", alpha=0.6)
    for field, label, style in (
        ("validation_score", f"{picked} score of the generation's best", ":"),
        ("champion_score", f"champion's {picked} score (the result)", "-"),
    ):
        points = [(g, h.get(field)) for g, h in zip(gens, history, strict=True)]
        points = [(g, v) for g, v in points if v is not None and v == v]
        if points:
            xs, ys = zip(*points, strict=True)
            a1.plot(xs, ys, style, color="tab:purple", label=label, linewidth=1.6)
    a1.set_ylabel("score (% targets)")
    a1.set_ylim(0, 102)
    a1.legend(fontsize=8)
    a1.grid(alpha=0.3)
    a2.plot(gens, [h["best_steps"] for h in history], color="tab:red")
    a2.set_ylabel("steps of the best")
    a2.set_xlabel("generation")
    a2.grid(alpha=0.3)
    if title:
        a1.set_title(title, fontsize=10)
    return fig


def render_islands(histories: dict[int, Sequence[dict]], out: str | Path) -> Path:
    """Best score and best steps per island over generations."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for island, hist in sorted(histories.items()):
        if not hist:
            continue
        gens = [h["generation"] for h in hist]
        a1.plot(gens, [h["best_score"] for h in hist], label=f"island {island}")
        a2.plot(gens, [h["best_steps"] for h in hist])
    a1.set_ylabel("best score")
    a1.set_ylim(0, 102)
    a1.legend(fontsize=7, ncol=2)
    a1.grid(alpha=0.3)
    a2.set_ylabel("steps of the best")
    a2.set_xlabel("generation")
    a2.grid(alpha=0.3)
    return _save(fig, out)
