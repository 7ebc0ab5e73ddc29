"""Requirement metrics of a run, computed from its records (paper Table 1: ``aosat_mj.table1``).

Each metric is a pure function of the record arrays, so that it can be
recomputed from a ``records.parquet`` without rerunning anything. Times are
"for good": the first instant after which the condition holds to the end of
the phase, or None if it never settles.
"""

from __future__ import annotations

import numpy as np

from aosat_mj.constants import RAD_S_PER_RPM
from aosat_mj.table1 import CONE_HALF_ANGLE_DEG, KNOWLEDGE_PHASES, RATE_LIMIT_RAD_S, SPIN_TOLERANCE, met
from controllers import elementwise
from controllers.base import AD_COARSE, AD_FINE



def first_time_for_good(t_s: np.ndarray, ok: np.ndarray) -> float | None:
    """First time after which ``ok`` holds to the end; None if it does not hold at the end."""
    if len(ok) == 0 or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return float(t_s[0] if len(bad) == 0 else t_s[min(bad[-1] + 1, len(t_s) - 1)])


def pointing_error_deg(q_bo_wxyz: np.ndarray) -> np.ndarray:
    """Angle between body z and its nominal target, the orbit frame's o3 (nadir) [deg], (n,).

    Body z in O is the third column of R_BO; its o3 component is
    R_BO[2, 2] = 1 - 2 (x^2 + y^2).
    """
    q = np.asarray(q_bo_wxyz)
    cos = 1.0 - 2.0 * (q[..., 1] ** 2 + q[..., 2] ** 2)
    return np.rad2deg(elementwise.arccos(np.clip(cos, -1.0, 1.0)))


def mode_intervals(mode: np.ndarray, index: int) -> list[tuple[int, int]]:
    """[start, stop) record index ranges where ``mode == index``."""
    inside = np.concatenate([[False], mode == index, [False]])
    edges = np.flatnonzero(np.diff(inside.astype(np.int8)))
    return list(zip(edges[::2], edges[1::2]))


def requirement_metrics(records: dict, modes: tuple[str, ...], orbit_period_s: float,
                        spin_rate_rpm: float) -> dict:
    """The summary metrics of Table 1, requirements 3-6, from a run's records.

    Parameters
    ----------
    records
        Record arrays (t_s, omega_bo_body_rad_s, q_bo_wxyz, mode, wheel_speed_rpm).
    modes
        Mode names, indexed as ``records["mode"]``.
    orbit_period_s
        Orbital period [s], to express times in orbits.
    spin_rate_rpm
        The spin target [rpm].
    """
    t = records["t_s"]
    rate = np.linalg.norm(records["omega_bo_body_rad_s"], axis=1)
    mode = records["mode"]
    out: dict = {}

    # Req. 3: below 0.01 rad/s for good within the de-tumble phase, timed from its start.
    # The mode manager leaves de-tumble only after the rate has stayed low for its hold;
    # what the next mode's law does to the rate is not the de-tumble's.
    detumble = mode_intervals(mode, modes.index("detumble"))
    if detumble:
        start, stop = detumble[0]
        stop = min(stop + 1, len(t))  # the first record of the next mode closes the phase
        settled = first_time_for_good(t[start:stop], rate[start:stop] < RATE_LIMIT_RAD_S)
        out["detumble_time_orbits"] = None if settled is None else (settled - t[start]) / orbit_period_s
    else:
        out["detumble_time_orbits"] = None

    # Req. 4: body z within 5 deg of its target (nadir), in nominal mode.
    err = pointing_error_deg(records["q_bo_wxyz"])
    out["pointing_error_deg"] = float(err[-1]) if len(err) else None
    nominal = mode_intervals(mode, modes.index("nominal"))
    if nominal:
        start, stop = nominal[-1]
        inside = first_time_for_good(t[start:stop], err[start:stop] < CONE_HALF_ANGLE_DEG)
        out["time_in_cone_5deg_orbits"] = None if inside is None else (inside - t[start]) / orbit_period_s
    else:
        out["time_in_cone_5deg_orbits"] = None

    # Req. 5-6: spin to the target within 2 % within a minute, and hold it.
    target = spin_rate_rpm * RAD_S_PER_RPM
    spin = mode_intervals(mode, modes.index("spin"))
    out["spin_settle_time_s"] = out["spin_rate_rpm"] = None
    if spin:
        start, stop = spin[0]
        wx = records["omega_bo_body_rad_s"][start:stop, 0]
        settled = first_time_for_good(t[start:stop], np.abs(wx - target) <= SPIN_TOLERANCE * target)
        if settled is not None:
            out["spin_settle_time_s"] = settled - t[start]
            hold = t[start:stop] >= settled
            out["spin_rate_rpm"] = float(np.mean(wx[hold]) * 30.0 / np.pi)

    # De-spin: below 0.01 rad/s for good within the de-spin phase, timed from its command
    # (the mode manager hands over to nominal only after a hold at rest).
    despin = mode_intervals(mode, modes.index("despin"))
    out["despin_settle_time_s"] = None
    if despin:
        start, stop = despin[0]
        stop = min(stop + 1, len(t))
        settled = first_time_for_good(t[start:stop], rate[start:stop] < RATE_LIMIT_RAD_S)
        out["despin_settle_time_s"] = None if settled is None else settled - t[start]

    out["max_wheel_speed_rpm"] = float(np.max(np.abs(records["wheel_speed_rpm"]))) if len(t) else None
    return out



