"""Which law flies in which mode (controllers/laws.py), the validation of every law's
gains, and the package's independence from the simulator.

The laws themselves are tested in test_laws_attitude_pd.py, test_laws_bdot.py and
test_laws_spin.py.
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from controllers import laws
from controllers.base import ActuatorCommand, OffController
from controllers.laws import (
    BangBangBdotGains,
    BdotBangBang,
    BdotFiniteDifference,
    BdotGains,
    BdotGyro,
    DespinControl,
    DespinGains,
    DetumblePD,
    DetumblePDGains,
    ModeController,
    NominalPD,
    NominalPDGains,
    SafeMode,
    SpinControl,
    SpinGains,
    make_law,
)
from law_inputs import B_BODY_T, BANG_BANG_GAINS, BDOT_GAINS, RPM, readings


def test_zero_error_and_zero_rate_give_zero_commands():
    r = readings()  # identity q_BO, zero rates
    for law in (DetumblePD(), NominalPD(), BdotGyro(BDOT_GAINS), BdotBangBang(BANG_BANG_GAINS)):
        cmd = law(r)
        m = cmd.torque_body_nm if cmd.torque_body_nm is not None else cmd.dipole_body_am2
        assert np.array_equal(m, [0.0, 0.0, 0.0]) and cmd.wheel_torque_bus_nm == 0.0
    # At the target rate with no transverse rate: no wheel or coil torque.
    cmd = SpinControl()(readings(omega=(1 * RPM, 0, 0)))
    assert cmd.wheel_torque_bus_nm == 0.0 and np.array_equal(cmd.torque_body_nm, [0, 0, 0])



# --------------------------------------------------------------------------
# Validation of the gains
# --------------------------------------------------------------------------


BAD_GAINS = [
    (DetumblePDGains, "detumble", "kp", -9e-5),
    (DetumblePDGains, "detumble", "kd", -0.009),
    (DetumblePDGains, "detumble", "kd", 0.0),
    (NominalPDGains, "nominal", "kp", -9e-5),
    (NominalPDGains, "nominal", "kp", 0.0),  # nominal must track attitude
    (NominalPDGains, "nominal", "kd", -9e-3),
    (BdotGains, "bdot", "k", -2.7e-5),
    (BdotGains, "bdot", "k", 0.0),
    (BdotGains, "bdot", "k", float("nan")),
    (BdotGains, "bdot", "min_field_t", -1e-6),
    (BdotGains, "bdot", "max_sample_gap_s", 0.0),
    (BangBangBdotGains, "bdot_bang_bang", "max_dipole_am2", -0.2),
    (BangBangBdotGains, "bdot_bang_bang", "max_dipole_am2", float("inf")),
    (SpinGains, "spin", "k1", -7e-3),
    (SpinGains, "spin", "k1", 0.0),
    (SpinGains, "spin", "k2", -7e-4),
    (SpinGains, "spin", "max_spin_rate_rpm", 0.0),
    (SpinGains, "spin", "k1", True),  # a bool is not a gain
    (DespinGains, "despin", "k1", -7e-3),
    (DespinGains, "despin", "k2", -7e-4),
    (DespinGains, "despin", "k2", "7e-4"),
    (SpinGains, "spin", "profile", "smooth"),
    (SpinGains, "spin", "profile", "Ramp"),  # names are exact
    (DespinGains, "despin", "profile", 1),
    (SpinGains, "spin", "tangential_to_centrifugal", 0.0),
    (SpinGains, "spin", "tangential_to_centrifugal", -0.5),
    (DespinGains, "despin", "tangential_to_centrifugal", 0.0),
    (DespinGains, "despin", "tangential_to_centrifugal", float("inf")),
    (SpinGains, "spin", "inertia_xx_kgm2", -0.0351),
    (DespinGains, "despin", "inertia_xx_kgm2", -1e-9),
    (DespinGains, "despin", "inertia_xx_kgm2", float("nan")),
]


@pytest.mark.parametrize("cls, section, name, value", BAD_GAINS)
def test_wrong_gains_raise_a_one_line_error_naming_the_field(cls, section, name, value):
    with pytest.raises(ValueError) as e:
        cls(**{name: value})
    msg = str(e.value)
    assert msg.startswith(f"{section}.{name} = {value!r} is not allowed: expected ")
    assert "\n" not in msg


def test_zero_is_allowed_where_it_means_something():
    assert DetumblePDGains(kp=0).kp == 0.0  # pure rate damping
    assert SpinGains(k2=0).k2 == 0.0  # no transverse damping
    assert BdotGains(min_field_t=0).min_field_t == 0.0
    assert isinstance(DetumblePDGains(kp=1).kp, float)


# --------------------------------------------------------------------------
# Safe mode, the mode table, the package's imports
# --------------------------------------------------------------------------


def test_safe_mode_is_the_off_controller():
    law = SafeMode()
    assert isinstance(law, OffController)
    cmd = law(readings(omega=(1, 2, 3)))
    assert cmd is OffController()(readings(), "safe")
    assert np.array_equal(cmd.dipole_body_am2, [0, 0, 0]) and cmd.wheel_torque_bus_nm == 0.0


def test_every_simulator_mode_has_a_law():
    from aosat_mj.config import MODES

    assert set(laws.LAWS_BY_MODE) == set(MODES)
    for mode in MODES:
        cmd = make_law(mode)(readings(omega=(0.1, 0.2, 0.3)))
        assert isinstance(cmd, ActuatorCommand)


@pytest.mark.parametrize("name, cls, gains", [
    ("pd", DetumblePD, DetumblePDGains()), ("bdot_fd", BdotFiniteDifference, BDOT_GAINS),
    ("bdot_gyro", BdotGyro, BDOT_GAINS), ("bdot_bang_bang", BdotBangBang, BANG_BANG_GAINS)])
def test_detumble_law_by_name(name, cls, gains):
    law = make_law("detumble", detumble=name, gains=gains)
    assert type(law) is cls and law.gains is gains
    assert type(make_law("nominal", detumble=name)) is NominalPD


def test_make_law_rejects_unknown_names_and_passes_gains():
    with pytest.raises(ValueError, match=r"^controller\.detumble = 'bdot' is not allowed"):
        make_law("detumble", detumble="bdot")
    with pytest.raises(ValueError, match=r"^controller\.mode = 'tumble' is not allowed"):
        make_law("tumble")
    law = make_law("spin", gains=SpinGains(spin_rate_rpm=2.0))
    assert law.gains.spin_rate_rpm == 2.0


def test_mode_controller_dispatches_and_resets_memory_on_mode_entry():
    fd = BdotFiniteDifference(BDOT_GAINS)
    ctl = ModeController({"detumble": fd})
    assert ctl.laws["detumble"] is fd and type(ctl.laws["spin"]) is SpinControl
    assert np.array_equal(ctl(readings(t=0.0), "detumble").dipole_body_am2, [0, 0, 0])
    assert np.any(ctl(readings(b=1.01 * B_BODY_T, t=0.1), "detumble").dipole_body_am2 != 0)
    assert ctl(readings(), "spin").wheel_torque_bus_nm > 0
    # Back in de-tumble: a first sample again, not a difference across the spin phase.
    assert np.array_equal(ctl(readings(b=1.02 * B_BODY_T, t=0.3), "detumble").dipole_body_am2,
                          [0, 0, 0])
    with pytest.raises(ValueError, match=r"^controller\.mode = 'warp' is not allowed"):
        ctl(readings(), "warp")


def test_every_law_is_also_a_simulator_controller():
    # controllers.base.Controller calls law(readings, mode); the laws ignore mode.
    r = readings(omega=(0.1, 0.0, 0.0), b=B_BODY_T)
    for law in (DetumblePD(), NominalPD(), BdotGyro(BDOT_GAINS), BdotBangBang(BANG_BANG_GAINS),
                SpinControl(),
                DespinControl(), SafeMode()):
        a, b = law(r, "detumble"), law(r)
        for name in ("dipole_body_am2", "torque_body_nm", "wheel_torque_bus_nm"):
            assert np.array_equal(getattr(a, name), getattr(b, name))


def test_controllers_import_neither_mujoco_nor_rerun_nor_the_simulator():
    # Every module of the package, imported alone in a fresh interpreter.
    code = ("import importlib, pkgutil, sys, controllers; "
            "[importlib.import_module('controllers.' + m.name) "
            "for m in pkgutil.iter_modules(controllers.__path__)]; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('mujoco', 'rerun', 'aosat_mj')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=Path(__file__).resolve().parents[1])
    assert out.stdout.strip() == "[]"
