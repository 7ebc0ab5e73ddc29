"""The spin and de-spin laws (controllers/spin.py, paper Eqs. 17-18) against hand computations.

Tolerances: a law is a handful of float operations (products, sums, one
division), each correctly rounded to 2**-53 = 1.1e-16 relative, so a result
compared with the same quantity computed by hand in another order agrees to
a few units in the last place; 1e-15 relative (about 9 ulp) is rounding-level
with margin. Where the inputs are powers of two the operations are exact but
for one division, and the result is compared exactly (==) or at 1e-15.
"""

import math

import numpy as np
import pytest

from controllers.laws import ModeController, make_law
from controllers.spin import SPIN_PROFILES, DespinControl, DespinGains, SpinControl, SpinGains
from law_inputs import J_XX, N_ORBIT_RAD_S, RPM, readings

REL = 1e-15  # rounding-level, see the module docstring


def test_spin_paper_gains_are_the_defaults():
    g = SpinGains()
    assert (g.k1, g.k2, g.spin_rate_rpm, g.max_spin_rate_rpm) == (7e-3, 7e-4, 1.0, 4.0)
    assert DespinGains() == DespinGains(k1=7e-3, k2=7e-4)


def test_spin_from_rest_spins_the_bus_up_about_plus_x():
    # omega_BO = 0, target 1 rpm: omega_ex = -2 pi/60, tau_rw = K1 2 pi/60
    # = 7e-3 * 0.10471975511965977 = 7.330382858376184e-4 N m (1e-15).
    cmd = SpinControl()(readings())
    assert cmd.dipole_body_am2 is None
    assert cmd.wheel_torque_bus_nm == pytest.approx(7.330382858376184e-4, rel=REL)
    assert np.array_equal(cmd.torque_body_nm, [0.0, 0.0, 0.0])


def test_spin_acts_on_the_rate_relative_to_the_orbit_frame():
    # omega_BI = (1 rpm, 0.01, -0.02) rad/s, omega_OI = (n, -n, 0):
    # omega_BO = (1 rpm - n, 0.01 + n, -0.02), omega_e = (-n, 0.01 + n, -0.02);
    # tau_rw = K1 n; tau_m = -K2 (0, 0.01 + n, -0.02) (a few roundings: 1e-15;
    # the x error -n is the difference of 0.105 and 0.104, cancellation: 1e-13).
    n = N_ORBIT_RAD_S
    cmd = SpinControl()(readings(omega=(RPM, 0.01, -0.02), omega_oi=(n, -n, 0.0)))
    assert cmd.wheel_torque_bus_nm == pytest.approx(7e-3 * n, rel=1e-13)
    np.testing.assert_allclose(cmd.torque_body_nm, [0.0, -7e-4 * (0.01 + n), 1.4e-5],
                               rtol=REL, atol=0)


def test_spin_target_is_configurable():
    # 3 rpm target from 1 rpm: tau_rw = K1 * 2 rpm = 7e-3 * 2 * 2 pi/60 (1e-15).
    cmd = SpinControl(SpinGains(spin_rate_rpm=3.0))(readings(omega=(RPM, 0, 0)))
    assert cmd.wheel_torque_bus_nm == pytest.approx(7e-3 * 2 * RPM, rel=REL)


def test_despin_brakes_the_bus():
    # From 1 rpm with a zero target: tau_rw = -K1 * 2 pi/60 (1e-15).
    cmd = DespinControl()(readings(omega=(RPM, 0, 0)))
    assert cmd.wheel_torque_bus_nm == pytest.approx(-7.330382858376184e-4, rel=REL)
    assert isinstance(DespinControl(), SpinControl)
    assert DespinControl()(readings()).wheel_torque_bus_nm == 0.0


@pytest.mark.parametrize("rate", [4.01, 10.0, -0.5, float("nan"), float("inf")])
def test_spin_rejects_a_target_the_wheel_cannot_hold_or_a_negative_one(rate):
    with pytest.raises(ValueError) as e:
        SpinGains(spin_rate_rpm=rate)
    msg = str(e.value)
    assert msg.startswith(f"spin.spin_rate_rpm = {rate!r} is not allowed: expected ")
    assert "\n" not in msg


