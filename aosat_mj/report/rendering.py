"""The report as Markdown (``report.md``, also printed) and its figures (``report_*.png``)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from aosat_mj.outputs import recording
from aosat_mj.report import envelope
from aosat_mj.report.folder import Batch, is_numeric_column
from aosat_mj.report.requirements import N_WORST

# Metrics worth a histogram, beyond those the requirements use, where present.
KEY_METRICS = ("out.pointing_error_deg", "out.max_wheel_speed_rpm", "out.min_wheel_margin_rpm",
               "out.peak_coning_deg", "out.peak_coning_bo_deg", "out.bed_gravity_m_s2",
               "out.energy_dissipated_bed_j")
_VECTOR_INDEX = re.compile(r"\[\d+\]$")


def _num(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return str(value)
    if isinstance(value, int):
        return str(value)
    return f"{value:.4g}"


def _prob(entry: dict) -> str:
    if entry["met"] is None:
        return "not assessed"
    lo, hi = entry["ci95"]
    p = "-" if entry["probability"] is None else f"{entry['probability']:.3f}"
    return f"{p} [{lo:.3f}, {hi:.3f}]"


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    """A Markdown pipe table, padded so that it also reads as plain text."""
    cells = [[_cell(c) for c in header]] + [[_cell(c) for c in row] for row in rows]
    widths = [max(len(r[j]) for r in cells) for j in range(len(header))]
    line = lambda r: "| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |"  # noqa: E731
    return [line(cells[0]), "|" + "|".join("-" * (w + 2) for w in widths) + "|"] + [line(r) for r in cells[1:]]


def render_markdown(report: dict) -> str:
    """The report as Markdown; printed as is to stdout (its tables are padded to read as text)."""
    lines = []
    for section in (_md_header, _md_requirements, _md_metrics, _md_grid, _md_worst, _md_failed):
        lines += section(report)
    if "envelope" in report:
        lines += envelope_markdown(report["envelope"])
    lines += ["## Figures", ""]
    figures = report.get("figures", [])
    if figures:
        lines += [f"![{Path(f).stem}]({f})" for f in figures]
    else:
        lines.append(report.get("figures_note", "(none)"))
    return "\n".join(lines).rstrip() + "\n"


def _md_header(report: dict) -> list[str]:
    b = report["batch"]
    counts = ", ".join(f"{v} {k}" for k, v in report["status_counts"].items()) or "none"
    lines = [f"# Batch report: {report['directory']}", ""]
    lines.append(f"Scenario {b['scenario']!s}, {report['n_rows']} runs ({counts}), master seed "
                 f"{b['master_seed']!s}, sweep sha256 {str(b['sweep_sha256'])[:12]}, "
                 f"aosat-mj {b['aosat_mj_version']!s}, created {b['created_utc']!s}.")
    lines.append(f"Read from {report['source']}.")
    if "incomplete" in report:
        lines.append(f"Incomplete batch: {report['incomplete']}.")
    return lines


def _md_requirements(report: dict) -> list[str]:
    lines = ["", "## Requirements (paper Table 1)", "",
             f"Probability of meeting each requirement over all {report['n_rows']} runs "
             "(a failed or diverged run meets none), with its 95 % Wilson score interval.", ""]
    rows = [[r["id"], r["title"], r["rule"], _num(r["met"]), str(r["n"]), _prob(r)]
            for r in report["requirements"]]
    lines += _table(["id", "requirement", "rule", "met", "runs", "P [95 % CI]"], rows)
    notes = [f"- {r['id']}: {r['note']}." for r in report["requirements"] if r["note"]]
    if notes:
        lines += [""] + notes
    return lines


def _md_metrics(report: dict) -> list[str]:
    lines = ["", f"## Metrics ({report['n_ok']} ok runs)", "",
             f"Percentiles: {report['percentile_method']}. \"never\": null (e.g. never de-tumbled), "
             "left out of the statistics.", ""]
    keys = ("count", "never", "min", "p5", "p50", "p95", "max", "mean")
    rows = [[name.removeprefix("out.")] + [_num(s[k]) for k in keys] for name, s in report["metrics"].items()]
    return lines + (_table(["metric", *keys], rows) if rows else ["(no numeric out.* columns)"])


def _md_grid(report: dict) -> list[str]:
    if not report["by_grid_point"]:
        return []
    ids = [r["id"] for r in report["requirements"]]
    axes = report["grid_axes"]
    lines = ["", "## By grid point", ""]
    rows = [[_num(g["grid"][a]) for a in axes] + [str(g["n"])]
            + [_prob(g["requirements"][i]) for i in ids] for g in report["by_grid_point"]]
    lines += _table([a.removeprefix("grid.") for a in axes] + ["runs"] + ids, rows)
    columns = report.get("grid_median_columns") or []
    if columns:
        lines += ["", "Medians over each point's ok runs (null values left out):", ""]
        rows = [[_num(g["grid"][a]) for a in axes] + [_num(g["medians"][c]) for c in columns]
                for g in report["by_grid_point"]]
        lines += _table([a.removeprefix("grid.") for a in axes] + [c.removeprefix("out.") for c in columns], rows)
    return lines


def _md_worst(report: dict) -> list[str]:
    lines = ["", "## Worst cases", ""]
    if not report["worst_cases"]:
        lines.append("(no assessed requirement has a metric to rank)")
    for rid, lists in report["worst_cases"].items():
        for w in lists:
            lines += [f"{rid}, {w['column']}: worst {N_WORST} ok runs by {w['ranked_by']} "
                      "(null first)", ""]
            rows = [[str(r["index"]), _num(r["seed"]), _num(r["value"]), "yes" if r["meets"] else "no",
                     f"`{r['command']}`" if r["command"] else "-"] for r in w["runs"]]
            lines += (_table(["index", "seed", "value", f"meets {rid}", "reproduce"], rows) if rows
                      else ["(no ok runs)"]) + [""]
    return lines


def _md_failed(report: dict) -> list[str]:
    if not report["n_failed"]:
        return []
    shown = len(report["failed_runs"])
    more = f", the first {shown} shown" if shown < report["n_failed"] else ""
    lines = [f"## Failed runs ({report['n_failed']}{more})", ""]
    rows = [[str(r["index"]), _num(r["seed"]), str(r["status"]), str(r["error"] or "-"),
             f"`{r['command']}`" if r["command"] else "-"] for r in report["failed_runs"]]
    return lines + _table(["index", "seed", "status", "error", "reproduce"], rows) + [""]


def _fmt(x, spec: str) -> str:
    return "-" if x is None else format(x, spec)


def _yes(ok: bool) -> str:
    return "yes" if ok else "no"


def _bound_cell(e: dict | None) -> str:
    if e is None:
        return "-"
    cell = "none" if e["largest_safe_mass_kg"] is None else f"{e['largest_safe_mass_kg']:g}"
    if e["first_unsafe_mass_kg"] is None:
        cell += f" (all up to {max(e['tested_masses_kg']):g} safe)"
    else:
        cell += f" (unsafe at {e['first_unsafe_mass_kg']:g}: {e['limited_by']})"
    if e["non_monotonic"]:
        cell += " [non-monotonic: a larger mass was safe]"
    return cell


def _wheel_cell(doc: dict, rate: str) -> str:
    wheel = doc["wheel_limit_mass_kg"]
    cells = []
    for f in wheel:
        v = wheel[f].get(rate)
        cells.append(f"mu {f}: " + ("-" if v is None else f"< {min(doc['masses_kg']):g}" if v == "above"
                                    else f"> {max(doc['masses_kg']):g}" if v == "below" else f"{v:.2f}"))
    return "; ".join(cells)


def envelope_markdown(doc: dict) -> list[str]:
    """The payload envelope's section of the report: the bound per rate and friction, then every point."""
    bounds, tl = doc["bounds"], doc["timeline"]
    c = doc["criteria"]
    lines = ["## Payload envelope", ""]
    if doc["quick"]:
        lines += ["A --quick smoke run: its hold is too short for the verdicts to bound anything.", ""]
    lines += [f"{tl['count']!s} particles released at {_fmt(tl['release_s'], 'g')} s in nominal mode, spin "
              f"commanded at {_fmt(tl['spin_s'], 'g')} s, de-spin at {_fmt(tl['despin_s'], 'g')} s, end at "
              f"{_fmt(tl['duration_s'], 'g')} s. Safe: {c['safe']}; req 5: {c['req5']}; req 6: {c['req6']}. "
              f"The bound is the {c['bound']}.", "", "### Largest safe payload mass [kg]", ""]
    rates = sorted({r for f in bounds for r in bounds[f]}, key=float)
    header = ["spin rate [rpm]"] + [f"friction {f}" for f in bounds]
    rows = [[rate] + [_bound_cell(bounds[f].get(rate)) for f in bounds] for rate in rates]
    if doc["wheel_limit_mass_kg"]:
        header.append("wheel trip reached at [kg]")
        rows = [row + [_wheel_cell(doc, rate)] for row, rate in zip(rows, rates)]
    lines += _table(header, rows) + [""] + doc["findings"] + ["", "### Every point", ""]
    header = ["friction", "mass [kg]", "rpm", "status", "req 5", "req 6", "spin settle [s]", "de-spin [s]",
              "peak coning BO [deg]", "min wheel margin [rpm]", "wheel demand / trip", "bed g [milli-g]",
              "g std/mean", "fail-safe or reason", "safe", "index"]
    rows = [[f"{p['friction']:g}", f"{p['mass_kg']:g}", f"{p['spin_rate_rpm']:g}", str(p["status"]),
             _yes(p["req5_ok"]), _yes(p["req6_ok"]), _fmt(p["spin_settle_time_s"], ".1f"),
             _fmt(p["despin_settle_time_s"], ".1f"), _fmt(p["peak_coning_bo_deg"], ".2f"),
             _fmt(p["min_wheel_margin_rpm"], ".0f"), _fmt(p["wheel_momentum_ratio"], ".3f"),
             _fmt(p["bed_gravity_milli_g"], ".3f"), _fmt(p["bed_gravity_variation"], ".3f"),
             "" if p["safe"] else envelope.limiting_factor(p), _yes(p["safe"]), str(p["index"])] for p in doc["points"]]
    lines += _table(header, rows)
    lines += ["", "Peak coning: angle of omega_BO from body +x over the held spin. Bed g: mean centrifugal "
              "acceleration at the bed's centre of mass over the held spin; std/mean: its variation. Wheel "
              "demand: J_xx (largest of the spin phase) x target over the wheel's momentum at the fail-safe's "
              "trip, where the summaries carry them.", ""]
    return lines


