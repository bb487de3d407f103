"""The report of a study: the table laid out like the study's, tests, figures, settings."""

from __future__ import annotations

import json
import os
import platform
from dataclasses import dataclass
from pathlib import Path

from islandgp.common.version import __version__
from islandgp.experiments.plan import REFERENCE, REFERENCE_OF
from islandgp.experiments.stats import a12, holm, magnitude, mann_whitney, summary


@dataclass
class Layout:
    """What a study's report shows: its configurations, runs and measures."""

    study: str
    configs: list[str]
    by: dict[str, list[dict]]
    general: bool  # scored on every unseen pool room
    held: bool  # scored on the held-out indoor layouts and maps

    @property
    def metric(self) -> str:
        return "test_score" if self.study == "generalisation" else "best_score"

    @property
    def head(self) -> str:
        return "unseen-room score" if self.study == "generalisation" else "best score"

    def shape(self, c: str) -> str:
        spec = self.by[c][0]["spec"]
        return f"{spec.get('islands', 1)} x {spec['population']}"

    def measures(self) -> list[tuple[str, str]]:
        out = [(self.head, self.metric)]
        if self.study == "islands":
            out.append(("steps of the best", "best_steps"))
        if self.general:
            out.append(("all unseen pool rooms", "unseen_mean_score"))
        if self.held:
            out += [("held-out indoor layouts", "indoor_score"), ("held-out maps", "maps_score")]
        return out

    def unseen_rooms(self, c: str) -> str:
        """How many unseen pool rooms c's runs are scored on (a range if they differ)."""
        counts = [r["unseen_rooms"] for r in self.by[c] if "unseen_rooms" in r]
        if not counts:
            return ""
        low, high = min(counts), max(counts)
        return f"{low}" if low == high else f"{low}-{high}"

    def comparable(self, a: str, b: str, key: str) -> bool:
        """Whether a and b can be tested on `key`: the all-unseen average of a run scored
        on one unseen room is that room's score, not an average over the pool, so it is
        tested against no average of many rooms."""
        if key != "unseen_mean_score":
            return True
        return all(r.get("unseen_rooms", 2) > 1 for c in (a, b) for r in self.by[c])


def _table(lay: Layout) -> list[str]:
    extra = " all unseen pool rooms: rooms | avg | worst room (avg) |" if lay.general else ""
    extra += " held-out indoor layouts (avg) | held-out maps (avg) |" if lay.held else ""
    lines = [
        f"| configuration | runs as | {lay.head} min | avg | max | steps of the best (avg) | "
        f"mean size (final, avg) |{extra} study's average ({REFERENCE_OF[lay.study]}) |",
        "| --- " * (8 + 3 * lay.general + 2 * lay.held) + "|",
    ]
    steps_key = "test_steps" if lay.study == "generalisation" else "best_steps"
    for c in lay.configs:
        runs = lay.by[c]
        s = summary([r[lay.metric] for r in runs])
        steps = summary([r[steps_key] for r in runs])
        size = summary([r["history"][-1]["mean_size"] for r in runs])
        cells = ""
        if lay.general:
            every = summary([r["unseen_mean_score"] for r in runs])["mean"]
            worst = summary([r["unseen_min_score"] for r in runs])["mean"]
            cells = f" {lay.unseen_rooms(c)} | {every:.2f} | {worst:.2f} |"
        if lay.held:
            indoor = summary([r["indoor_score"] for r in runs])["mean"]
            maps = summary([r["maps_score"] for r in runs])["mean"]
            cells += f" {indoor:.2f} | {maps:.2f} |"
        shape = f"{lay.shape(c)}, {runs[0]['spec']['generations']} gen."
        lines.append(
            f"| {c} | {shape} | {s['min']:.2f} | {s['mean']:.2f} | {s['max']:.2f} | "
            f"{steps['mean']:.1f} | {size['mean']:.1f} |{cells} "
            f"{REFERENCE[lay.study].get(c, '')} |"
        )
    return lines


