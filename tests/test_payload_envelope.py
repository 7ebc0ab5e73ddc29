"""The payload envelope: the shipped sweep, its analysis on hand-made run summaries with known
answers, and a two-point ``--quick`` envelope flown through ``aosat-mj batch`` and ``report``."""

from __future__ import annotations

import json
import math
import sys

import pytest

from aosat_mj.batch import flatten_summary, load_sweep, write_results
from aosat_mj.batch.results import fail_safe_transitions
from aosat_mj.apps.cli import main
from aosat_mj.report import envelope, load_batch, report_command

RPM = math.pi / 30  # [rad/s per rpm]
COMMANDED = [{"t_s": 20.0, "from": "nominal", "to": "spin", "reason": "commanded"},
             {"t_s": 170.0, "from": "spin", "to": "despin", "reason": "commanded"},
             {"t_s": 225.0, "from": "despin", "to": "nominal",
              "reason": "rate 0.00987 rad/s below 0.01 rad/s for 30 s"}]
WHEEL_TRIP = {"t_s": 40.0, "from": "spin", "to": "despin",
              "reason": "fail-safe: wheel speed 5701 rpm above 95 % of 6000 rpm"}
SENSOR_FAULT = {"t_s": 200.0, "from": "nominal", "to": "safe", "reason": "sensor fault: gyro reading not finite"}
AXES = ("regolith.friction", "regolith.mass_kg", "spin.spin_rate_rpm")


def run_doc(index, mass, rate, friction=0.2, status="ok", error=None, **summary):
    """A run document as the batch writes it, from a hand-made summary that is safe unless changed."""
    raw = {"spin_settle_time_s": 20.0, "spin_rate_rpm": rate, "despin_settle_time_s": 25.0,
           "mode_transitions": COMMANDED, "error": error, "bed_gravity_m_s2": 1.7e-3,
           "bed_gravity_variation": 0.01, "peak_coning_bo_deg": 1.5, "min_wheel_margin_rpm": 4700.0}
    raw.update(summary)
    grid = dict(zip(AXES, (friction, mass, rate)))
    return {"index": index, "seed": 100 + index, "grid": grid, "inputs": {}, "status": status,
            "error": error, "wall_s": 1.0, "command": f"aosat-mj run point.toml --seed {100 + index}",
            "summary": {} if status == "failed" else flatten_summary(raw)}


def write_envelope(directory, docs):
    """A batch folder of these run documents, as ``aosat-mj batch payload-envelope`` leaves one."""
    directory.mkdir(parents=True)
    base = {"scenario": {"duration_s": 270.0}, "initial": {"mode": "nominal"}, "regolith": {"count": 100},
            "events": [{"t_s": 5.0, "action": "release"}, {"t_s": 20.0, "action": "mode", "value": "spin"},
                       {"t_s": 170.0, "action": "mode", "value": "despin"}]}
    meta = {"sweep": {"name": "payload-envelope", "quick": False, "duration_s": None, "set": {},
                      "base_scenario": base},
            "sweep_sha256": "cd" * 32, "n_runs": len(docs), "master_seed": 2029,
            "scenario": "point.toml", "created_utc": "2025-01-01T00:00:00Z", "aosat_mj_version": "0.1.0"}
    (directory / "batch.json").write_text(json.dumps(meta))
    write_results(directory, docs)
    return directory


def one_point(tmp_path, **kwargs) -> dict:
    (p,) = envelope.points(load_batch(write_envelope(tmp_path / "one", [run_doc(0, 0.25, 1.0, **kwargs)])))
    return p


def test_a_safe_point_needs_every_criterion(tmp_path):
    cases = {  # what the summary says -> safe?, and the words of the reason
        "nominal": ({}, True, ""),
        "never settles": ({"spin_settle_time_s": None, "spin_rate_rpm": None}, False, "req 5: spin never held within 2 %"),
        "wheel trip": ({"mode_transitions": [COMMANDED[0], WHEEL_TRIP]}, False, "fail-safe: wheel speed"),
        "sensor fault": ({"mode_transitions": [*COMMANDED, SENSOR_FAULT]}, False, "sensor fault"),
        "slow de-spin": ({"despin_settle_time_s": 75.0}, False, "req 6: de-spin did not settle within 60 s"),
        "slow spin": ({"spin_settle_time_s": 61.0}, False, "req 6: spin did not settle within 60 s (61.0 s)"),
        "diverged": ({"status": "diverged", "error": "the simulation went unstable by t = 3 s"}, False,
                     "diverged: the simulation went unstable"),
        "escaped": ({"status": "diverged", "error": "particle 3 left the payload chamber at t = 30 s"}, False,
                    "particle escaped"),
        "failed": ({"status": "failed", "error": "ValueError: boom"}, False, "failed: ValueError"),
    }
    for case, (fields, safe, reason) in cases.items():
        p = one_point(tmp_path / case.replace(" ", "_"), **fields)
        assert p["safe"] is safe, case
        why = envelope.limiting_factor(p)
        assert (reason in why) if reason else why == "", (case, why)
    # The wheel trip ends the spin before its commanded de-spin: requirement 5 fails with it.
    trip = one_point(tmp_path / "trip", mode_transitions=[COMMANDED[0], WHEEL_TRIP])
    assert not trip["spin_held_to_despin"] and not trip["req5_ok"] and trip["req6_ok"]
    # The bed's 1.7e-3 m/s^2 is 0.17335 milli-g of 9.80665 m/s^2.
    assert one_point(tmp_path / "g")["bed_gravity_milli_g"] == pytest.approx(0.173352, rel=1e-5)


