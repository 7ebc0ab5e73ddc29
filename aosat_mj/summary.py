"""A run's summary: what it flew, how it ended, how well the books balance, and the requirement metrics."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from aosat_mj.config import MODES, Scenario
from aosat_mj.constants import RAD_S_PER_RPM
from aosat_mj.limits import star_tracker_heads
from aosat_mj.metrics import knowledge_metrics, requirement_metrics, spin_quality_metrics
from controllers.smallmat import norm3


@dataclass
class FlightLog:
    """What the loop learnt while flying, beyond the records."""

    wall_time_s: float = 0.0
    impulse_eci_nms: np.ndarray = field(default_factory=lambda: np.zeros(3))  # external torques' impulse
    physics_steps: int = 0
    error: str | None = None
    ended_by: str = "duration"  # "duration", "stop_on_mode", "unstable" or "user_code" (see ``error``)
    final_mode: str = ""
    transitions: list[dict] = field(default_factory=list)
    refused: list[dict] = field(default_factory=list)
    loose: bool = False  # a loose bed was flown at some point
    ledger_check: dict | None = None  # the loose ledger against MuJoCo's subtree quantities
    release: dict | None = None  # t_s, n_particles, bus_rate_change_rad_s
    momentum_drift_max: float = 0.0  # [-] the in-flight momentum books' worst drift
    energy_gain_max: float | None = None  # [-] a loose bed's worst energy created, of its kinetic energy


def momentum_drift_rel(records: dict[str, np.ndarray], impulse_eci_nms: np.ndarray) -> float:
    """|H(end) - H(0) - external impulse| / max |H| [-].

    Relative to the largest momentum in play: |H(0)|, the impulse, or the parts'
    momenta (a wheel spin-up from rest has H = 0 but |h_wheel| = |h_bus| > 0).
    Exact when nothing acts; otherwise the impulse of the held disturbances is
    exact and the coils' is their mean over each hold at the rate of its start
    (exact for a constant rate).
    """
    n = len(records["t_s"])
    h_end = records["h_total_eci_nms"][-1] if n else np.zeros(3)
    h0 = records["h_total_eci_nms"][0] if n else np.zeros(3)
    parts = sum(np.linalg.norm(records[f"h_{p}_eci_nms"], axis=1)
                for p in ("bus", "wheel", "regolith")) if n else np.zeros(1)
    scale = max(norm3(h0), norm3(impulse_eci_nms), float(np.max(parts)), 1e-300)
    return norm3(h_end - h0 - impulse_eci_nms) / scale


def run_summary(scenario: Scenario, records: dict[str, np.ndarray], log: FlightLog,
                orbit_period_s: float, control_period_s: float, rotor_axial_kgm2: float) -> dict:
    """The summary of a flown run (JSON-able), the requirement metrics included.

    ``rotor_axial_kgm2`` is the wheel rotor's axial inertia [kg m^2]: with the
    mode manager's wheel-speed fail-safe threshold it gives the wheel momentum
    at which that fail-safe trips, ``wheel_momentum_trip_nms`` [N m s].
    """
    sc = scenario
    omega = records["omega_bi_body_rad_s"]
    n = len(omega)
    t_end = float(records["t_s"][-1]) if n else 0.0
    wall = log.wall_time_s
    summary = {
        "scenario": sc.scenario.name,
        "seed": sc.scenario.seed,
        "duration_s": t_end,
        "final_rate_rad_s": norm3(omega[-1]) if n else None,
        "final_rate_bo_rad_s": norm3(records["omega_bo_body_rad_s"][-1]) if n else None,
        "final_wheel_speed_rpm": float(records["wheel_speed_rpm"][-1]) if n else None,
        "angular_momentum_drift_rel": momentum_drift_rel(records, log.impulse_eci_nms),
        "momentum_drift_max_rel": log.momentum_drift_max,
        "bed_energy_created_max_rel": log.energy_gain_max,
        "final_mode": log.final_mode,
        "mode_transitions": list(log.transitions),
        "refused_commands": list(log.refused),
        "wall_time_s": wall,
        "real_time_factor": t_end / wall if wall > 0 else None,
        "physics_timestep_s": sc.physics.timestep_s,  # at the reference rate, if adaptive
        "contacts_timestep_s": sc.contacts.timestep_s if log.loose else None,
        "adaptive_step": sc.physics.adaptive_step,
        "control_period_s": control_period_s,
        "integrator": sc.physics.integrator,
        "n_records": int(len(records["t_s"])),
        "wheel_momentum_trip_nms": (sc.mode_manager.wheel_speed_limit_fraction * rotor_axial_kgm2
                                    * sc.flight.wheel_max_speed_rpm * RAD_S_PER_RPM),
        "error": log.error,
        "ended_by": log.ended_by,
    }
    if n:
        periods = [head.update_period_s for head in star_tracker_heads(sc) if head.enabled]
        summary.update(knowledge_metrics(records, MODES, min(periods) if periods else None))
        summary.update(requirement_metrics(records, MODES, orbit_period_s, sc.spin.spin_rate_rpm))
        summary.update(spin_quality_metrics(records, MODES, summary["spin_settle_time_s"]))
    if log.ledger_check is not None:
        summary["ledger_vs_mujoco"] = {"com_max_diff_m": log.ledger_check["com_m"],
                                       "h_max_diff_nms": log.ledger_check["h_nms"]}
    if log.release is not None:
        summary["release"] = dict(log.release)
    summary["physics_steps"] = log.physics_steps
    summary["mean_physics_timestep_s"] = t_end / log.physics_steps if log.physics_steps else None
    summary["flight_software"] = flight_software_flown(sc)
    flown = {MODES[int(k)] for k in np.unique(records["mode"])} if n else set()
    summary["null_because"] = {key: why_null(key, flown, log.loose) for key, value in summary.items()
                               if value is None}
    return summary


def flight_software_flown(scenario: Scenario) -> dict:
    """What flew: the controller's type, its estimator and the law of each mode (a user's law by its factory)."""
    c = scenario.controller
    out = {"controller": c.type, "estimator": scenario.estimator.type}
    if c.type == "acs":
        out["laws"] = {mode: (f"python {getattr(c, f'{mode}_factory')}" if getattr(c, f"{mode}_law") == "python"
                              else getattr(c, f"{mode}_law")) for mode in ("detumble", "nominal", "spin", "despin")}
        out["laws"].update(safe="off", off="off")
    elif c.type == "python":
        out["factory"] = c.factory
    return out


# Why a summary value is None: what a run must fly for the key to be measured.
_NEEDS = (  # (key ends with / is, the mode it needs, why else it is None)
    ("_nominal_sun", "nominal", "no nominal step in sunlight had an estimate"),
    ("_nominal_eclipse", "nominal", "no nominal step in eclipse had an estimate"),
    ("_spin_sun", "spin", "no spin step in sunlight had an estimate"),
    ("_spin_eclipse", "spin", "no spin step in eclipse had an estimate"),
    ("detumble_time_orbits", "detumble", "the rate never stayed below 0.01 rad/s to the end"),
    ("time_in_cone_5deg_orbits", "nominal", "body z never stayed within 5 deg of nadir to the end"),
    ("pointing_error_deg", "nominal", "not measured"),
    ("despin_settle_time_s", "despin", "the de-spin never settled"),
    ("spin_settle_time_s", "spin", "the spin never settled"),
    ("spin_rate_rpm", "spin", "the spin never settled"),
)
_KNOWLEDGE = ("rate_error_", "attitude_error_", "estimate_unavailable", "rate_knowledge", "attitude_knowledge")
_SPIN_QUALITY = ("peak_", "bed_", "spinup_", "jxx_spin_", "min_wheel_margin_rpm", "energy_dissipated_bed_j")


def why_null(key: str, flown: set[str], loose: bool) -> str:
    """Why the summary's ``key`` is None in a run that flew the modes ``flown`` (a loose bed if ``loose``)."""
    if key == "error":
        return "the run ended without an error"
    if key in ("bed_energy_created_max_rel", "contacts_timestep_s") and not loose:
        return "no loose bed was flown"
    for suffix, mode, otherwise in _NEEDS:
        if key.endswith(suffix):
            return otherwise if mode in flown else f"no {mode} mode was flown"
    if key.startswith("star_"):
        return "measured in nominal and spin, with a star-tracker head fitted"
    if key.startswith(_KNOWLEDGE):
        return ("measured in nominal and spin" + ("; no step there had an estimate" if flown & {"nominal", "spin"}
                                                   else ": neither mode was flown"))
    if key.startswith(_SPIN_QUALITY):
        return "measured in the spin" + ("; too short a spin, or no bed loose" if "spin" in flown
                                         else ": no spin mode was flown")
    return "not measured in this run"
