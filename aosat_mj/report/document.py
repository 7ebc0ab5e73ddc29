"""The report document (``report.json``) of a batch, and the command that writes it."""

from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np

from aosat_mj.outputs import recording
from aosat_mj.errors import ConfigError, one_line
from aosat_mj.report import envelope
from aosat_mj.report.folder import Batch, is_numeric_column, load_batch
from aosat_mj.report.rendering import render_markdown, write_figures
from aosat_mj.report.requirements import probability, requirements, worst_cases
from aosat_mj.report.statistics import CONFIDENCE, PERCENTILE_METHOD, metric_stats

EXIT_BAD_INPUT = 2
MAX_FAILED_LISTED = 20
_NOT_METRICS = {"out.error"}  # a run's error text, copied into its summary


def metric_columns(batch: Batch) -> list[str]:
    """The numeric ``out.*`` columns (all-null ones included: "never" in every run)."""
    return [name for name, values in batch.columns.items()
            if name.startswith("out.") and name not in _NOT_METRICS and is_numeric_column(values)]


def build_report(batch: Batch) -> dict:
    """The report as a JSON-able dict (what ``report.json`` holds, less the figures)."""
    status = batch.text("status")
    ok = np.array([s == "ok" for s in status], dtype=bool)
    all_rows = np.ones(batch.n_rows, dtype=bool)
    counts = {s: status.count(s) for s in dict.fromkeys(status)}
    meta = batch.meta
    reqs = requirements(batch)

    report: dict[str, Any] = {
        "directory": str(batch.directory),
        "source": batch.source,
        "batch": {k: meta.get(k) for k in ("scenario", "n_runs", "master_seed", "sweep_sha256",
                                           "created_utc", "aosat_mj_version")},
        "n_rows": batch.n_rows,
        "n_ok": int(ok.sum()),
        "status_counts": counts,
        "percentile_method": f"numpy.percentile, method={PERCENTILE_METHOD!r} (NumPy's default)",
        "confidence": CONFIDENCE,
        "interval": "Wilson score, no continuity correction (Wilson 1927; Newcombe 1998)",
        "metrics": {name: metric_stats(batch.numeric(name)[ok]) for name in metric_columns(batch)},
        "requirements": [],
        "grid_axes": [name for name in batch.columns if name.startswith("grid.")],
        "by_grid_point": [],
        "worst_cases": {},
        "failed_runs": [],
    }
    for r in reqs:
        report["requirements"].append({"id": r.id, "title": r.title, "rule": r.rule, "note": r.note,
                                       **probability(r.met, all_rows)})
        for spec in r.worst:
            report["worst_cases"].setdefault(r.id, []).append(
                {"column": spec.column, "ranked_by": spec.ranked_by,
                 "runs": worst_cases(batch, spec, r.met)})

    if report["grid_axes"]:
        report["grid_median_columns"], report["by_grid_point"] = _by_grid_point(batch, reqs, report["grid_axes"],
                                                                                ok)

    failed = [i for i, s in enumerate(status) if s != "ok"]
    report["n_failed"] = len(failed)
    for i in failed[:MAX_FAILED_LISTED]:
        report["failed_runs"].append({"index": batch.columns["index"][i], "seed": batch.text("seed")[i],
                                      "status": status[i], "error": batch.text("error")[i],
                                      "command": batch.text("command")[i]})
    if meta.get("n_runs") is not None and meta["n_runs"] != batch.n_rows:
        report["incomplete"] = f"{batch.n_rows} of {meta['n_runs']} planned runs recorded"
    if envelope.is_envelope(batch):
        report["envelope"] = envelope.envelope_document(batch)
    return report


def _by_grid_point(batch: Batch, reqs, axes: list[str], ok: np.ndarray) -> tuple[list[str], list[dict]]:
    """(the columns whose medians are given per point, the points' entries): each grid point's
    probabilities, and beside them the medians of what ranks each requirement and of the star
    tracker's availability over its ok runs."""
    ranked = list(dict.fromkeys(spec.column for r in reqs for spec in r.worst))
    ranked += [c for c in metric_columns(batch) if c.startswith("out.star_unavailable_fraction")]
    groups: dict[tuple, list[int]] = {}
    for i in range(batch.n_rows):
        groups.setdefault(_hashable(tuple(batch.columns[a][i] for a in axes)), []).append(i)
    points = []
    for rows in groups.values():
        mask = np.zeros(batch.n_rows, dtype=bool)
        mask[rows] = True
        points.append({"grid": {a: batch.columns[a][rows[0]] for a in axes}, "n": len(rows),
                       "requirements": {r.id: probability(r.met, mask) for r in reqs},
                       "medians": {c: _median(batch.numeric(c)[mask & ok]) for c in ranked}})
    return ranked, points


def _median(values: np.ndarray) -> float | None:
    """The median of the finite values; None with none."""
    finite = values[np.isfinite(values)]
    return float(np.median(finite)) if finite.size else None


def _hashable(value):
    if isinstance(value, (list, tuple)):
        return tuple(_hashable(v) for v in value)
    if isinstance(value, dict):
        return tuple(sorted((k, _hashable(v)) for k, v in value.items()))
    return value


def _json_ready(value):
    """NaN and infinities to None, so that report.json is strict JSON."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_ready(v) for v in value]
    return value


def report_command(directory: str, out: str | None = None, quiet: bool = False) -> int:
    """``aosat-mj report DIR [--out OUT] [--quiet]``: print and write a batch's statistics.

    Writes ``report.md``, ``report.json`` and, with matplotlib, ``report_*.png``
    to ``out`` (default: the batch folder). Returns 0, or 2 after one line on
    stderr when the input is bad.
    """
    try:
        batch = load_batch(directory)
        out_dir = recording.check_output_dir(out if out is not None else batch.directory)
        report = build_report(batch)
        try:
            import matplotlib  # noqa: F401  (optional: pip install "aosat-mj[plot]")
        except ImportError:
            report["figures"] = []
            report["figures_note"] = 'none: matplotlib is not installed (pip install "aosat-mj[plot]")'
        else:
            report["figures"] = write_figures(batch, report, out_dir)
            if not report["figures"]:
                report["figures_note"] = "none: no metric has a value in an ok run"
        text = render_markdown(report)
        recording.write_text(out_dir / "report.md", text)
        recording.write_json(out_dir / "report.json", _json_ready(report))
    except ConfigError as exc:
        print(f"aosat-mj: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        print(f"aosat-mj: error: report: cannot write to {str(out or directory)!r}: {one_line(exc)}",
              file=sys.stderr)
        return EXIT_BAD_INPUT
    if not quiet:
        print(text, end="")
    return 0
