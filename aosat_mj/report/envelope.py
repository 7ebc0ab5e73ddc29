"""The payload envelope: which (regolith mass, spin rate, friction) points are safe, and the mass bound.

A batch whose grid axes are ``regolith.mass_kg``, ``spin.spin_rate_rpm`` and
``regolith.friction`` (the shipped ``payload-envelope`` sweep) is an envelope:
each run is one point. Everything here is a pure function of the runs'
results rows (``aosat_mj.batch.results``), that is of their flattened
summaries; nothing reads the records.

For each point:

- ``req5_ok`` (the paper's Table 1 requirement 5): the spin settled within
  ``SPIN_TOLERANCE`` of its target for good (``spin_settle_time_s`` is not
  null) and was held until the commanded de-spin, i.e. the first transition out
  of spin is the commanded one (a fail-safe that ends the spin early fails it);
- ``req6_ok`` (requirement 6): the spin settled and the de-spin brought
  |omega_BO| below ``RATE_LIMIT_RAD_S``, each within ``SETTLE_LIMIT_S`` of its
  command;
- ``fail_safes``: the mode manager's automatic transitions into despin or safe
  (spin -> despin on the wheel margin, coning, divergence or timer; despin ->
  safe; any -> safe on a sensor fault); its normal despin -> nominal hand-over
  is not one;
- the summary's centrifuge quality over the held spin: peak coning of omega_BO
  (``peak_coning_bo_deg``, what the coning fail-safe watches), the bed's mean
  centrifugal acceleration and its variation, the wheel margin;
- where the summary carries them, the wheel demand: ``jxx_spin_max_kgm2``
  (the largest system J_xx of the spin phase) times the target against
  ``wheel_momentum_trip_nms`` (the wheel's momentum at the fail-safe's trip).
  A spin from rest leaves the total momentum about zero, so the wheel holds
  the bus's J_xx omega: above 1 the fail-safe must fire.

A point is **safe** when its run finished ("ok"), requirements 5 and 6 hold and
no fail-safe fired. The bound at each rate and friction is the largest tested
mass m such that every tested mass up to m is safe; the first unsafe mass and
what made it unsafe come with it, and a safe mass above an unsafe one is
flagged (``non_monotonic``) rather than taken as the bound.
"""

from __future__ import annotations

import json
import math

from aosat_mj.constants import RAD_S_PER_RPM as _RPM, STANDARD_GRAVITY_M_S2 as G0_M_S2
from aosat_mj.table1 import RATE_LIMIT_RAD_S, SETTLE_LIMIT_S, SPIN_TOLERANCE
from aosat_mj.batch.results import fail_safe_transitions
from aosat_mj.report.folder import Batch

MASS, RATE, FRICTION = "grid.regolith.mass_kg", "grid.spin.spin_rate_rpm", "grid.regolith.friction"
# Point field <- summary value (results column "out.NAME").
_FROM_SUMMARY = {
    "spin_settle_time_s": "spin_settle_time_s", "despin_settle_time_s": "despin_settle_time_s",
    "spin_rate_achieved_rpm": "spin_rate_rpm", "peak_coning_bo_deg": "peak_coning_bo_deg",
    "peak_coning_deg": "peak_coning_deg", "peak_wobble_deg": "peak_wobble_deg",
    "min_wheel_margin_rpm": "min_wheel_margin_rpm", "max_wheel_speed_rpm": "max_wheel_speed_rpm",
    "bed_gravity_m_s2": "bed_gravity_m_s2", "bed_gravity_variation": "bed_gravity_variation",
    "bed_gravity_direction_error_max_deg": "bed_gravity_direction_error_max_deg",
    "energy_dissipated_bed_j": "energy_dissipated_bed_j", "final_mode": "final_mode",
    "angular_momentum_drift_rel": "angular_momentum_drift_rel", "simulated_s": "duration_s",
    "jxx_spin_max_kgm2": "jxx_spin_max_kgm2", "wheel_momentum_trip_nms": "wheel_momentum_trip_nms",
}


def is_envelope(batch: Batch) -> bool:
    """True when the batch's grid axes make it a payload envelope (module docstring)."""
    return all(batch.has(c) for c in (MASS, RATE, FRICTION))


