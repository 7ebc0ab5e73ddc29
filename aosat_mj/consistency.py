"""Does the estimator know what it knows? Its errors against the uncertainty it reports.

A filter is consistent when its errors are drawn from the covariance it reports:
the normalised estimation error squared (NEES) e^T P^-1 e of an n-state error is then
chi-square with n degrees of freedom, and its average over N independent runs at one
time is chi-square(nN) / N (Bar-Shalom, Li and Kirubarajan, *Estimation with
Applications to Tracking and Navigation*, 2001, section 5.4.2). A time at which the
average lies above its two-sided 95 % band is one at which the filter claims more
than it knows; below, less.

From the records a run keeps: the error of the estimate against the truth, per body
axis (``attitude_error_body_rad``, ``gyro_bias_error_rad_s``), and the 3-sigma the
filter reports per body axis (``attitude_sigma3_rad``, ``gyro_bias_sigma3_rad_s``).
The records hold the covariance's diagonal only, so the NEES here is the sum over the
axes of (e_i / sigma_i)^2, which is chi-square(3) when the axes' errors are
uncorrelated; correlated errors widen its spread, not its mean of 3. Beside it, per
axis: the share of samples whose error lies outside the reported 3-sigma (0.27 % for a
Gaussian error), and the error's mean over its sigma, which a white error keeps near
zero and a systematic one (an onboard model's, a bias the state does not carry) does not.

Samples are grouped by phase (the mode, where the estimate exists: status coarse or
fine) and lighting (Sun or eclipse), after ``settle_s`` in the phase, so that the
filter's convergence from its initial covariance is not counted against it.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy import stats

from controllers.base import AD_COARSE, AD_FINE

QUANTITIES = {  # name: (error record, reported 3-sigma record)
    "attitude": ("attitude_error_body_rad", "attitude_sigma3_rad"),
    "gyro_bias": ("gyro_bias_error_rad_s", "gyro_bias_sigma3_rad_s"),
    "rate": ("rate_error_body_rad_s", "rate_sigma3_rad_s"),
}
PHASES = ("nominal", "spin")
BAND = 0.95  # two-sided probability of the NEES band


def nees_band(n_runs: int, dof: int = 3, probability: float = BAND) -> tuple[float, float]:
    """The two-sided band of the NEES averaged over ``n_runs`` runs: chi-square(dof n) / n."""
    tail = (1.0 - probability) / 2.0
    k = dof * n_runs
    return float(stats.chi2.ppf(tail, k) / n_runs), float(stats.chi2.ppf(1.0 - tail, k) / n_runs)


def _phase_masks(runs: Sequence[dict], modes: Sequence[str], settle_s: float) -> dict[str, np.ndarray]:
    """Per phase, the samples (T,) where every run is in it with an estimate, ``settle_s`` after
    each run entered it."""
    t = runs[0]["t_s"]
    masks = {}
    for phase in PHASES:
        code = modes.index(phase)
        every = np.ones(len(t), bool)
        for rec in runs:
            inside = (rec["mode"] == code) & np.isin(rec["ad_status"], (AD_COARSE, AD_FINE))
            entered = np.maximum.accumulate(np.where(inside & ~np.r_[False, inside[:-1]], t, -np.inf))
            every &= inside & (t - entered >= settle_s)
        masks[phase] = every
    return masks


def consistency(runs: Sequence[dict], modes: Sequence[str], settle_s: float = 600.0) -> dict:
    """The estimator's consistency over seeded runs of one scenario, per phase and lighting.

    ``runs``: the records of N runs on one time grid (the same scenario, other seeds),
    each ``{name: array}`` with ``t_s``, ``mode``, ``ad_status``, ``eclipse`` and the
    records of ``QUANTITIES``. ``modes``: the mode names in their code order.

    Returns ``{"n_runs", "band", "groups": {"PHASE_LIGHT": {"n_samples", QUANTITY: {
    "nees_mean", "in_band", "above_band", "outside_3sigma" (3,), "mean_error_over_sigma" (3,)}}}}``:
    ``in_band`` and ``above_band`` are shares of the samples (times) whose run-averaged
    NEES lies inside the band and above it; ``outside_3sigma`` the share of samples
    (all runs) whose error lies outside the reported 3-sigma, per body axis.
    """
    n = len(runs)
    lo, hi = nees_band(n)
    eclipse = runs[0]["eclipse"].astype(bool)
    groups = {}
    for phase, in_phase in _phase_masks(runs, modes, settle_s).items():
        for light, lit in (("sun", ~eclipse), ("eclipse", eclipse)):
            sel = in_phase & lit
            if not sel.any():
                continue
            group = {"n_samples": int(sel.sum())}
            for name, (error_key, sigma3_key) in QUANTITIES.items():
                e = np.stack([rec[error_key][sel] for rec in runs])  # (N, T, 3)
                sigma = np.stack([rec[sigma3_key][sel] for rec in runs]) / 3.0
                z = e / sigma
                nees = np.mean(np.sum(z * z, axis=2), axis=0)  # (T,): averaged over the runs
                group[name] = {
                    "nees_mean": float(np.mean(nees)),
                    "in_band": float(np.mean((nees >= lo) & (nees <= hi))),
                    "above_band": float(np.mean(nees > hi)),
                    "outside_3sigma": np.mean(np.abs(z) > 3.0, axis=(0, 1)).tolist(),
                    "mean_error_over_sigma": np.mean(z, axis=(0, 1)).tolist(),
                }
            groups[f"{phase}_{light}"] = group
    return {"n_runs": n, "band": [lo, hi], "settle_s": settle_s, "groups": groups}