# --------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------


def plot_envelope(doc: dict, path: Path) -> None:
    """Safety map (rate, mass), wheel demand and bed gravity against mass; needs matplotlib."""
    from matplotlib.figure import Figure

    pts = doc["points"]
    frictions, rates = doc["frictions"], doc["rates_rpm"]
    fig = Figure(figsize=(15, 4.5), layout="constrained")
    a, b, c = fig.subplots(1, 3)
    offsets = {f: (i - (len(frictions) - 1) / 2) * 0.12 for i, f in enumerate(frictions)}
    for i, f in enumerate(frictions):
        for safe, marker, color in ((True, "o", "tab:green"), (False, "x", "tab:red")):
            sel = [p for p in pts if p["friction"] == f and p["safe"] == safe]
            a.scatter([p["spin_rate_rpm"] + offsets[f] for p in sel], [p["mass_kg"] for p in sel],
                      marker=marker, color=color, alpha=0.5 + 0.5 * i / max(1, len(frictions) - 1),
                      label=f"friction {f:g}, {'safe' if safe else 'unsafe'}")
        bound = doc["bounds"][envelope.key(f)]
        a.plot([float(r) + offsets[f] for r in bound], [e["largest_safe_mass_kg"] or 0.0 for e in bound.values()],
               "D-", ms=3, lw=1, color="0.3" if i else "0.6", label=f"largest safe mass, friction {f:g} (0: none)")
        for r in rates:
            sel = sorted((p for p in pts if p["friction"] == f and p["spin_rate_rpm"] == r),
                         key=lambda p: p["mass_kg"])
            style = "o-" if i == 0 else "s--"
            for ax, field in ((b, "wheel_momentum_ratio"), (c, "bed_gravity_milli_g")):
                shown = [p for p in sel if p[field] is not None]
                if shown:
                    ax.plot([p["mass_kg"] for p in shown], [p[field] for p in shown], style, ms=4,
                            label=f"{r:g} rpm, mu {f:g}")
    a.set(xlabel="spin target [rpm]", ylabel="regolith mass [kg]",
          title="safe (o) / unsafe (x); line: largest safe mass")
    b.axhline(1.0, color="k", lw=0.8)
    if not any(p["wheel_momentum_ratio"] is not None for p in pts):
        b.text(0.5, 0.5, "no J_xx in the run summaries", ha="center", transform=b.transAxes)
    b.set(xlabel="regolith mass [kg]", ylabel="J_xx omega / wheel momentum at the trip",
          title="wheel demand (above 1: the fail-safe fires)")
    c.set(xlabel="regolith mass [kg]", ylabel="bed centre centrifugal acceleration [milli-g]",
          title="gravity at the bed over the held spin")
    if any(p["bed_gravity_milli_g"] for p in pts):
        c.set_yscale("log")
    for ax in (a, b, c):
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.suptitle("AOSAT-1 payload envelope, regolith loose" + (" (quick smoke run)" if doc["quick"] else ""))
    recording.atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))