def _finite(x) -> float | None:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        return None
    return float(x)


def spin_held_to_despin(transitions: list[dict]) -> bool:
    """True when the first transition out of spin is the commanded de-spin."""
    out_of_spin = [tr for tr in transitions if tr.get("from") == "spin"]
    return bool(out_of_spin) and out_of_spin[0].get("to") == "despin" \
        and out_of_spin[0].get("reason") == "commanded"


def point_from_row(row: dict) -> dict:
    """One envelope point from a results row (``{column: value}``), verdicts included."""
    p = {"index": row.get("index"), "mass_kg": float(row[MASS]), "spin_rate_rpm": float(row[RATE]),
         "friction": float(row[FRICTION]), "status": row.get("status"), "error": row.get("error"),
         "command": row.get("command"), "wall_s": _finite(row.get("wall_s"))}
    for field, name in _FROM_SUMMARY.items():
        value = row.get(f"out.{name}")
        p[field] = value if isinstance(value, str) else _finite(value)
    transitions = json.loads(row.get("out.mode_transitions_json") or "[]")
    p["fail_safes"] = fail_safe_transitions(transitions)
    p["spin_held_to_despin"] = spin_held_to_despin(transitions)
    p["particle_escaped"] = bool(p["error"] and "left the payload chamber" in p["error"])
    settle, despin = p["spin_settle_time_s"], p["despin_settle_time_s"]
    p["req5_ok"] = settle is not None and p["spin_held_to_despin"]
    p["req6_ok"] = (settle is not None and settle <= SETTLE_LIMIT_S
                    and despin is not None and despin <= SETTLE_LIMIT_S)
    g = p["bed_gravity_m_s2"]
    p["bed_gravity_milli_g"] = None if g is None else 1e3 * g / G0_M_S2
    jxx, trip = p["jxx_spin_max_kgm2"], p["wheel_momentum_trip_nms"]
    ratio = jxx * p["spin_rate_rpm"] * _RPM / trip if jxx is not None and trip else None
    p["wheel_momentum_ratio"] = ratio
    p["safe"] = is_safe(p)
    return p


def points(batch: Batch) -> list[dict]:
    """Every run of an envelope batch as a point, sorted by friction, mass and rate."""
    rows = [{name: values[i] for name, values in batch.columns.items()} for i in range(batch.n_rows)]
    return sorted((point_from_row(r) for r in rows), key=lambda p: (p["friction"], p["mass_kg"],
                                                                      p["spin_rate_rpm"]))


def is_safe(point: dict) -> bool:
    """The run finished, requirements 5 and 6 hold and no fail-safe fired."""
    return bool(point.get("status") == "ok" and point.get("req5_ok") and point.get("req6_ok")
                and not point.get("fail_safes") and not point.get("error"))


def limiting_factor(point: dict) -> str:
    """Why a point is not safe, in a few words ("" when it is safe)."""
    if point.get("particle_escaped"):
        return f"particle escaped: {point.get('error')}"
    if point.get("status") != "ok" or point.get("error"):
        return f"{point.get('status')}: {point.get('error')}"
    fail_safes = point.get("fail_safes") or []
    if fail_safes:
        first = fail_safes[0]
        return (f"{first.get('from')}->{first.get('to')} at {first.get('t_s', math.nan):.1f} s, "
                f"{first.get('reason')}")
    tolerance = f"{100 * SPIN_TOLERANCE:g} %"
    if not point.get("req5_ok"):
        achieved = point.get("spin_rate_achieved_rpm")
        return (f"req 5: spin never held within {tolerance} of the target" if achieved is None
                else f"req 5: spin not held within {tolerance} (mean {achieved:.3f} rpm)")
    if not point.get("req6_ok"):
        spin, despin = point.get("spin_settle_time_s"), point.get("despin_settle_time_s")
        limit = f"{SETTLE_LIMIT_S:g} s"
        if spin is None or spin > SETTLE_LIMIT_S:
            return f"req 6: spin did not settle within {limit}" + ("" if spin is None else f" ({spin:.1f} s)")
        return f"req 6: de-spin did not settle within {limit}" + ("" if despin is None else f" ({despin:.1f} s)")
    return ""