def test_fail_safes_are_automatic_transitions_into_despin_or_safe():
    transitions = [COMMANDED[0], WHEEL_TRIP, COMMANDED[2], SENSOR_FAULT]
    assert fail_safe_transitions(transitions) == [WHEEL_TRIP, SENSOR_FAULT]
    assert fail_safe_transitions(COMMANDED) == []


def test_largest_safe_mass_is_the_contiguous_bound(tmp_path):
    docs = [
        # 1 rpm: safe, safe, wheel trip, safe again (non-monotonic: the bound stays 0.1)
        run_doc(0, 0.05, 1.0), run_doc(1, 0.1, 1.0),
        run_doc(2, 0.25, 1.0, mode_transitions=[COMMANDED[0], WHEEL_TRIP]), run_doc(3, 0.5, 1.0),
        # 2 rpm: every mass safe
        run_doc(4, 0.05, 2.0), run_doc(5, 0.25, 2.0), run_doc(6, 0.5, 2.0),
        # 4 rpm: the smallest mass already unsafe
        run_doc(7, 0.05, 4.0, despin_settle_time_s=75.0), run_doc(8, 0.25, 4.0),
        # another friction is its own group
        run_doc(9, 0.05, 1.0, friction=0.8, status="failed", error="ValueError: boom"),
    ]
    doc = envelope.envelope_document(load_batch(write_envelope(tmp_path / "b", docs)))
    bounds = doc["bounds"]
    assert set(bounds) == {"0.2", "0.8"} and set(bounds["0.2"]) == {"1", "2", "4"}
    one = bounds["0.2"]["1"]
    assert one["largest_safe_mass_kg"] == 0.1 and one["first_unsafe_mass_kg"] == 0.25
    assert "wheel speed" in one["limited_by"]
    assert one["non_monotonic"] and one["safe_masses_kg"] == [0.05, 0.1, 0.5]
    two = bounds["0.2"]["2"]
    assert two["largest_safe_mass_kg"] == 0.5 and two["first_unsafe_mass_kg"] is None
    assert two["limited_by"] == "" and not two["non_monotonic"] and two["tested_masses_kg"] == [0.05, 0.25, 0.5]
    four = bounds["0.2"]["4"]
    assert four["largest_safe_mass_kg"] is None and four["first_unsafe_mass_kg"] == 0.05
    assert four["limited_by"].startswith("req 6: de-spin") and four["non_monotonic"]
    assert bounds["0.8"]["1"]["limited_by"] == "failed: ValueError: boom"
    assert doc["findings"][0].startswith("- 1 rpm: no tested mass is safe at every friction")
    assert doc["findings"][1] == "- 2 rpm: every tested mass up to 0.5 kg is safe at every friction tested."
    assert doc["timeline"] == {"release_s": 5.0, "spin_s": 20.0, "despin_s": 170.0, "duration_s": 270.0,
                               "count": 100}


def test_wheel_limit_mass_interpolates_the_crossing(tmp_path):
    # J_xx chosen so that J_xx omega / h_trip is 0.8, 1.2 and 1.5 at 3 rpm (0.3142 rad/s), with
    # h_trip = 0.01425 N m s: the crossing of 1 is at 0.25 + (0.2 / 0.4) x 0.25 = 0.375 kg.
    h_trip = 0.01425

    def at(index, mass, rate, ratio):
        return run_doc(index, mass, rate, jxx_spin_max_kgm2=ratio * h_trip / (rate * RPM),
                       wheel_momentum_trip_nms=h_trip)

    docs = [at(0, 0.25, 3.0, 0.8), at(1, 0.5, 3.0, 1.2), at(2, 1.0, 3.0, 1.5),
            at(3, 0.25, 1.0, 0.25), at(4, 1.0, 1.0, 0.33), at(5, 0.05, 4.0, 1.01)]
    doc = envelope.envelope_document(load_batch(write_envelope(tmp_path / "b", docs)))
    limits = doc["wheel_limit_mass_kg"]["0.2"]
    assert limits["3"] == pytest.approx(0.375, rel=1e-12)  # rounding of J_xx only
    assert limits["1"] == "below" and limits["4"] == "above"
    assert [p["wheel_momentum_ratio"] for p in doc["points"] if p["spin_rate_rpm"] == 3.0] == \
        pytest.approx([0.8, 1.2, 1.5], rel=1e-12)