def test_spin_accepts_the_bounds():
    assert SpinGains(spin_rate_rpm=4.0).spin_rate_rpm == 4.0
    assert SpinGains(spin_rate_rpm=0).spin_rate_rpm == 0.0
    assert SpinGains(spin_rate_rpm=4.5, max_spin_rate_rpm=4.6).spin_rate_rpm == 4.5


# --------------------------------------------------------------------------
# Spin-up and spin-down profiles ("step", the paper's; "ramp", for the loose bed)
# --------------------------------------------------------------------------

WHEEL_MAX_NM = 4e-3  # [N m] the wheel's torque limit (docs/physics.md section 6)


def test_profile_defaults():
    # inertia_xx_kgm2 None: the nominal J_xx is the flight software's, given from [flight].
    for g in (SpinGains(), DespinGains()):
        assert (g.profile, g.tangential_to_centrifugal, g.inertia_xx_kgm2) == ("step", 0.5, None)
    assert SPIN_PROFILES == ("step", "ramp")
    # The default's reason (SpinGains): at 1 rpm alpha = 0.5 (2 pi/60)^2 = 5.48e-3 rad/s^2,
    # a ramp of 1/(0.5 * 2 pi/60) = 19.1 s; at 4 rpm 4.8 s (by hand, to the digits quoted).
    assert 0.5 * RPM**2 == pytest.approx(5.483e-3, rel=1e-4)
    assert 1 / (0.5 * RPM) == pytest.approx(19.10, rel=1e-3)
    assert 1 / (0.5 * 4 * RPM) == pytest.approx(4.775, rel=1e-3)


STEP_READINGS = [
    dict(),
    dict(omega=(0.05, 0.01, -0.02), t=0.1),
    dict(omega=(RPM, 0.0, 0.0), omega_oi=(N_ORBIT_RAD_S, -N_ORBIT_RAD_S, 0.0), t=0.2),
    dict(omega=(-0.3, 0.2, 0.1), omega_oi=(0.0, -N_ORBIT_RAD_S, 0.0), t=0.2),  # same t
    dict(omega=(0.2, 0.0, 0.0), t=-5.0),  # time backwards: step has no memory
]


@pytest.mark.parametrize("cls, gains", [(SpinControl, SpinGains(spin_rate_rpm=2.5)),
                                        (DespinControl, DespinGains())], ids=["spin", "despin"])
def test_step_profile_is_the_paper_law_unchanged(cls, gains):
    # tau_rw = -K1 (omega_x - o_x - omega_d), evaluated in the same order as the law:
    # identical floats (==), call after call, with or without reset (no state).
    law = cls(gains)
    wd = gains.spin_rate_rpm * RPM if cls is SpinControl else 0.0
    for i, kw in enumerate(STEP_READINGS * 2):
        if i == len(STEP_READINGS):
            law.reset()
        r = readings(**kw)
        cmd = law(r)
        wx, wy, wz = r.omega_body_rad_s.tolist()
        ox, oy, oz = r.omega_oi_body_rad_s.tolist()
        assert cmd.wheel_torque_bus_nm == -gains.k1 * (wx - ox - wd)
        assert cmd.dipole_body_am2 is None
        assert np.array_equal(cmd.torque_body_nm,
                              [0.0, -gains.k2 * (wy - oy), -gains.k2 * (wz - oz)])
    assert law.omega_ref_rad_s == wd and law.omega_ref_rate_rad_s2 == 0.0
    assert law.ramp_acceleration_rad_s2 is None
    assert repr(law) == f"{cls.__name__}({gains!r})"


def test_step_profile_ignores_the_ramp_parameters():
    # "step" with other ramp settings: the same command, bit for bit.
    r = readings(omega=(0.03, 0.001, 0.0), t=3.0)
    a = SpinControl()(r)
    b = SpinControl(SpinGains(tangential_to_centrifugal=7.0, inertia_xx_kgm2=0.0))(r)
    assert a.wheel_torque_bus_nm == b.wheel_torque_bus_nm
    assert np.array_equal(a.torque_body_nm, b.torque_body_nm)


