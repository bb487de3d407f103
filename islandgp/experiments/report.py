"""The report of a study: the table laid out like the study's, tests, figures, settings."""

from __future__ import annotations

import json
import os
import platform
from pathlib import Path

from islandgp.common.version import __version__
from islandgp.experiments.plan import REFERENCE, REFERENCE_OF


def write_report(study: str, scale: str, results: list[dict], out: Path) -> Path:
    """report.md (the table laid out like the study's, with p-values), figures, settings."""
    from islandgp.experiments.figures import render_curves, render_unseen
    from islandgp.experiments.stats import mann_whitney, summary

    configs = list(dict.fromkeys(r["config"] for r in results))
    by = {c: [r for r in results if r["config"] == c] for c in configs}
    metric = "test_score" if study == "generalisation" else "best_score"
    lines = [
        f"# Experiment: {study} ({scale} scale)",
        "",
        f"{len(results)} runs; {len(by[configs[0]])} repetitions per configuration. "
        f"islandgp {__version__}, Python {platform.python_version()}, "
        f"{platform.machine()}, {os.cpu_count()} cores.",
        "",
    ]
    head = "unseen-room score" if study == "generalisation" else "best score"
    general = study == "generalisation" and all("unseen_mean_score" in r for r in results)
    extra = " all unseen pool rooms: avg | worst room (avg) |" if general else ""
    lines += [
        f"| configuration | runs as | {head} min | avg | max | steps of the best (avg) | "
        f"mean size (final, avg) |{extra} study's average ({REFERENCE_OF[study]}) |",
        "| --- " * (8 + 2 * general) + "|",
    ]
    # what each row ran as (below paper scale the islands rows keep the study's names)
    shapes = {
        c: f"{by[c][0]['spec'].get('islands', 1)} x {by[c][0]['spec']['population']}"
        for c in configs
    }
    for c in configs:
        s = summary([r[metric] for r in by[c]])
        steps = summary(
            [r["test_steps" if study == "generalisation" else "best_steps"] for r in by[c]]
        )
        size = summary([r["history"][-1]["mean_size"] for r in by[c]])
        ref = REFERENCE[study].get(c, "")
        shape = f"{shapes[c]}, {by[c][0]['spec']['generations']} gen."
        cells = ""
        if general:
            every = summary([r["unseen_mean_score"] for r in by[c]])
            worst = summary([r["unseen_min_score"] for r in by[c]])
            cells = f" {every['mean']:.2f} | {worst['mean']:.2f} |"
        lines.append(
            f"| {c} | {shape} | {s['min']:.2f} | {s['mean']:.2f} | {s['max']:.2f} | "
            f"{steps['mean']:.1f} | {size['mean']:.1f} |{cells} {ref} |"
        )
    lines += [
        "",
        "Mann-Whitney U (two-sided) between consecutive configurations"
        + (" and between the first and the last" if len(configs) > 2 else "")
        + f", on {head}"
        + (" and on steps of the best" if study == "islands" else "")
        + (" and on the average over all unseen pool rooms" if general else "")
        + ":",
        "",
        "| A | B | U | p |",
        "| --- | --- | --- | --- |",
    ]
    pairs = list(zip(configs, configs[1:], strict=False))
    if len(configs) > 2:
        pairs.append((configs[0], configs[-1]))
    for a, b in pairs:
        t = mann_whitney([r[metric] for r in by[a]], [r[metric] for r in by[b]])
        lines.append(f"| {a} | {b} | {t['u']:.1f} | {t['p']:.4f} |")
        if study == "islands":
            t = mann_whitney([r["best_steps"] for r in by[a]], [r["best_steps"] for r in by[b]])
            lines.append(f"| {a} (steps) | {b} (steps) | {t['u']:.1f} | {t['p']:.4f} |")
        if general:
            t = mann_whitney(
                [r["unseen_mean_score"] for r in by[a]], [r["unseen_mean_score"] for r in by[b]]
            )
            lines.append(f"| {a} (all unseen) | {b} (all unseen) | {t['u']:.1f} | {t['p']:.4f} |")
    labels = {}
    if study == "islands":
        labels = {c: f"{c} (ran as {shapes[c]})" for c in configs if shapes[c] != c}
    figures = render_curves(by, out, labels)
    if general:
        figures.append(render_unseen(by, out))
    lines += ["", "Figures (average over repetitions, band from min to max):", ""]
    lines += [f"![{f.stem}]({f.name})" for f in figures]
    (out / "report.md").write_text("\n".join(lines) + "\n")
    (out / "settings.json").write_text(
        json.dumps(
            {
                "study": study,
                "scale": scale,
                "runs": [r["spec"] for r in results],
                "software": {"islandgp": __version__, "python": platform.python_version()},
            },
            indent=1,
        )
        + "\n"
    )
    return out / "report.md"