def test_the_report_of_an_envelope_batch(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    docs = [run_doc(0, 0.05, 1.0), run_doc(1, 0.25, 1.0, mode_transitions=[COMMANDED[0], WHEEL_TRIP])]
    directory = write_envelope(tmp_path / "b", docs)
    assert report_command(str(directory)) == 0
    md = capsys.readouterr().out
    report = json.loads((directory / "report.json").read_text())
    assert report["envelope"]["bounds"]["0.2"]["1"]["largest_safe_mass_kg"] == 0.05
    assert "## Payload envelope" in md
    (bound_row,) = [line for line in md.splitlines() if "(unsafe at 0.25: spin->despin at 40.0 s" in line]
    cells = [c.strip() for c in bound_row.split("|")[1:-1]]
    assert cells[0] == "1" and cells[1].startswith("0.05 (unsafe at 0.25")  # 1 rpm, friction 0.2
    every_point = md.split("### Every point")[1].split("## Figures")[0]
    assert sum(line.startswith("| 0.2 ") for line in every_point.splitlines()) == 2  # a row per point
    # Without all three axes a batch is no envelope.
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "batch.json").write_text((directory / "batch.json").read_text())
    write_results(tmp_path / "c", [{**d, "grid": {"spin.spin_rate_rpm": 1.0}} for d in docs])
    assert not envelope.is_envelope(load_batch(tmp_path / "c"))


def test_the_shipped_sweep_is_the_mass_rate_friction_grid():
    full = load_sweep("payload-envelope")  # builds and checks all 48 scenarios, the bed's packing included
    grid = full.resolved["grid"]
    assert grid == {"regolith.friction": [0.2, 0.8], "regolith.mass_kg": [0.05, 0.1, 0.25, 0.5, 0.75, 1.0],
                    "spin.spin_rate_rpm": [1.0, 2.0, 3.0, 4.0]}
    assert len(full.runs) == 48 and all(r.scenario.regolith.count == 100 for r in full.runs)
    assert [e.t_s for e in full.runs[0].scenario.events] == [5.0, 20.0, 170.0]
    quick = load_sweep("payload-envelope", quick=True)
    assert len(quick.runs) == 2 and quick.runs[0].scenario.scenario.duration_s == 42.0


def test_a_quick_envelope_flies_and_reports(tmp_path, capsys):
    """Two points of 42 s with 20 particles, a few seconds on 2 cores."""
    out = tmp_path / "env"
    assert main(["batch", "payload-envelope", "--quick", "--out", str(out), "--workers", "2", "--quiet"]) == 0
    assert report_command(str(out), quiet=True) == 0
    doc = json.loads((out / "report.json").read_text())["envelope"]
    slow, fast = doc["points"]
    assert (slow["spin_rate_rpm"], fast["spin_rate_rpm"]) == (1.0, 4.0)
    # 0.25 kg at 4 rpm: J_xx ~ 0.0343 kg m^2 (the bed loose) times 0.419 rad/s is 0.0144 N m s,
    # 1 % more than the wheel's 0.95 x 0.015 N m s at the trip. The wheel cannot hold it: either
    # its fail-safe fires at a margin of 5 % of 6000 rpm (300 rpm; 0.5 rpm for the control step's
    # overshoot), or the spin falls short of 4 rpm with the wheel within a few rpm of that margin.
    assert fast["wheel_momentum_ratio"] > 1.0 and not fast["safe"]
    fired = [f["reason"].startswith("fail-safe: wheel speed") for f in fast["fail_safes"]]
    assert (fired == [True] and fast["min_wheel_margin_rpm"] <= 300.5) or (
        fired == [] and fast["spin_rate_achieved_rpm"] < 3.99 and fast["min_wheel_margin_rpm"] < 310.0)
    # At 1 rpm the wheel holds a quarter of that: no fail-safe, and the spin is safe.
    assert slow["fail_safes"] == [] and slow["safe"]
    # The bed's centre feels omega^2 r: 0.11 rad/s squared at r ~ 14-16 cm is 0.16-0.18 milli-g
    # (docs/physics.md section 9); bounds 0.1-0.25 allow for the bed's spread and settling.
    assert 0.1 < slow["bed_gravity_milli_g"] < 0.25
    assert set(doc["bounds"]) == {"0.8"} and set(doc["bounds"]["0.8"]) == {"1", "4"}
    assert doc["bounds"]["0.8"]["1"]["largest_safe_mass_kg"] == 0.25
    assert doc["bounds"]["0.8"]["4"]["largest_safe_mass_kg"] is None
    if (out / "report_envelope.png").exists():
        assert (out / "report_envelope.png").stat().st_size > 10_000
