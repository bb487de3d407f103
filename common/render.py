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
from matplotlib.patches import Rectangle  # noqa: E402

from islandgp.common.evaluator import Trace  # noqa: E402
from islandgp.common.room import RoomGrid  # noqa: E402


def _draw_room(ax, grid: RoomGrid, targets: np.ndarray | None, visited: np.ndarray | None):
    g = grid.world.cell_size
    for c in range(grid.cells):
        i, j = c % grid.ncols, c // grid.ncols
        x0, y0 = grid.xmin + i * g, grid.ymin + j * g
        if targets is not None and targets[c]:
            hit = visited is not None and visited[c]
            color = "#7fd17f" if hit else ("#f4a3a3" if visited is not None else "#a8c8f0")
            ax.add_patch(Rectangle((x0, y0), g, g, facecolor=color, edgecolor="none", alpha=0.8))
        elif grid.reachable[c]:
            ax.add_patch(Rectangle((x0, y0), g, g, facecolor="#f2f2f2", edgecolor="none"))
    for x1, y1, x2, y2 in grid.room.walls:
        ax.plot([x1, x2], [y1, y2], color="black", linewidth=2.2, solid_capstyle="round")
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


def render_convergence(history: Sequence[dict], out: str | Path, title: str = "") -> Path:
    """convergence_figure, saved to `out`."""
    return _save(convergence_figure(history, title), out)


def convergence_figure(history: Sequence[dict], title: str = ""):
    """Best and mean score on the learning rooms and, when the run has validation rooms,
    the validation score of the generation's best and of the champion (the best on them
    so far: the run's result); and the best program's steps, over generations."""
    gens = [h["generation"] for h in history]
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    a1.plot(gens, [h["best_score"] for h in history], label="best score (learning rooms)")
    a1.plot(gens, [h["mean_score"] for h in history], label="mean score (learning rooms)")
    a1.plot(gens, [h["median_score"] for h in history], label="median score", alpha=0.6)
    for field, label, style in (
        ("validation_score", "validation score of the generation's best", ":"),
        ("champion_score", "champion's validation score (the result)", "-"),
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
