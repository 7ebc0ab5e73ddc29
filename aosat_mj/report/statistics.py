"""Statistics of a batch's runs: a metric's percentiles, a requirement's probability and its interval."""

from __future__ import annotations

import math
from statistics import NormalDist
from typing import Any

import numpy as np

CONFIDENCE = 0.95
PERCENTILES = (5.0, 50.0, 95.0)
PERCENTILE_METHOD = "linear"  # numpy.percentile's default (Hyndman & Fan 1996, definition 7)


def wilson_interval(successes: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion, without continuity correction.

    With p = k/n and z the two-sided normal quantile of ``confidence``:

        centre = (k + z^2/2) / (n + z^2)
        half   = z / (n + z^2) * sqrt(k (n - k) / n + z^2 / 4)

    (Wilson 1927, "Probable inference, the law of succession, and statistical
    inference", JASA 22, 209-212; Newcombe 1998, "Two-sided confidence
    intervals for the single proportion: comparison of seven methods",
    Statistics in Medicine 17, 857-872, method 3). Unlike the Wald interval it
    stays inside [0, 1] and has non-zero width at k = 0 and k = n: for 0 of n
    it is [0, z^2 / (n + z^2)]. With n = 0 it is [0, 1] (nothing is known).

    Parameters
    ----------
    successes
        Runs that met the requirement, 0 <= successes <= n.
    n
        Runs in all.
    confidence
        Two-sided confidence level, in (0, 1).

    Returns
    -------
    (low, high)
        Bounds of the interval on the probability, 0 <= low <= high <= 1.
    """
    if not 0 <= successes <= n:
        raise ValueError(f"successes = {successes} is not allowed: expected 0 <= successes <= n = {n}")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence = {confidence} is not allowed: expected 0 < confidence < 1")
    if n == 0:
        return 0.0, 1.0
    z = NormalDist().inv_cdf(0.5 + confidence / 2)
    z2 = z * z
    centre = (successes + z2 / 2) / (n + z2)
    half = z / (n + z2) * math.sqrt(successes * (n - successes) / n + z2 / 4)
    # At k = 0 and k = n the bound is 0 or 1 exactly; rounding must not leave [0, 1].
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return low, high


def metric_stats(values: np.ndarray) -> dict:
    """Count, nulls ("never"), min, p5, p50, p95, max and mean of one metric.

    ``values`` holds one float per run, NaN where the run's value is null. The
    statistics are over the finite values, None when there are none.
    """
    values = np.asarray(values, dtype=float)
    finite = values[np.isfinite(values)]
    out: dict[str, Any] = {"count": int(len(values)), "never": int(len(values) - len(finite))}
    keys = ("min", "p5", "p50", "p95", "max", "mean")
    if len(finite) == 0:
        return {**out, **dict.fromkeys(keys)}
    p5, p50, p95 = np.percentile(finite, PERCENTILES, method=PERCENTILE_METHOD)
    return {**out, "min": float(finite.min()), "p5": float(p5), "p50": float(p50), "p95": float(p95),
            "max": float(finite.max()), "mean": float(np.mean(finite))}
