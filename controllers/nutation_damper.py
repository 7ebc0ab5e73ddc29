"""Active nutation damping by the magnetorquers, for a spin about any body axis.

A spin about the minor axis (body z for AOSAT-1, the long axis) with an internal
energy sink goes flat: the nutation grows (``aosat_mj.science.nutation``). The
reaction wheel cannot hold it, since its axis (x) lies across the spin. The coils
can: the law asks for the torque that takes the rate across the spin axis a away,

    tau = -k_n J_t (omega - (omega . a) a),

body axes [N m], with omega the gyro's rate less the estimated bias [rad/s], J_t the
transverse moment [kg m^2] and k_n the damping rate [1/s]. It leaves the spin about a
alone. The coil driver realises it as m = B x tau / |B|^2, so only the part across
the field acts; averaged over an orbit the field turns enough that every transverse
direction is reached (the same argument as for B-dot, Stickler and Alfriend, "Elementary
magnetic attitude control system", J. Spacecraft and Rockets 13(5), 1976).

Fly it as a whole controller with no mode manager (``controller.type = "python"``,
``controller.factory = "controllers.nutation_damper:make"``) with
``controller.parameters = [axis, k_n, J_t]``: axis 0, 1 or 2 for body x, y or z.
"""

from __future__ import annotations

import numpy as np

from controllers.base import ActuatorCommand, Navigation


class NutationDamper:
    """tau = -k_n J_t omega_perp through the magnetorquers; the wheel idle. Stateless."""

    def __init__(self, axis: int, gain_per_s: float, inertia_transverse_kgm2: float):
        if axis not in (0, 1, 2):
            raise ValueError(f"controller.parameters[0] = {axis!r} is not allowed: expected 0, 1 or 2 (body x, y, z)")
        for i, (name, value) in enumerate((("k_n", gain_per_s), ("J_t", inertia_transverse_kgm2)), start=1):
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f"controller.parameters[{i}] = {value!r} is not allowed: expected {name} > 0")
        self.axis_body = np.eye(3)[axis]
        self.gain_nms = float(gain_per_s) * float(inertia_transverse_kgm2)  # k_n J_t [N m s]

    def __call__(self, nav: Navigation, mode: str | None = None) -> ActuatorCommand:
        omega = nav.omega_body_rad_s
        across = omega - float(omega @ self.axis_body) * self.axis_body
        return ActuatorCommand(torque_body_nm=-self.gain_nms * across, wheel_torque_bus_nm=0.0)


def make(scenario) -> NutationDamper:
    """The factory: ``scenario.controller.parameters = [axis, k_n [1/s], J_t [kg m^2]]``."""
    params = tuple(scenario.controller.parameters)
    if len(params) != 3:
        raise ValueError(f"controller.parameters = {list(params)!r} is not allowed: expected [axis, k_n, J_t]")
    return NutationDamper(int(params[0]), float(params[1]), float(params[2]))
