"""A magnetic rate damper, as an example of a controller of your own.

The law asks the magnetorquers for the torque tau = -k_d omega_BO, body axes
[N m], where omega_BO is the gyro's rate (less the estimated bias) relative
to the onboard orbit frame [rad/s]; the coil driver realises it as
m = B x tau / |B|^2 within the coils' box, so only the part across the field
survives. The wheel is left alone. It needs no attitude: omega_BO is the
gyro's rate less the orbit frame's, which the onboard ephemeris gives in body
axes through the estimate; before an estimate exists (``AD_NONE``) the orbit
rate term is zero and the law damps omega_BI.

Fly it as the de-tumble law of the shipped flight software, under its mode
manager (``detumble_mode.toml`` beside this file: ``controller.type = "acs"``,
``controller.detumble_law = "python"``, ``controller.detumble_factory =
"examples/rate_damper/laws.py:make"``), or as a whole controller of its own
with no mode manager (``detumble.toml``: ``controller.type = "python"``,
``controller.factory``). Either way ``controller.parameters = [k_d]``, k_d in
N m s. It serves both because its ``mode`` argument is optional.
"""

from __future__ import annotations

from controllers.base import ActuatorCommand, Navigation

DEFAULT_KD_NMS = 2e-4  # [N m s]: about 1e-5 N m, the coils' reach, at 0.05 rad/s


class RateDamper:
    """tau = -k_d omega_BO through the magnetorquers; the wheel idle. Stateless."""

    def __init__(self, kd_nms: float = DEFAULT_KD_NMS):
        if not kd_nms > 0.0:
            raise ValueError(f"controller.parameters = [{kd_nms!r}] is not allowed: expected k_d > 0 N m s")
        self.kd_nms = float(kd_nms)

    def __call__(self, nav: Navigation, mode: str | None = None) -> ActuatorCommand:
        omega_bo = nav.omega_body_rad_s - nav.omega_oi_body_rad_s  # [rad/s], B
        return ActuatorCommand(torque_body_nm=-self.kd_nms * omega_bo, wheel_torque_bus_nm=0.0)


def make(scenario) -> RateDamper:
    """The factory aosat-mj calls: ``controller.parameters`` = [k_d] (N m s), or none for the default."""
    params = scenario.controller.parameters or (DEFAULT_KD_NMS,)
    if len(params) != 1:
        raise ValueError(f"controller.parameters = {list(params)!r} is not allowed: expected [k_d] (N m s)")
    return RateDamper(params[0])
