"""Figures of an experiment: convergence of the average best score and steps, with bands;
the noise study's robustness."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np

from islandgp.common.render import plt


def render_curves(
    by_config: dict[str, list[dict]], out: Path, labels: dict[str, str] | None = None
) -> list[Path]:
    """The convergence figures; `labels` can name a configuration in the legend."""
    labels = labels or {}
    paths = []
    for field, label, name in (
        ("best_score", "best score", "convergence-score.png"),
        ("best_steps", "steps of the best", "convergence-steps.png"),
        ("mean_size", "mean program size (nodes)", "convergence-size.png"),
    ):
        fig, ax = plt.subplots(figsize=(7, 4.2))
        for config, runs in by_config.items():
            n = min(len(r["history"]) for r in runs)
            values = np.array([[h[field] for h in r["history"][:n]] for r in runs], float)
            gens = np.arange(n)
            mean = values.mean(axis=0)
            line = ax.plot(gens, mean, label=labels.get(config, config))[0]
            ax.fill_between(
                gens, values.min(axis=0), values.max(axis=0), color=line.get_color(), alpha=0.15
            )
        ax.set_xlabel("generation")
        ax.set_ylabel(f"{label} (average over runs)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.savefig(out / name, dpi=110, bbox_inches="tight")
        plt.close(fig)
        paths.append(out / name)
    return paths


def _paired_boxes(
    by_config: dict[str, list[dict]],
    pairs: tuple[tuple[str, str, str], tuple[str, str, str]],
    path: Path,
    *,
    size: tuple[float, float],
    xlabel: str,
    ylabel: str,
    ylim: float,
    legend: Literal["lower right", "upper left"],
    rotation: float = 0,
) -> Path:
    """Two box plots per configuration, side by side, over the runs: one per (run field,
    colour, legend label) of `pairs`."""
    from matplotlib.artist import Artist
    from matplotlib.patches import Patch

    fig, ax = plt.subplots(figsize=size)
    names = list(by_config)
    pos = np.arange(len(names))
    for (key, colour, _), shift in zip(pairs, (-0.18, 0.18), strict=True):
        ax.boxplot(
            [[r[key] for r in by_config[c]] for c in names],
            positions=pos + shift,
            widths=0.3,
            patch_artist=True,
            boxprops={"facecolor": colour},
            medianprops={"color": "black"},
        )
    ax.set_xticks(pos, names, rotation=rotation)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_ylim(0, ylim)
    ax.grid(alpha=0.3, axis="y")
    handles: list[Artist] = [Patch(facecolor=colour, label=label) for _, colour, label in pairs]
    ax.legend(handles=handles, fontsize=8, loc=legend)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def render_unseen(by_config: dict[str, list[dict]], out: Path) -> Path:
    """Generalisation: per configuration, box plots over the runs of the score on the one
    drawn unseen room and of the average over every unseen pool room."""
    return _paired_boxes(
        by_config,
        (
            ("test_score", "#9ecae1", "the one drawn unseen room (the study's measure)"),
            ("unseen_mean_score", "#fdae6b", "average over every unseen pool room"),
        ),
        out / "unseen-rooms.png",
        size=(7, 4.2),
        xlabel="learning rooms",
        ylabel="score on unseen rooms",
        ylim=101,
        legend="lower right",
    )


def render_held_out(by_config: dict[str, list[dict]], out: Path) -> Path:
    """Generalisation: per configuration, box plots over the runs of the score on the
    held-out indoor layouts and on the held-out occupancy maps."""
    return _paired_boxes(
        by_config,
        (
            ("indoor_score", "#a1d99b", "held-out generated indoor layouts"),
            ("maps_score", "#bcbddc", "held-out occupancy maps (imported)"),
        ),
        out / "held-out.png",
        size=(8, 4.2),
        xlabel="learning protocol",
        ylabel="share of wall targets visited (%)",
        ylim=80,
        legend="upper left",
        rotation=15,
    )


def render_robustness(by_config: dict[str, list[dict]], path: Path) -> Path:
    """The noise study: score against noise level per configuration, the mean trial score
    averaged over the runs (band: min to max over the runs), and the worst trial's score
    averaged over the runs (dashed)."""
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for config, runs in by_config.items():
        levels = 100 * np.array([p["level"] for p in runs[0]["robustness"]])
        scores = np.array([[p["score"] for p in r["robustness"]] for r in runs], float)
        worst = np.array([[p["score_min"] for p in r["robustness"]] for r in runs], float)
        line = ax.plot(levels, scores.mean(axis=0), marker="o", label=f"{config}: mean trial")[0]
        colour = line.get_color()
        ax.fill_between(levels, scores.min(axis=0), scores.max(axis=0), color=colour, alpha=0.15)
        ax.plot(levels, worst.mean(axis=0), ls="--", color=colour, label=f"{config}: worst trial")
    ax.set_xlabel("noise level (% relative sd of sensors, turns and steps; slips half that)")
    ax.set_ylabel("score on the learning rooms (average over runs)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def render_seed_arms(
    arms: dict[str, list[dict]], out: Path, title: str, bar: tuple[str, float] | None = None
) -> Path:
    """Per-seed validation and test scores of each arm (a list of `best.json` documents
    per arm, in seed order), side by side; `bar` is a labelled horizontal line (the best
    initial program on the test split, say)."""
    fig, ax = plt.subplots(figsize=(8, 4))
    seeds = max(len(runs) for runs in arms.values())
    width = 0.8 / (2 * len(arms))
    blues, oranges = ("#9ecae1", "#3182bd"), ("#fdae6b", "#e6550d")
    for a, (name, runs) in enumerate(arms.items()):
        colours = (blues, oranges)[a % 2]
        for k, (field, what) in enumerate(
            (("validation_score", "validation"), ("test_score", "test"))
        ):
            x = np.arange(len(runs)) + (2 * a + k - len(arms) + 0.5) * width
            ax.bar(x, [r[field] for r in runs], width, color=colours[k], label=f"{name}: {what}")
    if bar is not None:
        ax.axhline(bar[1], color="red", ls="--", lw=1.2, label=f"{bar[0]} ({bar[1]:.1f})")
    ax.set_xticks(np.arange(seeds), [f"seed {s + 1}" for s in range(seeds)])
    ax.set_ylabel("% of target cells visited")
    low = min(
        r[f] for runs in arms.values() for r in runs for f in ("validation_score", "test_score")
    )
    ax.set_ylim(max(0.0, 5 * np.floor(low / 5) - 5), None)
    ax.set_title(title)
    ax.legend(fontsize=7, loc="lower right")
    fig.savefig(out, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return out
