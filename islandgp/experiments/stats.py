"""Statistics for experiment reports: summaries, the Mann-Whitney U test (scipy), the
Vargha-Delaney A12 effect size, and Holm's correction for many tests."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.stats import mannwhitneyu


def summary(values: Sequence[float]) -> dict:
    a = np.asarray(values, dtype=float)
    return {
        "n": int(a.size),
        "min": float(a.min()),
        "mean": float(a.mean()),
        "max": float(a.max()),
        "sd": float(a.std(ddof=1)) if a.size > 1 else 0.0,
    }


def mann_whitney(a: Sequence[float], b: Sequence[float]) -> dict:
    """Two-sided Mann-Whitney U test; p = 1 when both samples are constant and equal."""
    x, y = np.asarray(a, float), np.asarray(b, float)
    if np.all(x == x[0]) and np.all(y == x[0]):
        return {"u": float(x.size * y.size / 2), "p": 1.0}
    res = mannwhitneyu(x, y, alternative="two-sided")
    return {"u": float(res.statistic), "p": float(res.pvalue)}


def a12(a: Sequence[float], b: Sequence[float]) -> float:
    """Vargha-Delaney A12: the chance that a value drawn from `a` is larger than one
    drawn from `b` (ties count half). 0.5 is no effect; 0.56 / 0.64 / 0.71 are the
    usual small / medium / large thresholds, either way from 0.5."""
    x, y = np.asarray(a, float), np.asarray(b, float)
    greater = (x[:, None] > y[None, :]).sum()
    equal = (x[:, None] == y[None, :]).sum()
    return float((greater + 0.5 * equal) / (x.size * y.size))


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm-Bonferroni adjusted p-values, in the order given (family-wise error)."""
    p = np.asarray(pvalues, float)
    m = p.size
    order = np.argsort(p, kind="stable")
    adjusted = np.empty(m)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        adjusted[i] = running
    return adjusted.tolist()


def magnitude(a12_value: float) -> str:
    d = abs(a12_value - 0.5)
    return "large" if d >= 0.21 else "medium" if d >= 0.14 else "small" if d >= 0.06 else "none"