def key(x: float) -> str:
    """A friction or rate as the bounds' dict key: ``%g``."""
    return f"{float(x):g}"


def largest_safe_mass(points: list[dict]) -> dict:
    """The payload bound per friction and spin rate.

    Returns ``{friction: {rate: entry}}`` (keys formatted with ``%g``), entry with
    ``largest_safe_mass_kg`` (the largest tested mass m such that every tested mass
    up to m is safe; None if the smallest is not), ``first_unsafe_mass_kg`` and its
    ``limited_by`` (None and "" when every tested mass is safe), ``safe_masses_kg``,
    ``tested_masses_kg`` and ``non_monotonic`` (a safe mass above an unsafe one).
    Pure: it looks only at ``mass_kg``, ``spin_rate_rpm``, ``friction`` and ``safe``
    (and the fields ``limiting_factor`` reads).
    """
    groups: dict[tuple[float, float], list[dict]] = {}
    for p in points:
        groups.setdefault((float(p["friction"]), float(p["spin_rate_rpm"])), []).append(p)
    out: dict = {}
    for (friction, rate), group in sorted(groups.items()):
        group = sorted(group, key=lambda p: float(p["mass_kg"]))
        largest, first_unsafe = None, None
        for p in group:
            if not p["safe"]:
                first_unsafe = p
                break
            largest = float(p["mass_kg"])
        safe_masses = [float(p["mass_kg"]) for p in group if p["safe"]]
        out.setdefault(key(friction), {})[key(rate)] = {
            "largest_safe_mass_kg": largest,
            "first_unsafe_mass_kg": None if first_unsafe is None else float(first_unsafe["mass_kg"]),
            "limited_by": "" if first_unsafe is None else limiting_factor(first_unsafe),
            "safe_masses_kg": safe_masses,
            "tested_masses_kg": [float(p["mass_kg"]) for p in group],
            "non_monotonic": first_unsafe is not None and any(m > float(first_unsafe["mass_kg"])
                                                             for m in safe_masses),
        }
    return out


def wheel_limit_mass_kg(points: list[dict]) -> dict:
    """Per friction and rate, the mass at which J_xx omega reaches the wheel's trip momentum.

    Linear interpolation of ``wheel_momentum_ratio`` against mass between the two
    tested masses that straddle 1; None where no tested pair does (then
    ``"below"``: every tested mass is under the trip, ``"above"``: every one is
    over). Empty when no point has a ratio (the summaries do not carry J_xx).
    """
    groups: dict[tuple[float, float], list[tuple[float, float]]] = {}
    for p in points:
        if p.get("wheel_momentum_ratio") is not None:
            groups.setdefault((float(p["friction"]), float(p["spin_rate_rpm"])), []).append(
                (float(p["mass_kg"]), float(p["wheel_momentum_ratio"])))
    out: dict = {}
    for (friction, rate), pairs in sorted(groups.items()):
        pairs.sort()
        entry: float | str | None = "below" if all(r < 1 for _, r in pairs) else (
            "above" if all(r >= 1 for _, r in pairs) else None)
        for (m0, r0), (m1, r1) in zip(pairs, pairs[1:]):
            if r0 < 1 <= r1:
                entry = m0 + (1 - r0) * (m1 - m0) / (r1 - r0)
                break
        out.setdefault(key(friction), {})[key(rate)] = entry
    return out


def _timeline(meta: dict) -> dict:
    """Release, spin and de-spin command times and the end [s], and the bed's particle count."""
    sweep = meta.get("sweep") if isinstance(meta.get("sweep"), dict) else {}
    base = sweep.get("base_scenario") if isinstance(sweep.get("base_scenario"), dict) else {}
    events = [e for e in base.get("events") or [] if isinstance(e, dict)]
    first = {}
    for e in sorted(events, key=lambda e: _finite(e.get("t_s")) or 0.0):
        first.setdefault(e.get("value") if e.get("action") == "mode" else e.get("action"), e.get("t_s"))
    duration = sweep.get("duration_s") or (base.get("scenario") or {}).get("duration_s")
    count = (sweep.get("set") or {}).get("regolith.count", (base.get("regolith") or {}).get("count"))
    return {"release_s": first.get("release"), "spin_s": first.get("spin"), "despin_s": first.get("despin"),
            "duration_s": duration, "count": count}