def _dispersed_inputs(batch: Batch) -> dict[str, list[str]]:
    """Input keys (vector components grouped) whose numeric values differ between runs.

    A grid axis ``grid.K`` is the input ``in.K``; it counts once when both columns exist.
    """
    keys: dict[str, list[str]] = {}
    for name, values in batch.columns.items():
        if name.startswith("grid.") and batch.has("in." + name.removeprefix("grid.")):
            continue
        if not name.startswith(("in.", "grid.")) or not is_numeric_column(values):
            continue
        finite = batch.numeric(name)
        finite = finite[np.isfinite(finite)]
        if len(np.unique(finite)) > 1:
            key = "in." + _VECTOR_INDEX.sub("", name).split(".", 1)[1]
            keys.setdefault(key, []).append(name)
    return keys


def _safe_name(column: str) -> str:
    return re.sub(r"[^A-Za-z0-9_]+", "_", column.removeprefix("out.").removeprefix("in.")).strip("_")


def write_figures(batch: Batch, report: dict, out: Path) -> list[str]:
    """Histograms of the key metrics, and each against the one dispersed input, if there is one.

    Returns the file names written (relative to ``out``); raises ImportError
    without matplotlib. Uses matplotlib's object API only: no pyplot, no global
    backend change.
    """
    from matplotlib.figure import Figure

    ok = np.array([s == "ok" for s in batch.text("status")], dtype=bool)
    used = [w["column"] for lists in report["worst_cases"].values() for w in lists]
    key_metrics = [c for c in dict.fromkeys(used + list(KEY_METRICS))
                   if c in report["metrics"] and report["metrics"][c]["never"] < report["metrics"][c]["count"]]
    written = []

    def save(fig, name):
        recording.atomic_write(out / name, lambda tmp: fig.savefig(tmp, dpi=100, format="png"))
        written.append(name)

    for c in key_metrics:
        v = batch.numeric(c)[ok]
        s = report["metrics"][c]
        fig = Figure(figsize=(6, 4), layout="constrained")
        ax = fig.subplots()
        ax.hist(v[np.isfinite(v)], bins="auto")
        ax.set_xlabel(c.removeprefix("out."))
        ax.set_ylabel("runs")
        ax.set_title(f"{s['count'] - s['never']} of {s['count']} ok runs ({s['never']} never)")
        save(fig, f"report_hist_{_safe_name(c)}.png")

    dispersed = _dispersed_inputs(batch)
    if len(dispersed) == 1:
        (key, components), = dispersed.items()
        if len(components) == 1:
            x, label = batch.numeric(components[0]), key.removeprefix("in.")
        else:
            x = np.linalg.norm(np.stack([batch.numeric(c) for c in components], axis=1), axis=1)
            label = f"|{key.removeprefix('in.')}|"
        for c in key_metrics:
            y = batch.numeric(c)
            shown = ok & np.isfinite(x) & np.isfinite(y)
            fig = Figure(figsize=(6, 4), layout="constrained")
            ax = fig.subplots()
            ax.plot(x[shown], y[shown], "o", ms=3)
            ax.set_xlabel(label)
            ax.set_ylabel(c.removeprefix("out."))
            ax.set_title(f"{int(shown.sum())} of {int(ok.sum())} ok runs with a value")
            save(fig, f"report_{_safe_name(c)}_vs_{_safe_name(key)}.png")
    if "envelope" in report:
        plot_envelope(report["envelope"], out / "report_envelope.png")
        written.append("report_envelope.png")
    return written