def test_spin_ramp_follows_the_closed_form_and_restarts_on_reset():
    # Target 1 rpm, ratio 0.5: alpha = 0.5 omega_d^2; from a rate w0 = 0.02 rad/s the
    # reference is omega_ref(t) = min(w0 + alpha (t - t0), omega_d), reached at
    # t0 + (omega_d - w0)/alpha = t0 + 15.45 s, i.e. between the calls k = 154 and 155
    # (0.1 s apart). The slope (feed-forward / J_xx) is the one over the period after each
    # call: alpha up to k = 153, the part left, (omega_d - omega_ref)/dt, at k = 154, 0
    # from k = 155. Tolerance: omega_ref is a sum of ~200 increments alpha dt, each dt a
    # rounded difference of times near 100 s: 200 x 1e-17 rad/s ... 1e-14 rad/s with margin;
    # the slope alpha is exact (it is the stored alpha).
    wd, ratio, w0, dt = RPM, 0.5, 0.02, 0.1
    alpha = ratio * wd * wd
    k_last = math.floor((wd - w0) / alpha / dt)
    assert k_last == 154 and 0.2 < (wd - w0) / alpha / dt - k_last < 0.8  # far from a sample
    law = SpinControl(SpinGains(profile="ramp", inertia_xx_kgm2=J_XX))
    assert law.omega_ref_rad_s is None and law.ramp_acceleration_rad_s2 is None
    for t0 in (100.0, 500.0):
        for k in range(250):
            t = t0 + k * dt
            ref = min(w0 + alpha * (t - t0), wd)
            w = ref if k else w0  # a bus that tracks perfectly (the closed-loop test: it does)
            cmd = law(readings(omega=(w, 0.0, 0.0), t=t))
            assert law.ramp_acceleration_rad_s2 == alpha
            assert law.omega_ref_rad_s == pytest.approx(ref, rel=0, abs=1e-14)
            rate = law.omega_ref_rate_rad_s2
            if k == 0:
                assert law.omega_ref_rad_s == w0  # starts at the measured rate
            if k < k_last:
                assert rate == alpha
            elif k == k_last:
                assert 0.0 < rate < alpha
                assert rate == pytest.approx((wd - law.omega_ref_rad_s) / dt, rel=1e-12)
            else:
                assert rate == 0.0 and law.omega_ref_rad_s == wd  # never passes the target
            # tau = -K1 (omega - omega_ref) + J_xx slope: both terms by hand, 1e-16 N m
            # absolute against a command of 2e-4 N m (a few roundings).
            expected = -7e-3 * (w - law.omega_ref_rad_s) + J_XX * rate
            assert cmd.wheel_torque_bus_nm == pytest.approx(expected, rel=0, abs=1e-16)
        law.reset()  # ... and the ramp starts again from the measured rate
        assert law.omega_ref_rad_s is None and law.ramp_acceleration_rad_s2 is None


