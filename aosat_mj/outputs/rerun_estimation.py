"""The viewer's attitude-determination tab: the estimate's errors against the truth beside what it claims.

Series under ``timeseries/estimation/`` (the views are ``rerun_style.blueprint``'s):
the attitude error [deg] and the filter's +-3 sigma per body axis, the rate error
[rad/s] and its +-3 sigma, the gyro bias estimated and true [rad/s], the status,
and the time since the last star-tracker solution [s] when one came.
``w`` is the recording's series writer (``rerun_writer``): anything with its
``series(path, values, names, colors, step=False)``.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from aosat_mj.outputs.rerun_style import XYZ_COLORS

_XYZ = ("x", "y", "z")
_FAINT = [tuple(int(c + 0.55 * (255 - c)) for c in color) for color in XYZ_COLORS]


def _with_band(w, path: str, error: np.ndarray | None, sigma3: np.ndarray | None, label: str, unit: str) -> None:
    """An error per axis and, faint, its +-3 sigma band, under ``path`` (the band as ``path``_sigma3)."""
    if error is not None:
        w.series(path, error, [f"{label} {c} [{unit}]" for c in _XYZ], XYZ_COLORS)
    if sigma3 is not None:
        w.series(f"{path}_sigma3", sigma3, [f"+3 sigma {c} [{unit}]" for c in _XYZ], _FAINT)
        w.series(f"{path}_minus_sigma3", -sigma3, [f"-3 sigma {c} [{unit}]" for c in _XYZ], _FAINT)


def log_estimation(w, a: Mapping[str, np.ndarray]) -> None:
    """Log the tab's series from the records ``a`` (those missing are left out)."""
    att = a.get("attitude_error_body_rad")
    att3 = a.get("attitude_sigma3_rad")
    _with_band(w, "timeseries/estimation/attitude_error_deg", None if att is None else np.rad2deg(att),
               None if att3 is None else np.rad2deg(att3.astype(float)), "error", "deg")
    rate3 = a.get("rate_sigma3_rad_s")
    if rate3 is not None and not np.any(rate3):  # the estimator gave none
        rate3 = None
    _with_band(w, "timeseries/estimation/rate_error", a.get("rate_error_body_rad_s"),
               None if rate3 is None else rate3.astype(float), "rate error", "rad/s")
    if "gyro_bias_est_rad_s" in a:
        w.series("timeseries/estimation/bias_est", a["gyro_bias_est_rad_s"],
                 [f"bias estimate {c} [rad/s]" for c in _XYZ], XYZ_COLORS)
    if "gyro_bias_rad_s" in a:
        w.series("timeseries/estimation/bias_true", a["gyro_bias_rad_s"],
                 [f"true bias {c} [rad/s]" for c in _XYZ], _FAINT)
    if "ad_status" in a:
        w.series("timeseries/estimation/status", a["ad_status"].astype(np.int64),
                 ["status (0 none, 1 coarse, 2 fine, 3 diverged)"], [(40, 40, 40)], step=True)
    gap = a.get("star_gap_s")
    if gap is not None and (np.diff(gap) < 0).any():  # a solution came: the gap fell
        w.series("timeseries/estimation/star_gap_s", gap, ["since the last star solution [s]"], [(90, 60, 160)])
