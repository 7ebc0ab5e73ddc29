"""Shared pieces of the loose-bed spin tests: the shortened spin-loose timeline and a flown run."""


from __future__ import annotations

import math

import numpy as np

from aosat_mj.config import MODES, FlightSection
from aosat_mj.loading import apply_overrides, load_scenario_dict, scenario_from_dict
from aosat_mj.simulator import Simulator
from controllers.mode_manager import ModeManagerParams


RPM = math.pi / 30.0  # [rad/s per rpm]
T_RELEASE_S = 2.0  # [s] the block goes loose, in nominal mode
T_SPIN_S = 5.0  # [s] spin commanded
T_DESPIN_S = 95.0  # [s] de-spin commanded
T_END_S = 155.0  # [s] a minute after the de-spin command (Table 1 req. 6)
REQ6_S = 60.0  # [s] Table 1 req. 6: spin and de-spin to steady state within 1 minute
SPIN_BAND = 0.02  # [-] Table 1 req. 5: the spin "holds within 2 %"
REST_RAD_S = 0.01  # [rad/s] de-spun: Table 1 req. 3's rate (mode_manager.despin_exit_rate_rad_s)
MANAGER = ModeManagerParams()  # the fail-safe thresholds the scenarios fly with
WHEEL_MAX_RPM = FlightSection().wheel_max_speed_rpm  # 6000 rpm, RWP015 class: the fail-safes' top speed
AOSAT1_J_XX_KGM2 = FlightSection().j_xx_kgm2  # [kg m^2] the ramp feed-forward's nominal J_xx
# Soft contacts let a sphere sink into a wall; the simulator stops a run when one is
# more than this fraction of its radius outside the chamber (aosat_mj.physics.health.CONTAINMENT_TOLERANCE).
SINK_LIMIT = 0.1  # [-] of the radius


def spin_loose_scenario(spin_rate_rpm: float, overrides=(), *, t_despin_s: float | None = T_DESPIN_S,
                        t_end_s: float = T_END_S):
    """``spin-loose`` with the timeline above, a spin target and ``section.key=value`` overrides."""
    data = apply_overrides(load_scenario_dict("spin-loose"),
                           [f"spin.spin_rate_rpm={spin_rate_rpm}", *overrides])
    data["scenario"].update(name="spin-loose-test", duration_s=t_end_s)
    data["events"] = [{"t_s": T_RELEASE_S, "action": "release"},
                      {"t_s": T_SPIN_S, "action": "mode", "value": "spin"}]
    if t_despin_s is not None:
        data["events"].append({"t_s": t_despin_s, "action": "mode", "value": "despin"})
    return scenario_from_dict(data)


class Flown:
    """One flown configuration: the simulator (its final state, its model) and the result."""

    def __init__(self, scenario, aosat=None):
        self.scenario = scenario
        self.sim = Simulator(scenario, aosat=aosat)
        self.result = self.sim.run()
        self.summary = self.result.summary
        self.records = self.result.records

    def mask(self, mode: str) -> np.ndarray:
        return self.records["mode"] == MODES.index(mode)

    def fail_safes(self) -> list[dict]:
        return [tr for tr in self.summary["mode_transitions"] if tr["reason"].startswith("fail-safe")]

    def coning_bo_deg(self) -> np.ndarray:
        """What the mode manager watches: the angle of omega_BO from body x [deg]."""
        o = self.records["omega_bo_body_rad_s"]
        return np.degrees(np.arctan2(np.linalg.norm(o[:, 1:], axis=1), o[:, 0]))

    def held(self) -> np.ndarray:
        """The held spin: from the settle time to the end of the spin mode."""
        t = self.records["t_s"]
        return self.mask("spin") & (t >= T_SPIN_S + self.summary["spin_settle_time_s"] - 1e-9)

    def sink_fraction(self) -> np.ndarray:
        """How far each sampled particle reaches past the chamber's inner walls, in radii (S, P)."""
        a = self.sim.aosat
        p = self.records["particles_body_m"].astype(float)
        r = a.particle_radii_m[None, :, None]
        past = np.maximum(p + r - a.chamber.max_body_m, a.chamber.min_body_m - (p - r))
        return past.max(axis=2) / a.particle_radii_m


def spin_cycle_holds(run: Flown, spin_rate_rpm: float, t_despin_s: float = T_DESPIN_S) -> None:
    """Reqs. 5-6 with the bed loose: within 2 % within a minute, held to the de-spin command."""
    s, rec = run.summary, run.records
    assert run.result.error is None
    assert run.fail_safes() == []
    assert s["spin_settle_time_s"] is not None and s["spin_settle_time_s"] <= REQ6_S
    # Held: every 10 Hz sample from the settle time to the de-spin command inside the band,
    # which must span at least the 30 s the coning check watches after its grace.
    held = run.held()
    t_held = rec["t_s"][held]
    assert t_held[0] <= T_SPIN_S + REQ6_S and t_held[-1] >= t_despin_s - 0.1 - 1e-9
    target = spin_rate_rpm * math.pi / 30.0  # as aosat_mj.metrics computes it, to the bit
    wx = rec["omega_bo_body_rad_s"][held, 0]
    assert np.max(np.abs(wx - target)) <= SPIN_BAND * target
    # The spin law's time constant J_xx / K1 = 0.034 / 7e-3 = 4.9 s puts the 2 % band
    # 4.9 s ln(50) = 19 s after the command, whatever the target (measured 20.3-20.7 s):
    # the wheel (7e-3 N m s x 3 rpm = 2.2 mN m) never saturates at 4 mN m.
    assert 15.0 < s["spin_settle_time_s"] < 25.0