def _max_or_none(values: np.ndarray) -> float | None:
    finite = values[np.isfinite(values)]
    return float(np.max(finite)) if len(finite) else None


def spin_quality_metrics(records: dict, modes: tuple[str, ...], spin_settle_time_s: float | None) -> dict:
    """How good a centrifuge the spin made, from the regolith ledger.

    The held spin runs from ``spin_settle_time_s`` after the spin command to the
    end of the spin mode (from the end of the 60 s settle allowance of
    requirement 6 when it never settled); the spin-up is the spin mode before it.

    - ``peak_coning_deg``, ``peak_wobble_deg``: largest angle of omega_BI from
      body x, and of body x about its mean inertial direction, in the held spin;
      ``peak_coning_bo_deg``: of omega_BO, which the coning fail-safe watches;
    - ``peak_major_axis_tilt_deg``: largest tilt of the major principal axis
      from body x over the run (the bed's shifting inertia);
    - ``min_wheel_margin_rpm``: least wheel speed margin over the run;
    - ``bed_gravity_m_s2`` and ``bed_gravity_variation``: mean centrifugal
      acceleration at the bed's centre in the held spin, and its standard
      deviation over that mean; ``bed_gravity_direction_error_max_deg``: its
      largest angle from the pull of a perfect spin about body x;
    - ``spinup_tangential_to_centrifugal``: peak tangential acceleration at the
      bed during the spin-up over the held centrifugal one (how hard the
      spin-up shoves the bed sideways, against its working gravity);
    - ``energy_dissipated_bed_j``: what the bed dissipated by the end of the run,
      and ``spinup_energy_dissipated_bed_j`` during the spin-up;
    - ``jxx_spin_max_kgm2``: the largest system J_xx of the spin mode (what the
      wheel must hold, times the rate, after a spin from rest);
    - ``bed_radius_m``: the mean distance of the bed's centre from body x through
      the system centre of mass in the held spin (the centrifuge's arm).

    Every value is None where the run has no such phase.
    """
    out = dict.fromkeys(("peak_coning_deg", "peak_coning_bo_deg", "peak_wobble_deg", "bed_gravity_m_s2",
                         "bed_gravity_variation",
                         "bed_gravity_direction_error_max_deg", "spinup_tangential_to_centrifugal",
                         "spinup_energy_dissipated_bed_j", "jxx_spin_max_kgm2", "bed_radius_m"))
    t = records["t_s"]
    if len(t) == 0:
        return {**out, "peak_major_axis_tilt_deg": None, "min_wheel_margin_rpm": None,
                "energy_dissipated_bed_j": None}
    out["peak_major_axis_tilt_deg"] = _max_or_none(records["major_axis_tilt_deg"])
    out["min_wheel_margin_rpm"] = float(np.min(records["wheel_speed_margin_rpm"]))
    out["energy_dissipated_bed_j"] = float(records["energy_dissipated_bed_j"][-1])
    spin = mode_intervals(records["mode"], modes.index("spin"))
    if not spin:
        return out
    start, stop = spin[0]
    out["jxx_spin_max_kgm2"] = float(np.max(records["inertia_body_kgm2"][start:stop, 0, 0]))
    t_held = t[start] + (spin_settle_time_s if spin_settle_time_s is not None else 60.0)
    held = np.zeros(len(t), dtype=bool)
    held[start:stop] = t[start:stop] >= t_held - 1e-9
    spinup = np.zeros(len(t), dtype=bool)
    spinup[start:stop] = ~held[start:stop]
    if held.any():
        out["peak_coning_deg"] = _max_or_none(records["coning_deg"][held])
        out["peak_coning_bo_deg"] = _max_or_none(records["coning_bo_deg"][held])
        out["peak_wobble_deg"] = _max_or_none(records["wobble_deg"][held])
        rho = records["regolith_com_body_m"][held] - records["com_body_m"][held]
        out["bed_radius_m"] = float(np.mean(np.hypot(rho[:, 1], rho[:, 2])))
        g = records["bed_centrifugal_accel_m_s2"][held]
        out["bed_gravity_m_s2"] = float(np.mean(g))
        out["bed_gravity_variation"] = float(np.std(g) / np.mean(g)) if np.mean(g) > 0 else None
        out["bed_gravity_direction_error_max_deg"] = _max_or_none(
            records["bed_gravity_direction_error_deg"][held])
        if spinup.any() and out["bed_gravity_m_s2"] > 0:
            out["spinup_tangential_to_centrifugal"] = float(
                np.max(records["bed_tangential_accel_m_s2"][spinup]) / out["bed_gravity_m_s2"])
    if spinup.any():
        e = records["energy_dissipated_bed_j"]
        last = np.flatnonzero(spinup)[-1]
        out["spinup_energy_dissipated_bed_j"] = float(e[min(last + 1, len(e) - 1)] - e[start])
    return out


