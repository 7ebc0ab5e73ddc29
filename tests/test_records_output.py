"""What the records files keep: a row per output period, every mode and eclipse change exact.

``aosat_mj.records.thinned`` against hand-built records: the rows it keeps,
the particle samples it keeps and renumbers, and the identity at period 0.
"""

import json

import numpy as np
import pytest

from aosat_mj.records import output_rows, thinned


def records(n=51):
    t = 0.1 * np.arange(n)  # [s] the 10 Hz control grid, 0 to 5 s
    mode = np.where(t < 2.35, 0, 1)  # a change at row 24 (t = 2.4 s)
    eclipse = (t > 3.95) & (t < 4.45)  # in at row 40, out at row 45
    return {"t_s": t, "mode": mode, "eclipse": eclipse, "omega_bi_body_rad_s": np.c_[t, 2 * t, 3 * t],
            "particles_record_index": np.array([0, 5, 10, 33, 50]),
            "particles_body_m": np.arange(5 * 2 * 3, dtype=np.float32).reshape(5, 2, 3)}


def test_one_row_a_second_and_every_change_exact():
    r = records()
    rows = output_rows(r["t_s"], 1.0, (r["mode"], r["eclipse"]))
    # 0, 1, ..., 5 s; the mode change (rows 23, 24) and the eclipse's (39, 40 and 44, 45).
    np.testing.assert_array_equal(rows, [0, 10, 20, 23, 24, 30, 39, 40, 44, 45, 50])
    np.testing.assert_array_equal(output_rows(r["t_s"], 0.0), np.arange(51))
    np.testing.assert_array_equal(output_rows(r["t_s"], 2.5), [0, 25, 50])


def test_thinned_keeps_the_particle_rows_and_renumbers_them():
    r = records()
    out = thinned(r, 1.0)
    kept = np.array([0, 5, 10, 20, 23, 24, 30, 33, 39, 40, 44, 45, 50])
    np.testing.assert_array_equal(out["t_s"], r["t_s"][kept])
    np.testing.assert_array_equal(out["omega_bi_body_rad_s"], r["omega_bi_body_rad_s"][kept])
    # Each particle sample still points at its own time.
    np.testing.assert_array_equal(out["t_s"][out["particles_record_index"]], r["t_s"][r["particles_record_index"]])
    assert out["particles_body_m"] is r["particles_body_m"]
    assert thinned(r, 0.0) is r


# --------------------------------------------------------------------------
# Outputs that explain themselves
# --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def detumble_out(tmp_path_factory):
    from aosat_mj.loading import load_scenario
    from aosat_mj.apps.run import fly

    out = tmp_path_factory.mktemp("explained")
    # B-dot asks for what it asks (the momentum law clips its own request into the box).
    fly(load_scenario("detumble", ["controller.detumble_law=bdot_gyro"], duration_s=60.0), out_dir=out,
        full_rate=True)
    return out


def test_every_parquet_column_has_its_unit_and_meaning(detumble_out):
    import pyarrow.parquet as pq

    from aosat_mj.records import FIELDS

    schema = pq.read_schema(detumble_out / "records.parquet")
    for field in schema:
        meta = field.metadata or {}
        record = meta[b"record"].decode()
        assert meta[b"unit"] and meta[b"description"].decode() == FIELDS[record].doc, field.name
    assert schema.field("omega_bi_body_rad_s_x").metadata[b"unit"] == b"rad/s"
    assert schema.field("inertia_body_kgm2_xy").metadata[b"unit"] == b"kg m^2"
    assert schema.field("q_bi_wxyz_w").metadata[b"unit"] == b"1"


def test_the_enumerated_columns_read_as_names_and_round_trip(detumble_out):
    import pyarrow.parquet as pq

    from aosat_mj.config import MODES
    from aosat_mj.outputs.recording import read_parquet
    from controllers.base import AD_STATUS_NAMES

    table = pq.read_table(detumble_out / "records.parquet")
    assert set(table.column("mode").to_pylist()) == {"detumble"}
    assert set(table.column("ad_status").to_pylist()) <= set(AD_STATUS_NAMES)
    assert json.loads(table.schema.field("mode").metadata[b"values"]) == list(MODES)
    columns = read_parquet(detumble_out / "records.parquet")
    assert columns["mode"].dtype == np.int16 and set(columns["mode"].tolist()) == {MODES.index("detumble")}
    assert columns["ad_status"].dtype == np.int8


def test_the_summary_says_what_flew_and_why_values_are_missing(detumble_out):
    summary = json.loads((detumble_out / "summary.json").read_text())
    assert summary["flight_software"] == {
        "controller": "acs", "estimator": "mekf",
        "laws": {"detumble": "bdot_gyro", "nominal": "wheel_pitch", "spin": "wheel_rate", "despin": "wheel_rate",
                 "safe": "off", "off": "off"}}
    nulls = {k for k, v in summary.items() if v is None}
    assert nulls and set(summary["null_because"]) == nulls
    assert summary["null_because"]["spin_settle_time_s"] == "no spin mode was flown"
    assert summary["null_because"]["error"] == "the run ended without an error"


def test_the_law_dipole_and_the_applied_one(detumble_out):
    """From 35 rpm B-dot asks for more than the coils give: the applied dipole is the
    request scaled into the 0.2 A m^2 box (direction kept), and equal to it where it fits."""
    from aosat_mj.outputs.recording import read_parquet

    r = read_parquet(detumble_out / "records.parquet")
    law = np.stack([r[f"dipole_law_body_am2_{c}"] for c in "xyz"], axis=1)
    applied = np.stack([r[f"dipole_cmd_body_am2_{c}"] for c in "xyz"], axis=1)
    assert np.max(np.abs(applied)) <= 0.2 + 1e-15
    over = np.max(np.abs(law), axis=1) > 0.2
    assert over.any()
    fits = ~over & (np.max(np.abs(law), axis=1) > 0)
    np.testing.assert_array_equal(applied[fits], law[fits])
    scale = np.max(np.abs(law[over]), axis=1) / 0.2
    np.testing.assert_allclose(applied[over] * scale[:, None], law[over], rtol=1e-12, atol=0)