def envelope_document(batch: Batch) -> dict:
    """The envelope of an envelope batch (module docstring): its points, bounds and findings."""
    pts = points(batch)
    trips = [p["wheel_momentum_trip_nms"] for p in pts if p["wheel_momentum_trip_nms"] is not None]
    doc = {
        "timeline": _timeline(batch.meta),
        "quick": bool((batch.meta.get("sweep") or {}).get("quick")),
        "masses_kg": sorted({p["mass_kg"] for p in pts}),
        "rates_rpm": sorted({p["spin_rate_rpm"] for p in pts}),
        "frictions": sorted({p["friction"] for p in pts}),
        "criteria": {
            "req5": f"omega_BO,x within {100 * SPIN_TOLERANCE:g} % of the target for good from the settle "
                    "to the commanded de-spin",
            "req6": f"spin settled and de-spin below {RATE_LIMIT_RAD_S:g} rad/s, each within "
                    f"{SETTLE_LIMIT_S:g} s of its command",
            "safe": "the run finished, req5 and req6, no fail-safe transition",
            "bound": "largest tested mass with every smaller tested mass safe",
        },
        "wheel_momentum_trip_nms": trips[0] if trips else None,
        "points": pts,
        "bounds": largest_safe_mass(pts),
        "wheel_limit_mass_kg": wheel_limit_mass_kg(pts),
    }
    doc["findings"] = findings(doc)
    return doc


def findings(doc: dict) -> list[str]:
    """A few sentences that answer the paper's question from the bounds (Markdown lines)."""
    bounds = doc["bounds"]
    rates = sorted({r for f in bounds for r in bounds[f]}, key=float)
    lines = []
    for rate in rates:
        entries = [bounds[f][rate] for f in bounds if rate in bounds[f]]
        masses = [e["largest_safe_mass_kg"] for e in entries]
        worst = None if any(m is None for m in masses) else min(masses)
        limits = sorted({e["limited_by"].split(",")[-1].strip() for e in entries if e["limited_by"]})
        tested = max(max(e["tested_masses_kg"]) for e in entries)
        if worst is None:
            text = f"no tested mass is safe at every friction ({'; '.join(limits)})"
        elif all(e["first_unsafe_mass_kg"] is None for e in entries):
            text = f"every tested mass up to {tested:g} kg is safe at every friction tested"
        else:
            text = f"at most {worst:g} kg (safe at every friction tested); limited by: {'; '.join(limits)}"
        wheel = [v for f in doc["wheel_limit_mass_kg"]
                 for v in [doc["wheel_limit_mass_kg"][f].get(rate)] if isinstance(v, float)]
        if wheel:
            text += f"; the wheel's trip momentum is reached at about {min(wheel):.2f} kg"
        if any(e["non_monotonic"] for e in entries):
            text += " (non-monotonic: a larger mass was safe again; see the points)"
        lines.append(f"- {rate} rpm: {text}.")
    flown = [p for p in doc["points"] if p.get("jxx_spin_max_kgm2") is not None]
    h_trip = doc.get("wheel_momentum_trip_nms")
    if flown and h_trip:
        light = min(flown, key=lambda p: (p["mass_kg"], p["jxx_spin_max_kgm2"]))
        heavy = max(flown, key=lambda p: (p["mass_kg"], p["jxx_spin_max_kgm2"]))
        lines += ["", "The wheel's limit: a spin from rest leaves the total angular momentum near zero, so the "
                  f"wheel holds J_xx omega; the spin fail-safe trips at {h_trip:.4g} N m s. With the bed loose, "
                  f"J_xx (largest of the spin phase) grows from {light['jxx_spin_max_kgm2']:.4f} kg m^2 at "
                  f"{light['mass_kg']:g} kg to {heavy['jxx_spin_max_kgm2']:.4f} kg m^2 at {heavy['mass_kg']:g} kg, "
                  f"so the highest spin the wheel can hold falls from "
                  f"{h_trip / light['jxx_spin_max_kgm2'] / _RPM:.2f} to "
                  f"{h_trip / heavy['jxx_spin_max_kgm2'] / _RPM:.2f} rpm."]
    return lines
