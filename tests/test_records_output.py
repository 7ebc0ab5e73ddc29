"""What the records files keep: a row per output period, every mode and eclipse change exact.

``aosat_mj.records.thinned`` against hand-built records: the rows it keeps,
the particle samples it keeps and renumbers, and the identity at period 0.
"""

import numpy as np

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
