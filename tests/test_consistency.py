"""aosat_mj.consistency against closed forms: synthetic runs whose errors are drawn from the
covariance reported (consistent), from twice it (overconfident), and with an offset (a
systematic error).

Statistical bounds hold at a fixed seed with a stated false-alarm rate: 20 runs of 5000
samples, chi-square(3) per sample.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from aosat_mj.consistency import consistency, nees_band
from controllers.base import AD_COARSE, AD_FINE, AD_NONE
from controllers.mode_manager import MODES

N_RUNS, N_SAMPLES = 20, 5000
SIGMA3 = np.array([3e-3, 6e-3, 1.5e-2])  # [rad] reported per axis: unequal, so a mix-up of axes shows


def _runs(scale: float = 1.0, offset_sigma=(0.0, 0.0, 0.0), seed: int = 0) -> list[dict]:
    rng = np.random.default_rng(seed)
    t = np.arange(N_SAMPLES, dtype=float)
    mode = np.full(N_SAMPLES, MODES.index("nominal"), np.int16)
    mode[N_SAMPLES // 2:] = MODES.index("spin")
    status = np.full(N_SAMPLES, AD_FINE, np.int8)
    status[:100] = AD_NONE  # not initialised yet: never assessed
    status[100:200] = AD_COARSE
    eclipse = (t % 1000) >= 650
    sigma = np.broadcast_to(SIGMA3 / 3.0, (N_SAMPLES, 3))
    runs = []
    for _ in range(N_RUNS):
        e = (rng.standard_normal((N_SAMPLES, 3)) * scale + np.asarray(offset_sigma)) * sigma
        runs.append({"t_s": t, "mode": mode, "ad_status": status, "eclipse": eclipse,
                     "attitude_error_body_rad": e, "attitude_sigma3_rad": np.array(3.0 * sigma),
                     "gyro_bias_error_rad_s": e * 1e-3, "gyro_bias_sigma3_rad_s": np.array(3e-3 * sigma),
                     "rate_error_body_rad_s": e * 1e-2, "rate_sigma3_rad_s": np.array(3e-2 * sigma)})
    return runs


def test_the_band_is_chi_square_over_n():
    lo, hi = nees_band(20)
    assert lo == pytest.approx(stats.chi2.ppf(0.025, 60) / 20) and hi == pytest.approx(stats.chi2.ppf(0.975, 60) / 20)
    assert lo < 3.0 < hi


def test_a_consistent_filter_is_inside_the_band():
    out = consistency(_runs(), MODES, settle_s=50.0)
    assert set(out["groups"]) == {"nominal_sun", "nominal_eclipse", "spin_sun", "spin_eclipse"}
    for group in out["groups"].values():
        for quantity in ("attitude", "gyro_bias", "rate"):
            q = group[quantity]
            # The run-averaged NEES of ~900-1700 times: mean 3 within 4 standard errors
            # (each sample's sd is sqrt(6 / 20)); inside the band 95 % +- 4 binomial sd.
            n = group["n_samples"]
            assert q["nees_mean"] == pytest.approx(3.0, abs=4 * np.sqrt(6 / N_RUNS / n))
            assert q["in_band"] == pytest.approx(0.95, abs=4 * np.sqrt(0.05 * 0.95 / n))
            # 0.27 % outside 3 sigma; errors' mean over sigma 0 within 4 standard errors.
            for share, mean in zip(q["outside_3sigma"], q["mean_error_over_sigma"]):
                assert share == pytest.approx(0.0027, abs=4 * np.sqrt(0.0027 / (n * N_RUNS)))
                assert mean == pytest.approx(0.0, abs=4 / np.sqrt(n * N_RUNS))


def test_the_settling_and_the_samples_without_an_estimate_are_left_out():
    out = consistency(_runs(), MODES, settle_s=50.0)
    # Nominal from t = 100 s (the first estimate) + 50 s: 2350 samples; spin from 2500 + 50: 2450.
    nominal = out["groups"]["nominal_sun"]["n_samples"] + out["groups"]["nominal_eclipse"]["n_samples"]
    spin = out["groups"]["spin_sun"]["n_samples"] + out["groups"]["spin_eclipse"]["n_samples"]
    assert (nominal, spin) == (2500 - 150, 2500 - 50)


def test_an_overconfident_filter_is_above_the_band():
    """Errors twice what the filter claims: NEES 12, every time above the band, 13 % outside 3 sigma."""
    q = consistency(_runs(scale=2.0), MODES)["groups"]["nominal_sun"]["attitude"]
    assert q["nees_mean"] == pytest.approx(12.0, rel=0.05)
    assert q["above_band"] == 1.0 and q["in_band"] == 0.0
    expected = 2 * stats.norm.sf(1.5)  # |2 x N(0, 1)| > 3
    assert q["outside_3sigma"] == pytest.approx([expected] * 3, abs=0.01)


def test_a_systematic_error_shows_in_the_mean_of_its_axis():
    q = consistency(_runs(offset_sigma=(0.0, 1.0, 0.0)), MODES)["groups"]["spin_sun"]["attitude"]
    means = q["mean_error_over_sigma"]
    assert means[1] == pytest.approx(1.0, abs=0.05) and abs(means[0]) < 0.05 and abs(means[2]) < 0.05
    assert q["nees_mean"] == pytest.approx(4.0, rel=0.05)  # 3 + the offset's square
