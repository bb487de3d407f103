"""Statistics for experiment reports: summaries and the Mann-Whitney U test (scipy)."""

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
