#!/usr/bin/env python3
"""The paper's step spin command against the regolith-safe ramp, with the bed loose; prints JSON.

    python scripts/spin_profiles.py                 # 1 and 4 rpm, step and ramp (about a minute)
    python scripts/spin_profiles.py --quick         # a smoke run of a few seconds

Each case flies the shipped ``spin-loose`` scenario (release of the stowed block
at 10 s in nominal mode, spin commanded at 60 s, de-spin at 200 s, 300 s) with
``spin.profile`` and ``despin.profile`` set to the case's profile. The 4 rpm
cases carry 0.1 kg of regolith: with the Table 2 0.25 kg the wheel cannot hold
4 rpm and the fail-safe ends the spin (the ``payload-envelope`` sweep).

What "bed disturbance" means here, per case, over the spin-up (the spin mode
before the rate has settled within 2 %):

- ``spinup_tangential_to_centrifugal``: the peak tangential acceleration at the
  bed's centre, |omega_dot x rho|, over the centrifugal acceleration of the
  held spin: how hard the spin-up shoves the grains sideways, against the
  milligravity that is the experiment (the ramp caps it at
  ``spin.tangential_to_centrifugal``, 0.5 by default);
- ``spinup_peak_grain_speed_mm_s``: the fastest grain relative to the bus;
- ``spinup_energy_dissipated_bed_j``: what the bed dissipated;
- ``bed_com_shift_mm``: how far the bed's centre of mass moved in the bus from
  the spin command to the end of the spin-up.

And over the held spin: ``peak_coning_deg`` (omega_BI from body x) and
``peak_wobble_deg`` (body x about its mean inertial direction), plus the
settle times of Table 1 requirement 6.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from aosat_mj.config import MODES
from aosat_mj.loading import load_scenario
from aosat_mj.simulator import Simulator

CASES = ((1.0, 0.25), (4.0, 0.1))  # (spin rate [rpm], regolith mass [kg])
PROFILES = ("step", "ramp")


def run_case(rate_rpm: float, mass_kg: float, profile: str, count: int, duration_s: float | None) -> dict:
    overrides = [f"spin.spin_rate_rpm={rate_rpm}", f"regolith.mass_kg={mass_kg}", f"regolith.count={count}",
                 f'spin.profile="{profile}"', f'despin.profile="{profile}"']
    result = Simulator(load_scenario("spin-loose", overrides, duration_s=duration_s)).run()
    rec, s = result.records, result.summary
    t, mode = rec["t_s"], rec["mode"]
    spin = np.flatnonzero(mode == MODES.index("spin"))
    out = {"rate_rpm": rate_rpm, "mass_kg": mass_kg, "profile": profile, "particles": count,
           "error": result.error, "final_mode": s["final_mode"]}
    for key in ("spin_settle_time_s", "spin_rate_rpm", "despin_settle_time_s", "spinup_tangential_to_centrifugal",
                "spinup_energy_dissipated_bed_j", "peak_coning_deg", "peak_wobble_deg", "bed_gravity_m_s2",
                "bed_gravity_direction_error_max_deg", "min_wheel_margin_rpm"):
        out[key] = s.get(key)
    out["fail_safes"] = [tr["reason"] for tr in s["mode_transitions"] if tr["reason"].startswith("fail-safe")]
    if len(spin):
        start = spin[0]
        settle = s["spin_settle_time_s"]
        stop = int(np.searchsorted(t, t[start] + settle)) if settle is not None else spin[-1]
        rows = np.flatnonzero((rec["particles_record_index"] >= start) & (rec["particles_record_index"] <= stop))
        speed = rec["particles_speed_rel_m_s"][rows]
        out["spinup_peak_grain_speed_mm_s"] = float(np.nanmax(speed) * 1e3) if speed.size else None
        com = rec["regolith_com_body_m"]
        out["bed_com_shift_mm"] = float(np.linalg.norm(com[stop] - com[start]) * 1e3)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=100, help="particles (100)")
    parser.add_argument("--workers", type=int, default=2, help="processes (2)")
    parser.add_argument("--quick", action="store_true", help="20 particles, 1 rpm only, 130 s")
    args = parser.parse_args(argv)
    if args.count < 1 or args.workers < 1:
        print(f"spin_profiles: --count = {args.count}, --workers = {args.workers} are not allowed: "
              "expected integers >= 1", file=sys.stderr)
        return 2
    cases = [(r, m, p) for r, m in CASES for p in PROFILES]
    count, duration = args.count, None
    if args.quick:
        cases, count, duration = [c for c in cases if c[0] == 1.0], 20, 130.0
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        rows = list(pool.map(run_case, *zip(*cases), [count] * len(cases), [duration] * len(cases)))
    print(json.dumps({"scenario": "spin-loose", "cases": rows}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