def _tests(lay: Layout) -> list[str]:
    """Mann-Whitney U between consecutive configurations (and first against last), on
    every measure, Holm-adjusted over all the report's tests, with A12."""
    configs = lay.configs
    pairs = list(zip(configs, configs[1:], strict=False))
    if len(configs) > 2:
        pairs.append((configs[0], configs[-1]))
    tests = []
    left_out = []
    for a, b in pairs:
        for name, key in lay.measures():
            if not lay.comparable(a, b, key):
                left_out.append(f"{a} against {b}")
                continue
            xa, xb = [r[key] for r in lay.by[a]], [r[key] for r in lay.by[b]]
            tests.append((a, b, name, mann_whitney(xa, xb), a12(xb, xa)))
    adjusted = holm([t[3]["p"] for t in tests])
    lines = [
        "",
        "Mann-Whitney U (two-sided) between consecutive configurations"
        + (" and between the first and the last" if len(configs) > 2 else "")
        + ", on "
        + ", ".join(name for name, _ in lay.measures())
        + f"; p Holm-adjusted over the report's {len(tests)} tests; A12 (Vargha-Delaney) is "
        "the chance that a run of B scores above a run of A (for steps: takes more steps)"
        + (
            ". Not tested on all unseen pool rooms, where one side's runs are each scored "
            "on a single unseen room (its score there is that room's, not an average over "
            "the pool): " + "; ".join(left_out)
            if left_out
            else ""
        )
        + ":",
        "",
        "| A | B | measure | U | p | p (Holm) | A12 (B over A) |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for (a, b, name, t, effect), p_holm in zip(tests, adjusted, strict=True):
        lines.append(
            f"| {a} | {b} | {name} | {t['u']:.1f} | {t['p']:.4f} | {p_holm:.4f} | "
            f"{effect:.2f} ({magnitude(effect)}) |"
        )
    return lines


ROBUSTNESS_FIGURE = "robustness.png"


def _noise(lay: Layout, out: Path) -> list[str]:
    """The noise study: each configuration's best programs scored at every noise level
    (the mean trial score and the worst trial's, averaged over the runs), a two-sided
    Mann-Whitney U test per level between the configurations (Holm-adjusted), and the
    robustness figure."""
    from islandgp.experiments.figures import render_robustness

    levels = [p["level"] for p in lay.by[lay.configs[0]][0]["robustness"]]
    trials = max(p["trials"] for p in lay.by[lay.configs[0]][0]["robustness"])

    def at(runs: list[dict], k: int, key: str) -> list[float]:
        return [r["robustness"][k][key] for r in runs]

    pct = " | ".join(f"{round(100 * v)}%" for v in levels)
    lines = [
        "",
        f"Robustness: each run's best program scored on its learning rooms at every noise "
        f"level (level l: sensor, turn and step noise of relative standard deviation l, "
        f"slips of probability l/2), {trials} trials per room with noisy levels, the same "
        "noise for every program. Cells: the mean trial score, averaged over the runs "
        "(min..max over the runs); then the worst trial's score, averaged over the runs.",
        "",
        f"| configuration | measure | {pct} |",
        "| --- " * (2 + len(levels)) + "|",
    ]
    for c in lay.configs:
        runs = lay.by[c]
        cells = []
        for k in range(len(levels)):
            s = summary(at(runs, k, "score"))
            cells.append(f"{s['mean']:.2f} ({s['min']:.1f}..{s['max']:.1f})")
        lines.append(f"| {c} | mean trial score | {' | '.join(cells)} |")
        worst = [f"{summary(at(runs, k, 'score_min'))['mean']:.2f}" for k in range(len(levels))]
        lines.append(f"| {c} | worst trial | {' | '.join(worst)} |")
        spread = [f"{summary(at(runs, k, 'score_spread'))['mean']:.2f}" for k in range(len(levels))]
        lines.append(f"| {c} | spread (sd of trials) | {' | '.join(spread)} |")
    if len(lay.configs) == 2:
        a, b = lay.configs
        tests = [
            (level, mann_whitney(at(lay.by[a], k, "score"), at(lay.by[b], k, "score")), k)
            for k, level in enumerate(levels)
        ]
        adjusted = holm([t["p"] for _, t, _ in tests])
        lines += [
            "",
            f"Mann-Whitney U (two-sided) per level between {a} (A) and {b} (B) on the mean "
            f"trial score; p Holm-adjusted over the {len(tests)} levels; A12 is the chance "
            "that a run of B scores above a run of A:",
            "",
            "| level | U | p | p (Holm) | A12 (B over A) |",
            "| --- | --- | --- | --- | --- |",
        ]
        for (level, t, k), p_holm in zip(tests, adjusted, strict=True):
            effect = a12(at(lay.by[b], k, "score"), at(lay.by[a], k, "score"))
            lines.append(
                f"| {round(100 * level)}% | {t['u']:.1f} | {t['p']:.4f} | {p_holm:.4f} | "
                f"{effect:.2f} ({magnitude(effect)}) |"
            )
    render_robustness(lay.by, out / ROBUSTNESS_FIGURE)
    return lines


def _figures(lay: Layout, out: Path) -> list[Path]:
    from islandgp.experiments.figures import render_curves, render_held_out, render_unseen

    labels = {}
    if lay.study == "islands":
        labels = {c: f"{c} (ran as {lay.shape(c)})" for c in lay.configs if lay.shape(c) != c}
    figures = render_curves(lay.by, out, labels)
    if lay.general:
        figures.append(render_unseen(lay.by, out))
    if lay.held:
        figures.append(render_held_out(lay.by, out))
    return figures


def write_report(
    study: str, scale: str, results: list[dict], out: Path, behaviour: str = "wall"
) -> Path:
    """report.md (the table laid out like the study's, with p-values), figures, settings.
    The study's figures are for wall-following: beside another behaviour they are shown
    for orientation only."""
    configs = list(dict.fromkeys(r["config"] for r in results))
    by = {c: [r for r in results if r["config"] == c] for c in configs}
    general = study == "generalisation" and all("unseen_mean_score" in r for r in results)
    held = general and all("indoor_score" in r for r in results)
    lay = Layout(study, configs, by, general, held)
    lines = [
        f"# Experiment: {study} ({scale} scale)"
        + ("" if behaviour == "wall" else f", behaviour {behaviour}"),
        "",
        *(
            []
            if behaviour == "wall"
            else [
                f"Scores are shares of the {behaviour} targets; the study's averages in the "
                "last column are for wall-following and are not comparable.",
                "",
            ]
        ),
        f"{len(results)} runs; {len(by[configs[0]])} repetitions per configuration. "
        f"islandgp {__version__}, Python {platform.python_version()}, "
        f"{platform.machine()}, {os.cpu_count()} cores.",
        "",
        *_table(lay),
        *(_noise(lay, out) if study == "noise" else _tests(lay)),
        "",
        "Figures (average over repetitions, band from min to max):",
        "",
    ]
    lines += [f"![{f.stem}]({f.name})" for f in _figures(lay, out)]
    if study == "noise":
        lines.append(f"![robustness]({ROBUSTNESS_FIGURE})")
    (out / "report.md").write_text("\n".join(lines) + "\n")
    (out / "settings.json").write_text(
        json.dumps(
            {
                "study": study,
                "scale": scale,
                "behaviour": behaviour,
                "runs": [r["spec"] for r in results],
                "software": {"islandgp": __version__, "python": platform.python_version()},
            },
            indent=1,
        )
        + "\n"
    )
    return out / "report.md"
