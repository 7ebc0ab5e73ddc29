"""``aosat-mj gravity RUN_DIR``: the apparent gravity over the chamber of a flown run, as a page.

From the records a run wrote (``aosat-mj run SCENARIO --format npz --full-rate --out
RUN_DIR``: the npz keeps the grains, the full rate the rates of change), per phase of the
spin (spin-up, steady spin, de-spin):

- at the reference point (the bed's centre): the gravity [milli-g], and the Euler
  term's share of it;
- over the chamber: the range of |g|, the share of its volume that is asteroid-like
  within 10 % of the steady spin's field at the bed's centre (``science.chamber_map``)
  and the floor angle there;
- on the grains: the gravity they feel and the Coriolis term's share of it.

Writes ``gravity.md``, ``gravity.json`` and, with matplotlib (the ``[plot]`` extra),
``gravity_slices.png`` (magnitude, deviation and floor angle on the chamber's mid-plane
through the reference, one row per phase) and ``gravity_time.png``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from aosat_mj.constants import RAD_S_PER_RPM, STANDARD_GRAVITY_M_S2 as G0_M_S2
from aosat_mj.batch.results import read_json_object
from aosat_mj.errors import ConfigError
from aosat_mj.outputs import recording
from aosat_mj.physics.model import chamber_from_spec, load_spec
from aosat_mj.science.chamber_map import TOLERANCE, GravityMap, grid_counts, gravity_map
from aosat_mj.science.gravity import ApparentGravity, from_records
from controllers.mode_manager import MODES

ROWS_PER_PHASE = 120  # records each phase is mapped at, evenly spread
SPUN_UP = 0.98  # the spin-up ends when the rate about x first reaches this share of the target
MAX_GRID_POINTS = 200_000


# What the map reads of a run's records.
NEEDED = ("t_s", "mode", "omega_bi_body_rad_s", "com_body_m", "q_bi_wxyz", "r_eci_m", "regolith_com_body_m")


def load_records(run_dir: Path) -> dict[str, np.ndarray]:
    """A run folder's records: ``records.npz`` (with the grains), else ``records.parquet`` regrouped.

    ConfigError (one line) for a folder without them, a file that cannot be read, or
    records that lack what the map needs (``NEEDED``).
    """
    npz, parquet = run_dir / "records.npz", run_dir / "records.parquet"
    if not npz.exists() and not parquet.exists():
        raise ConfigError(f"RUN_DIR = {str(run_dir)!r} is not allowed: expected a folder with records.npz or "
                          "records.parquet (aosat-mj run SCENARIO --format npz --full-rate --out RUN_DIR)")
    path = npz if npz.exists() else parquet
    try:
        if path is npz:
            with np.load(npz, allow_pickle=False) as f:
                records = {k: f[k] for k in f.files}
        else:
            records = recording.unflatten_records(recording.read_parquet(parquet))
    except Exception as exc:  # a damaged file: zip, pickle and Arrow errors differ in kind
        raise ConfigError(f"{str(path)!r} cannot be read: {type(exc).__name__}: {exc}".splitlines()[0]) from None
    missing = [k for k in NEEDED if k not in records]
    if missing:
        raise ConfigError(f"{str(path)!r} is not allowed: it lacks the record {missing[0]!r}; expected the "
                          "records of aosat-mj run")
    return records


def phase_rows(records, spin_rate_rpm: float) -> dict[str, np.ndarray]:
    """Record indices of the spin-up, the steady spin and the de-spin (empty where a phase is absent)."""
    mode = np.asarray(records["mode"])
    spin = np.flatnonzero(mode == MODES.index("spin"))
    rate = np.abs(np.asarray(records["omega_bi_body_rad_s"])[:, 0])
    reached = spin[rate[spin] >= SPUN_UP * spin_rate_rpm * RAD_S_PER_RPM]
    first = reached[0] if len(reached) else (spin[-1] + 1 if len(spin) else 0)
    return {"spin-up": spin[spin < first], "steady spin": spin[spin >= first],
            "de-spin": np.flatnonzero(mode == MODES.index("despin"))}


def _spread(rows: np.ndarray, n: int) -> np.ndarray:
    return rows if len(rows) <= n else rows[np.unique(np.linspace(0, len(rows) - 1, n).round().astype(int))]


def _stats(gmap: GravityMap, grains) -> dict:
    ref = np.linalg.norm(gmap.reference_m_s2, axis=1)
    like = gmap.asteroid_like(TOLERANCE)
    angle = np.where(like, gmap.floor_angle_deg, np.nan)
    out = {"records": len(gmap.t_s), "t_s": [float(gmap.t_s[0]), float(gmap.t_s[-1])],
           "reference_milli_g": [float(np.min(ref)) / G0_M_S2 * 1e3, float(np.max(ref)) / G0_M_S2 * 1e3],
           "chamber_milli_g": [float(np.min(gmap.magnitude_m_s2)) / G0_M_S2 * 1e3,
                               float(np.max(gmap.magnitude_m_s2)) / G0_M_S2 * 1e3],
           "usable_fraction": [float(np.min(gmap.usable_fraction(TOLERANCE))),
                               float(np.max(gmap.usable_fraction(TOLERANCE)))],
           "usable_floor_angle_max_deg": float(np.nanmax(angle)) if like.any() else None}
    if grains is not None:
        total = np.linalg.norm(grains.total, axis=-1)
        with np.errstate(invalid="ignore", divide="ignore"):
            coriolis = np.linalg.norm(grains.coriolis, axis=-1) / total
            euler = np.linalg.norm(grains.euler, axis=-1) / total
        out["grains_milli_g_median"] = float(np.nanmedian(total)) / G0_M_S2 * 1e3
        out["grains_coriolis_share_p99"] = float(np.nanpercentile(coriolis, 99))
        out["grains_euler_share_p99"] = float(np.nanpercentile(euler, 99))
    return out


def gravity_page(run_dir, out=None, spacing_m: float = 0.01, quiet: bool = False) -> dict:
    """Write the page (module docstring) for ``run_dir`` into ``out`` (default: ``run_dir``); its numbers."""
    run_dir = Path(run_dir)
    if not (isinstance(spacing_m, float) and math.isfinite(spacing_m) and spacing_m > 0.0):
        raise ConfigError(f"--spacing-mm = {spacing_m * 1e3!r} is not allowed: expected a grid spacing > 0 mm")
    records = load_records(run_dir)
    scenario = read_json_object(run_dir / "scenario.json", "a run's scenario")
    chamber = chamber_from_spec(load_spec())
    cells = float(np.prod(grid_counts(chamber, spacing_m).astype(float)))
    smallest = (float(np.prod(chamber.max_body_m - chamber.min_body_m)) / MAX_GRID_POINTS) ** (1.0 / 3.0)
    if cells > MAX_GRID_POINTS:
        raise ConfigError(f"--spacing-mm = {spacing_m * 1e3:g} is not allowed: it makes {cells:.3g} grid points; "
                          f"expected at most {MAX_GRID_POINTS} (a spacing of {smallest * 1e3:.2g} mm or more)")
    out_dir = recording.check_output_dir(run_dir if out is None else out)
    target = scenario.get("spin", {}).get("spin_rate_rpm") if isinstance(scenario.get("spin"), dict) else None
    if not (isinstance(target, (int, float)) and not isinstance(target, bool) and target > 0):
        raise ConfigError(f"{str(run_dir / 'scenario.json')!r} is not allowed: spin.spin_rate_rpm = {target!r}; "
                          "expected a run's scenario with a spin rate > 0 rpm")
    phases = phase_rows(records, float(target))
    grains_rows, grains_field = records.get("particles_record_index"), None
    if grains_rows is not None and "particles_vel_rel_body_m_s" in records:
        grains_field = from_records(records)[1]
    head = scenario.get("scenario", {}) if isinstance(scenario.get("scenario"), dict) else {}
    result = {"run": f"{head.get('name', run_dir.name)}, seed {head.get('seed', '?')}", "spacing_m": spacing_m,
              "tolerance": TOLERANCE, "phases": {}}
    maps, target, where = {}, None, None
    steady = _spread(phases["steady spin"], ROWS_PER_PHASE)
    if len(steady):  # the design field: the steady spin's at the bed's centre
        where = np.mean(np.asarray(records["regolith_com_body_m"], dtype=float)[steady], axis=0)
        target = np.median(from_records(records, where[None, :], steady)[1].total[:, 0, :], axis=0)
    for name, rows in phases.items():
        if not len(rows):
            continue
        gmap = gravity_map(records, chamber, spacing_m=spacing_m, rows=_spread(rows, ROWS_PER_PHASE),
                           reference_body_m=where, target_m_s2=target)
        grains = None if grains_field is None else _select(grains_field, np.isin(grains_rows, rows))
        maps[name] = gmap
        result["phases"][name] = _stats(gmap, grains)
    if not maps:
        raise ConfigError(f"RUN_DIR = {str(run_dir)!r} is not allowed: its records hold no spin or de-spin")
    result["floor"] = next(iter(maps.values())).floor
    recording.write_json(out_dir / "gravity.json", result)
    recording.write_text(out_dir / "gravity.md", _markdown(result))
    _figures(maps, out_dir)
    if not quiet:
        print(f"wrote {out_dir / 'gravity.md'}")
    return result


def _select(field: ApparentGravity, keep: np.ndarray) -> ApparentGravity:
    return ApparentGravity(**{k: v[keep] for k, v in field.terms().items()})


def _markdown(result: dict) -> str:
    lines = [f"# Apparent gravity in the chamber: {result['run']}", "",
             f"Grid {result['spacing_m'] * 1e3:g} mm; asteroid-like within {result['tolerance']:.0%} of the steady "
             f"spin's field at the bed's centre; floor: the {result['floor']} wall. Ranges are over each "
             "phase's records; the floor angle is the largest within the asteroid-like region; the grains' "
             "columns are medians and 99th percentiles over the grains and records.", "",
             "| phase | records | bed centre [milli-g] | chamber [milli-g] | usable share | floor angle there "
             "[deg] | grains [milli-g] | Coriolis p99 | Euler p99 |", "|---|---|---|---|---|---|---|---|---|"]

    def rng(v, f):
        return f"{v[0]:{f}} - {v[1]:{f}}"

    for name, p in result["phases"].items():
        angle = "-" if p["usable_floor_angle_max_deg"] is None else f"{p['usable_floor_angle_max_deg']:.1f}"
        grains = [f"{p[k]:.3g}" if k in p else "-" for k in ("grains_milli_g_median", "grains_coriolis_share_p99",
                                                             "grains_euler_share_p99")]
        lines.append(f"| {name} | {p['records']} | {rng(p['reference_milli_g'], '.3f')} | "
                     f"{rng(p['chamber_milli_g'], '.3f')} | {rng(p['usable_fraction'], '.2f')} | {angle} | "
                     + " | ".join(grains) + " |")
    return "\n".join(lines) + "\n"


def _figures(maps: dict[str, GravityMap], out_dir: Path) -> None:
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:  # the [plot] extra: the page's numbers do not need it
        return
    from aosat_mj.apps.gravity_figures import slices_figure, time_figure

    for name, draw in (("gravity_slices.png", slices_figure), ("gravity_time.png", time_figure)):
        fig = draw(maps, plt)
        recording.atomic_write(out_dir / name, lambda tmp, fig=fig: fig.savefig(tmp, dpi=110, format="png"))
        plt.close(fig)