def test_spin_ramp_starts_from_the_rate_relative_to_the_orbit_frame():
    # omega_BI,x = 0.05, omega_OI,x = 0.002: omega_ref starts at 0.048 rad/s (the law's own
    # subtraction, compared exactly); no error yet, so the command is the feed-forward
    # J_xx alpha alone (one product, compared exactly); transverse damping as for "step".
    law = SpinControl(SpinGains(profile="ramp", inertia_xx_kgm2=J_XX))
    alpha = 0.5 * RPM * RPM
    cmd = law(readings(omega=(0.05, 0.01, -0.02), omega_oi=(0.002, -N_ORBIT_RAD_S, 0.0), t=7.0))
    assert law.omega_ref_rad_s == 0.05 - 0.002
    assert law.omega_ref_rate_rad_s2 == alpha  # no period known yet: the full slope
    assert cmd.wheel_torque_bus_nm == J_XX * alpha
    np.testing.assert_allclose(cmd.torque_body_nm, [0.0, -7e-4 * (0.01 + N_ORBIT_RAD_S), 1.4e-5],
                               rtol=REL, atol=0)
    # Above the target the reference ramps down: slope -alpha, feed-forward -J_xx alpha.
    law2 = SpinControl(SpinGains(profile="ramp", spin_rate_rpm=1.0, inertia_xx_kgm2=J_XX))
    law2(readings(omega=(2 * RPM, 0, 0), t=0.0))
    assert law2.omega_ref_rate_rad_s2 == -alpha
    cmd = law2(readings(omega=(2 * RPM, 0, 0), t=0.1))
    assert law2.omega_ref_rate_rad_s2 == -alpha
    # tau = -K1 (2 rpm - (2 rpm - 0.1 alpha)) - J alpha: roundings of 1e-4 N m (1e-18).
    assert cmd.wheel_torque_bus_nm == pytest.approx(-7e-3 * 0.1 * alpha - J_XX * alpha,
                                                    rel=0, abs=1e-18)


def test_ramp_time_that_does_not_advance_moves_nothing():
    law = SpinControl(SpinGains(profile="ramp", inertia_xx_kgm2=J_XX))
    alpha = 0.5 * RPM * RPM
    law(readings(t=10.0))
    law(readings(t=10.0))
    assert law.omega_ref_rad_s == 0.0 and law.omega_ref_rate_rad_s2 == alpha
    law(readings(t=9.0))  # backwards: no move, and 10.0 s stays the last time
    assert law.omega_ref_rad_s == 0.0
    law(readings(t=10.1))
    # dt = 10.1 - 10.0 is 0.1 to 4e-15 relative (the rounding of 10.1): 1e-13.
    assert law.omega_ref_rad_s == pytest.approx(0.1 * alpha, rel=1e-13)
    assert law.omega_ref_rate_rad_s2 == alpha


def test_ramp_without_feed_forward():
    # inertia_xx_kgm2 = 0: tau = -K1 (omega - omega_ref) only.
    law = SpinControl(SpinGains(profile="ramp", inertia_xx_kgm2=0.0))
    law(readings(t=0.0))
    cmd = law(readings(t=1.0))
    alpha = 0.5 * RPM * RPM
    assert law.omega_ref_rate_rad_s2 == alpha
    assert cmd.wheel_torque_bus_nm == 7e-3 * alpha  # -K1 (0 - alpha * 1.0) + 0.0: exact


def test_spin_ramp_to_zero_target_is_a_step():
    # spin_rate_rpm = 0: omega_s = 0 is below the 1e-6 rad/s floor, nothing to shape.
    law = SpinControl(SpinGains(profile="ramp", spin_rate_rpm=0.0, inertia_xx_kgm2=J_XX))
    cmd = law(readings(omega=(0.05, 0, 0)))
    assert law.omega_ref_rad_s == 0.0 and law.ramp_acceleration_rad_s2 == 0.0
    assert law.omega_ref_rate_rad_s2 == 0.0
    assert cmd.wheel_torque_bus_nm == -7e-3 * 0.05


def _rigid_spin_up(law, omega0=0.0, j=J_XX, dt=0.1, t_end=60.0):
    """A perfect rigid plant about body x: J omega_dot = clip(tau_rw, +-4 mN m), explicit Euler.

    Returns times [s], rates omega_BO,x [rad/s] and the acceleration each control period
    holds [rad/s^2].
    """
    ts, ws, accs = [], [], []
    w = omega0
    for k in range(round(t_end / dt) + 1):
        t = k * dt
        tau = law(readings(omega=(w, 0.0, 0.0), t=t)).wheel_torque_bus_nm
        acc = max(-WHEEL_MAX_NM, min(WHEEL_MAX_NM, tau)) / j
        ts.append(t), ws.append(w), accs.append(acc)
        w += dt * acc
    return np.array(ts), np.array(ws), np.array(accs)


