"""Torque-free: the bus, the wheel and the loose bed alone conserve momentum, and the bed only dissipates."""


from __future__ import annotations

import numpy as np
import pytest

from aosat_mj.config import ContactsSection
from aosat_mj.loading import load_scenario
from spin_helpers import Flown


# --------------------------------------------------------------------------
# Torque-free: bus, wheel and loose bed alone
# --------------------------------------------------------------------------

TORQUE_FREE_S = 30.0  # [s]
STEP_S = ContactsSection().timestep_s  # [s] the loose bed's default physics step (10 ms)


def torque_free_scenario(omega_body_rpm, timestep_s: float = STEP_S, loose: bool = True):
    """Nothing external, actuators off; the wheel at -1000 rpm; the bed loose from t = 0.

    The contacts keep their default softness (``regolith.solref_timeconst_s``)
    whatever the step, so that halving the step changes the integration only.
    """
    overrides = ["controller.type=off", "disturbances.gravity_gradient=false", "disturbances.drag=false",
                 "disturbances.srp=false", "initial.wheel_speed_rpm=-1000.0",
                 "initial.omega_body_rpm=[{},{},{}]".format(*omega_body_rpm)]
    if loose:
        overrides += ['regolith.state="loose"', "regolith.count=100", f"contacts.timestep_s={timestep_s}"]
    else:  # the rigid spacecraft under the loose bed's integrator and step
        overrides += ["physics.integrator=implicitfast", f"physics.timestep_s={timestep_s}",
                      "physics.adaptive_step=false"]
    return load_scenario("tumble", overrides, duration_s=TORQUE_FREE_S)


NUTATING_RPM = (1.0, 0.1, 0.1)  # a spin about x with a transverse rate: the bus nutates


@pytest.fixture(scope="module")
def torque_free():
    cache: dict = {}

    def get(omega_body_rpm=NUTATING_RPM, timestep_s=STEP_S, loose=True) -> Flown:
        key = (omega_body_rpm, timestep_s, loose)
        if key not in cache:
            cache[key] = Flown(torque_free_scenario(omega_body_rpm, timestep_s, loose))
        return cache[key]

    return get


def momentum_drift(run: Flown) -> float:
    """max_t |H(t) - H(0)| over the largest momentum of bus, wheel and bed together [-]."""
    rec = run.records
    h = rec["h_total_eci_nms"]
    parts = sum(np.linalg.norm(rec[f"h_{p}_eci_nms"], axis=1) for p in ("bus", "wheel", "regolith"))
    return float(np.max(np.linalg.norm(h - h[0], axis=1)) / np.max(parts))


def test_torque_free_spin_about_x_conserves_angular_momentum(torque_free):
    """A spin about body x (near a principal axis), wheel at -1000 rpm, bed loose, nothing external.

    The loose bed's integrator (implicitfast, CG, elliptic) conserves the total
    momentum of bus, wheel and bed to 3e-7 per second here (docs/validation.md, "Contacts";
    measured 8.8e-8 /s at 10 ms, 1.7e-7 /s at 20 ms): 9e-6 over 30 s, in units
    of max(|h_bus| + |h_wheel| + |h_bed|) (|H| itself is 1.1e-3 N m s, the bus's
    3.7e-3 and the wheel's -2.5e-3 nearly cancelling).
    """
    run = torque_free((1.0, 0.0, 0.0))
    assert run.result.error is None
    assert momentum_drift(run) < 3e-7 * TORQUE_FREE_S


def test_torque_free_nutating_drift_is_the_integrators_and_halves_with_the_step(torque_free):
    """With a transverse rate (0.1 rpm on y and z: a nutating gyrostat) the drift is larger.

    implicitfast is an Euler-family step that leaves the gyroscopic terms out
    of its implicit part: its error on a body rotating off a principal axis is
    first order in the step, c dt per second with c = 5.7e-4 s^-2 measured
    (5.7e-6 /s at 10 ms, 1.1e-5 /s at 20 ms; 1.7e-4 in 30 s at 10 ms), held
    here to 1.5 c dt. Halving the step must halve it (measured ratio 0.500;
    0.4-0.6 leaves the contacts, which change with the step, their share).
    The rigid spacecraft flown with the same integrator and step (rate-adaptive
    stepping off) drifts as much (measured 1.9e-4, loose / rigid 0.90): the
    contacts add nothing of their own, where a solver residual acting as an
    internal force (RK4 with CG, ContactsSection) would show as a loose drift
    well above the rigid one. (RK4 on the rigid spacecraft: 2e-13.)
    """
    coarse, fine = torque_free(timestep_s=STEP_S), torque_free(timestep_s=STEP_S / 2)
    rigid = torque_free(timestep_s=STEP_S, loose=False)
    for run in (coarse, fine, rigid):
        assert run.result.error is None
    drift = momentum_drift(coarse)
    assert drift < 1.5 * 5.7e-4 * STEP_S * TORQUE_FREE_S
    assert 0.4 < momentum_drift(fine) / drift < 0.6
    assert 0.5 < drift / momentum_drift(rigid) < 2.0
    # The summary's figure is the same measure at the end (nothing external: no impulse).
    assert coarse.summary["angular_momentum_drift_rel"] <= drift * (1 + 1e-9)


def test_torque_free_bed_only_dissipates(torque_free):
    """Kinetic energy may only fall, the ledger's dissipation only grow, and they are one thing.

    With nothing acting (motor off, no bearing friction, no external torque) the
    ledger's work is zero, so energy_dissipated_bed_j = -(T - T0) to rounding
    (1e-12 of T0 = 0.131 J, the wheel's at -1000 rpm). T may rise only by the
    step's own first-order energy error on the nutating gyrostat (the rigid
    spacecraft at the same 10 ms step gains 1.5e-9 J/s, 4.5e-8 J in 30 s,
    halving with the step) and by the elastic energy a soft contact hands
    back (1/2 m k delta^2 with k = 1/(0.95 x 0.02 s)^2 = 2800 s^-2: 5e-10 J for
    100 grains of 2.5 g each sunk by 1 % of 4 mm). Tolerance 5e-9 J, against
    a measured largest rise above the running minimum of 3.5e-10 J and a
    dissipation of 7.3e-6 J, 1400 times the tolerance.
    """
    run = torque_free()
    rec = run.records
    energy, dissipated = rec["kinetic_energy_j"], rec["energy_dissipated_bed_j"]
    tolerance_j = 5e-9
    np.testing.assert_allclose(dissipated, -(energy - energy[0]), rtol=0, atol=1e-12 * energy[0])
    assert np.max(energy - np.minimum.accumulate(energy)) < tolerance_j
    assert np.max(np.maximum.accumulate(dissipated) - dissipated) < tolerance_j
    assert dissipated[-1] > 1000 * tolerance_j
    # Only the bed can have taken it: the rigid spacecraft under the same step loses
    # nothing (it gains its integrator's 4.5e-8 J).
    rigid = torque_free(loose=False).records["kinetic_energy_j"]
    assert rigid[-1] - rigid[0] > -tolerance_j