def _rms_p99(values: np.ndarray) -> tuple[float | None, float | None]:
    if len(values) == 0:
        return None, None
    return float(np.sqrt(np.mean(values * values))), float(np.percentile(values, 99.0))


def _star_availability(records: dict, phase_masks: dict, star_period_s: float | None) -> dict:
    """Per phase, the share of records without a current star solution; the longest gap [s]."""
    out = {f"star_unavailable_fraction_{phase}": None for phase in phase_masks}
    out["star_gap_max_s"] = None
    if star_period_s is None:
        return out
    gap_s = records["star_gap_s"]
    lost = gap_s > 1.5 * star_period_s
    for phase, sel in phase_masks.items():
        out[f"star_unavailable_fraction_{phase}"] = float(lost[sel].mean()) if sel.any() else None
    assessed = np.logical_or.reduce(list(phase_masks.values()))
    out["star_gap_max_s"] = float(gap_s[assessed].max()) if assessed.any() else None
    return out


def knowledge_metrics(records: dict, modes: tuple[str, ...], star_period_s: float | None = None) -> dict:
    """Requirements 1 and 2: how well the flight software knows its rates and attitude.

    The errors are the estimate's against the truth (``rate_error_body_rad_s``,
    ``attitude_error_rad``), over the records of the nominal and spin modes
    that have an estimate (status coarse or fine): together
    (``rate_error_p99_rad_s``, ``attitude_error_p99_rad``, and their RMS), and
    per phase and lighting: ``{rate,attitude}_error_{rms,p99}_{phase}_{sun,eclipse}``
    with phase "nominal" or "spin". Values in rad/s and rad; None where the run
    has no such records. ``estimate_unavailable_fraction`` is the fraction of
    the nominal and spin records without one (not yet initialised, or
    diverged). ``rate_knowledge_met`` and ``attitude_knowledge_met`` compare
    the 99th percentiles with 1e-3 rad/s and 1e-3 rad, and need an estimate
    throughout.

    With star-tracker heads fitted (``star_period_s``, the shortest update
    period among them [s]), ``star_unavailable_fraction_{phase}`` is the fraction
    of the phase's records more than one period and a half after the last
    solution of any head, and ``star_gap_max_s`` the longest such gap in the
    two phases [s]; None without heads.
    """
    rate = np.linalg.norm(records["rate_error_body_rad_s"], axis=1)
    att = records["attitude_error_rad"]
    mode, eclipse = records["mode"], records["eclipse"].astype(bool)
    status = records["ad_status"]
    estimated = (status == AD_COARSE) | (status == AD_FINE)
    out: dict = {}
    in_phases = np.isin(mode, [modes.index(name) for name in KNOWLEDGE_PHASES])
    phase_masks = {name: (mode == modes.index(name)) & estimated for name in KNOWLEDGE_PHASES}
    for phase, in_phase in phase_masks.items():
        for light, lit in (("sun", ~eclipse), ("eclipse", eclipse)):
            sel = in_phase & lit
            for name, values in (("rate", rate), ("attitude", att)):
                out[f"{name}_error_rms_{phase}_{light}"], out[f"{name}_error_p99_{phase}_{light}"] = \
                    _rms_p99(values[sel])
    assessed = np.logical_or.reduce(list(phase_masks.values()))
    out["rate_error_rms_rad_s"], out["rate_error_p99_rad_s"] = _rms_p99(rate[assessed])
    out["attitude_error_rms_rad"], out["attitude_error_p99_rad"] = _rms_p99(att[assessed])
    n_phase = int(in_phases.sum())
    unavailable = float(np.sum(in_phases & ~estimated) / n_phase) if n_phase else None
    out["estimate_unavailable_fraction"] = unavailable
    out.update(_star_availability(records, phase_masks, star_period_s))
    out["rate_knowledge_met"] = met("R1", out)
    out["attitude_knowledge_met"] = met("R2", out)
    return out