# Tolerances of the closed loop: with the feed-forward the plant follows the reference
# exactly but for rounding, |omega - omega_ref| <= 1e-13 rad/s (sums of ~600 increments
# of up to 5e-4 rad/s, each rounded to 1e-19 .. 1e-17); the P law turns that into at
# most K1/J x 1e-13 = 2e-13 rad/s^2 (K1 = 0.07), so 1e-12 rad/s^2 on the acceleration.
RATE_TOL = 1e-13  # [rad/s]
ACC_TOL = 1e-12  # [rad/s^2]


@pytest.mark.parametrize("k1", [7e-3, 0.07], ids=["paper_k1", "k1_x10_saturating"])
def test_ramp_bounds_the_bed_acceleration_in_closed_loop(k1):
    # 1 rpm from rest, ratio 0.5: alpha = 0.5 omega_d^2 = 5.48e-3 rad/s^2. Closed form:
    # omega(t_k) = min(alpha t_k, omega_d), the acceleration alpha until the arrival at
    # 1/(ratio omega_d) = 19.1 s, the part left on the period before, then 0; so the peak
    # |omega_dot| is alpha (the tangential acceleration at the bed is at most ratio times
    # the centrifugal of the held spin), and the spin is within 2 % of omega_d by
    # 1/(ratio omega_d) + 5 J/K1 (it is there at 19.2 s, never overshooting).
    wd, ratio, dt = RPM, 0.5, 0.1
    alpha = ratio * wd * wd
    gains = dict(k1=k1, k2=7e-4)
    ts, ws, accs = _rigid_spin_up(SpinControl(SpinGains(profile="ramp", inertia_xx_kgm2=J_XX, **gains)))
    assert np.max(np.abs(accs)) <= alpha + ACC_TOL
    np.testing.assert_allclose(accs[ts < 19.0], alpha, rtol=0, atol=ACC_TOL)
    np.testing.assert_allclose(ws, np.minimum(alpha * ts, wd), rtol=0, atol=RATE_TOL)
    t_ok = 1 / (ratio * wd) + 5 * J_XX / k1
    assert np.all(np.abs(ws[ts >= t_ok] - wd) <= 0.02 * wd)
    assert np.all(ws <= wd + RATE_TOL)

    # "step": the P law at once, peak min(K1 omega_d, 4 mN m) / J at the first call:
    # 0.0209 rad/s^2 = 3.8 alpha with the paper's K1 (1.9 omega_d^2, the wheel at 0.73 mN m
    # is not saturated); the torque limit over J, 0.114 rad/s^2 = 10.4 omega_d^2, at 10 K1.
    # One product and one division by hand: 1e-15.
    ts, ws, accs = _rigid_spin_up(SpinControl(SpinGains(**gains)))
    peak = min(k1 * wd, WHEEL_MAX_NM) / J_XX
    assert np.max(np.abs(accs)) == pytest.approx(peak, rel=REL) and accs[0] == np.max(accs)
    if k1 > WHEEL_MAX_NM / wd:
        assert peak == pytest.approx(0.114, rel=1e-3)
    assert peak / alpha > 3.8


def test_despin_ramp_takes_alpha_from_the_entry_rate_and_stops():
    # From w0 = -1.5 rpm (a spin about -x): omega_s = |w0|, alpha = 0.5 w0^2, and the
    # reference, and with the perfect plant the bus, rise as min(w0 + alpha t, 0) to 0,
    # reached after 1/(0.5 |w0|) = 12.7 s, and stay there (tolerances as above).
    w0, ratio, dt = -1.5 * RPM, 0.5, 0.1
    alpha = ratio * w0 * w0
    law = DespinControl(DespinGains(profile="ramp", inertia_xx_kgm2=J_XX))
    ts, ws, accs = _rigid_spin_up(law, omega0=w0)
    assert law.ramp_acceleration_rad_s2 == alpha
    assert law.omega_ref_rad_s == 0.0 and law.omega_ref_rate_rad_s2 == 0.0
    assert np.max(np.abs(accs)) <= alpha + ACC_TOL and np.all(accs >= -ACC_TOL)
    np.testing.assert_allclose(ws, np.minimum(w0 + alpha * ts, 0.0), rtol=0, atol=RATE_TOL)
    t_ok = 1 / (ratio * abs(w0)) + 5 * J_XX / 7e-3
    assert np.all(np.abs(ws[ts >= t_ok]) <= 0.02 * abs(w0))
    # The reference alone, with the bus held at w0: the same closed form (1e-14 rad/s,
    # sums of alpha dt as in the spin test).
    law.reset()
    for k in range(200):
        law(readings(omega=(w0, 0, 0), t=k * dt))
        assert law.omega_ref_rad_s == pytest.approx(min(w0 + alpha * k * dt, 0.0), rel=0, abs=1e-14)
    # A new entry at another rate, relative to O: alpha from that rate.
    law.reset()
    law(readings(omega=(2 * RPM, 0, 0), omega_oi=(0.001, 0, 0), t=0.0))
    ws0 = 2 * RPM - 0.001
    assert law.ramp_acceleration_rad_s2 == ratio * ws0 * ws0
    assert law.omega_ref_rate_rad_s2 == -ratio * ws0 * ws0
    # At rest already (below 1e-6 rad/s): the reference is 0 at once.
    law.reset()
    cmd = law(readings(omega=(1e-8, 0, 0)))
    assert law.omega_ref_rad_s == 0.0 and law.ramp_acceleration_rad_s2 == 0.0
    assert cmd.wheel_torque_bus_nm == -7e-3 * 1e-8


def test_mode_controller_restarts_the_ramp_on_entering_spin():
    spin = SpinControl(SpinGains(profile="ramp", inertia_xx_kgm2=J_XX))
    ctl = ModeController({"spin": spin})
    ctl(readings(omega=(0.01, 0, 0), t=0.0), "spin")
    ctl(readings(omega=(0.01, 0, 0), t=1.0), "spin")
    assert spin.omega_ref_rad_s == pytest.approx(0.01 + 0.5 * RPM * RPM, rel=1e-15)
    ctl(readings(t=2.0), "nominal")
    ctl(readings(omega=(0.03, 0, 0), t=3.0), "spin")
    assert spin.omega_ref_rad_s == 0.03  # from the measured rate again


def test_ramp_profile_via_the_scenario_overrides():
    from aosat_mj.loading import load_scenario
    from aosat_mj.errors import ConfigError

    s = load_scenario("spin", ["spin.profile=ramp", "despin.profile=ramp",
                               "despin.tangential_to_centrifugal=0.25", "spin.inertia_xx_kgm2=0"])
    assert s.spin.profile == "ramp" and s.despin.profile == "ramp"
    assert s.despin.tangential_to_centrifugal == 0.25 and s.spin.inertia_xx_kgm2 == 0.0
    assert make_law("spin", gains=s.spin).omega_ref_rad_s is None  # a ramp law
    for override, start in [("spin.profile=smooth", "spin.profile = 'smooth' is not allowed"),
                            ("despin.tangential_to_centrifugal=0",
                             "despin.tangential_to_centrifugal = 0.0 is not allowed"),
                            ("spin.inertia_xx_kgm2=-0.01",
                             "spin.inertia_xx_kgm2 = -0.01 is not allowed")]:
        with pytest.raises(ConfigError) as e:
            load_scenario("spin", [override])
        assert str(e.value).startswith(start) and "\n" not in str(e.value)


def test_a_ramp_refuses_a_feed_forward_inertia_that_was_neither_given_nor_derived():
    # None is what the scenario holds when aosat_mj.flight_software is to fill in J_xx.
    for cls, gains in ((SpinControl, SpinGains), (DespinControl, DespinGains)):
        with pytest.raises(ValueError, match=r"inertia_xx_kgm2 = None is not allowed: expected "):
            cls(gains(profile="ramp"))
        assert cls(gains()).gains.inertia_xx_kgm2 is None  # "step" has no feed-forward

