"""The ``aosat-mj`` command line.

Bad input ends in one line on stderr, ``aosat-mj: error: ...``, and exit code 2.
A run that goes unstable exits 3; an output that cannot be written (permission
denied, a full or read-only disk) is one line, ``aosat-mj: cannot write PATH:
[Errno N] reason``, and exit code 4, with every file written before it kept.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from aosat_mj import limits
from aosat_mj.errors import ConfigError, SimulationError, one_line
from aosat_mj.outputs.recording import OutputError

EXIT_BAD_INPUT = 2
EXIT_UNSTABLE = 3
EXIT_IO_ERROR = 4


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (no usage dump) and exit 2."""

    def error(self, message: str) -> None:  # noqa: D102 (argparse API)
        raise ConfigError(message)


def _integer(low: int, high: int, allowed: str):
    """An argparse type: an integer in [low, high] (the flags' bounds: aosat_mj.limits)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{text!r} is not allowed: expected {allowed}")
        return value

    return parse


_count = _integer(0, limits.INT_ABS_MAX, "an integer >= 0")
_seed = _integer(0, limits.SEED_MAX, "an integer in [0, 2^63 - 1]")
_workers = _integer(1, 4096, "an integer in [1, 4096]")
_worlds_per_task = _integer(1, 65536, "an integer in [1, 65536]")


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = None
    if value is None or not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed: expected a finite number")
    return value


_DESCRIPTION = """AOSAT-1's attitude control in MuJoCo: fly scenarios and Monte Carlo batches, report them.

Bad input is one line on stderr and exit code 2; a run that goes unstable, or
whose user law misbehaves, exit code 3 (its records up to then are written); an
output that cannot be written, exit code 4."""

_EXAMPLES = {
    None: "examples:\n  aosat-mj scenarios\n  aosat-mj run detumble --out out/ --rerun out/detumble.rrd\n"
          "  aosat-mj batch detumble-mc --out mc/ --quick\n  aosat-mj report mc/",
    "info": "examples:\n  aosat-mj info\n  aosat-mj info --particles 100 --json\n  aosat-mj info --envelope",
    "run": "examples:\n  aosat-mj run detumble --out out/ --rerun out/detumble.rrd\n"
           "  aosat-mj run spin --duration 120 --set spin.spin_rate_rpm=2 --out out/spin\n"
           "  aosat-mj run my_scenario.toml --seed 7 --format npz --out out/mine",
    "batch": "examples:\n  aosat-mj batch detumble-mc --out mc/ --quick\n"
             "  aosat-mj batch pointing-mc --out pointing/ --workers 8 --set flight.field_degree=1\n"
             "  aosat-mj batch pointing-mc --out pointing/ --resume",
    "report": "examples:\n  aosat-mj report mc/\n  aosat-mj report mc/ --out mc/report --quiet",
    "gravity": "examples:\n  aosat-mj run spin-loose --format npz --full-rate --out spin/\n  aosat-mj gravity spin/\n"
               "  aosat-mj gravity spin/ --out spin/gravity --spacing-mm 5",
    "scenarios": "example:\n  aosat-mj scenarios",
    "sweeps": "example:\n  aosat-mj sweeps",
}


def _add(sub, name: str, help_text: str):
    return sub.add_parser(name, help=help_text, description=help_text[0].upper() + help_text[1:] + ".",
                          epilog=_EXAMPLES[name], formatter_class=argparse.RawDescriptionHelpFormatter)


def build_parser() -> argparse.ArgumentParser:
    from aosat_mj import __version__

    parser = _Parser(prog="aosat-mj", description=_DESCRIPTION, epilog=_EXAMPLES[None],
                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"aosat-mj {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for add in (_add_info, _add_run, _add_batch, _add_report, _add_gravity):
        add(sub)
    scenarios = _add(sub, "scenarios", "list the shipped scenarios")
    scenarios.set_defaults(func=_cmd_scenarios)
    sweeps = _add(sub, "sweeps", "list the shipped sweeps and Monte Carlo batches")
    sweeps.set_defaults(func=_cmd_sweeps)
    return parser


def _add_info(sub) -> None:
    info = _add(sub, "info", "print the model's mass properties and wheel")
    info.add_argument("--particles", type=_count, default=0, metavar="N",
                      help="replace the stowed block by N loose particles (default 0: stowed)")
    info.add_argument("--radius-mm", type=_number, default=None,
                      help="mean particle radius [mm] (default: from the grain density)")
    info.add_argument("--regolith-mass-kg", type=_number, default=0.25,
                      help="regolith mass [kg] (default 0.25, paper Table 2)")
    info.add_argument("--seed", type=_seed, default=0, help="particle layout seed")
    info.add_argument("--model", default=None, help="MJCF file (default: the shipped aosat1.xml)")
    info.add_argument("--envelope", action="store_true",
                      help="add the inertia envelope: regolith lumped at the chamber's "
                           "corners, edge midpoints and face centres")
    info.add_argument("--json", action="store_true", help="print JSON instead of text")
    info.set_defaults(func=_cmd_info)


def _add_run(sub) -> None:
    run = _add(sub, "run", "fly a scenario and write its records, summary and recording")
    run.add_argument("scenario", help="a shipped scenario name (aosat-mj scenarios lists them) or a .toml file")
    run.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                     help="override a scenario value, e.g. --set physics.timestep_s=0.005 (repeatable)")
    run.add_argument("--duration", type=_number, default=None, metavar="S",
                     help="simulated time [s] (default: the scenario's)")
    run.add_argument("--seed", type=_seed, default=None, help="master seed (default: the scenario's)")
    run.add_argument("--out", default=None, metavar="DIR",
                     help="write records.parquet, summary.json and scenario.json here")
    run.add_argument("--format", choices=("parquet", "npz"), default="parquet",
                     help="array file format (default parquet)")
    run.add_argument("--rerun", default=None, metavar="FILE.rrd", help="also write a Rerun recording")
    run.add_argument("--full-rate", action="store_true",
                     help="write every recorded step (default: records at recording.output_period_s, 1 s, "
                          "and the Rerun time series at most 20 000 points, 3D 2000 frames; every mode "
                          "change kept; the summary is the same)")
    run.add_argument("--quiet", action="store_true", help="no progress bar, no summary line")
    run.set_defaults(func=_cmd_run)


def _add_batch(sub) -> None:
    batch = _add(sub, "batch", "fly a sweep or Monte Carlo batch of runs in parallel")
    batch.add_argument("sweep", help="a shipped sweep name (aosat-mj sweeps lists them) or a sweep .toml file "
                                     "(its format: docs/monte-carlo.md)")
    batch.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.KEY=VALUE",
                       help="fix a scenario value in every run, over the sweep's [set], grid and dispersions "
                            "(repeatable)")
    batch.add_argument("--out", required=True, metavar="DIR",
                       help="write batch.json, runs/run_NNNNNN.json and results.parquet here")
    batch.add_argument("--workers", type=_workers, default=None, metavar="N",
                       help="parallel runs (default: the CPUs this process may use)")
    batch.add_argument("--executor", choices=("local", "dask"), default="local",
                       help="local process pool (default) or dask.distributed (the [dask] extra)")
    batch.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="a Dask scheduler, e.g. tcp://10.0.0.5:8786 (default: a local cluster)")
    batch.add_argument("--resume", action="store_true", help="continue the batch in DIR: fly only "
                                                             "the runs without a finished run file")
    batch.add_argument("--quick", action="store_true", help="apply the sweep's [quick] table")
    batch.add_argument("--save-records", action="store_true",
                       help="also write each run's records as runs/run_NNNNNN.parquet")
    batch.add_argument("--save-rrd", action="store_true",
                       help="also write each run's Rerun recording as runs/run_NNNNNN.rrd")
    batch.add_argument("--run-timeout", type=_number, default=None, metavar="S",
                       help="stop a run past S seconds of wall-clock time and record it as failed (default: "
                            "600 s plus twice its simulated time)")
    batch.add_argument("--engine", choices=("pool", "batch"), default="pool",
                       help="pool: each run a task of its own (default); batch: tasks of many runs, their "
                            "physics stepped as one batch of worlds (rigid runs; the same runs bit for bit)")
    batch.add_argument("--worlds-per-task", type=_worlds_per_task, default=None, metavar="N",
                       help="with --engine batch: runs per task (default: shared among the workers, at most 64)")
    batch.add_argument("--quiet", action="store_true", help="no progress bar, no summary line")
    batch.set_defaults(func=_cmd_batch)


def _add_report(sub) -> None:
    report = _add(sub, "report", "statistics of a batch: percentiles, requirement probabilities, worst "
                                 "cases, figures")
    report.add_argument("directory", metavar="DIR", help="a batch folder (batch.json, results.parquet)")
    report.add_argument("--out", default=None, metavar="OUT",
                        help="write report.md, report.json and report_*.png here (default: DIR)")
    report.add_argument("--quiet", action="store_true", help="write the files only; print nothing")
    report.set_defaults(func=_cmd_report)


def _add_gravity(sub) -> None:
    gravity = _add(sub, "gravity", "the apparent gravity over the chamber of a flown run: magnitude, "
                                   "uniformity, floor angle, the asteroid-like region, per spin phase")
    gravity.add_argument("directory", metavar="RUN_DIR", help="a run folder (aosat-mj run ... --out RUN_DIR; "
                                                              "--format npz keeps the grains)")
    gravity.add_argument("--out", default=None, metavar="OUT",
                         help="write gravity.md, gravity.json and gravity_*.png here (default: RUN_DIR)")
    gravity.add_argument("--spacing-mm", type=_number, default=10.0, metavar="MM",
                         help="grid spacing over the chamber [mm] (default 10)")
    gravity.add_argument("--quiet", action="store_true", help="write the files only; print nothing")
    gravity.set_defaults(func=_cmd_gravity)


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except ConfigError as exc:  # one line whatever the value held (a newline in a key, say)
        print(f"aosat-mj: error: {one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except SimulationError as exc:
        print(f"aosat-mj: run stopped: {one_line(exc)}", file=sys.stderr)
        return EXIT_UNSTABLE
    except OutputError as exc:
        print(f"aosat-mj: {exc}", file=sys.stderr)
        return EXIT_IO_ERROR
    except KeyboardInterrupt:
        print("aosat-mj: interrupted", file=sys.stderr)
        return 130


# --------------------------------------------------------------------------
# info
# --------------------------------------------------------------------------


# The fields the info flags set, so that a refusal names the flag the user wrote.
_INFO_FLAGS = {"regolith.count": "--particles", "regolith.radius_m": "--radius-mm",
               "regolith.mass_kg": "--regolith-mass-kg"}


def _cmd_info(args: argparse.Namespace) -> int:
    from aosat_mj.physics import model as mdl

    try:
        if args.particles > 0:
            regolith = mdl.LooseRegolith(
                count=args.particles,
                radius_m=None if args.radius_mm is None else args.radius_mm * 1e-3,
                seed=args.seed,
                mass_kg=args.regolith_mass_kg,
            )
            mdl.check_bed_fits(regolith, args.model)  # before the lattice is built
        else:
            regolith = mdl.StowedRegolith(mass_kg=args.regolith_mass_kg)
        aosat = mdl.build_model(regolith, args.model)
    except ConfigError as exc:
        text = str(exc)
        for name, flag in _INFO_FLAGS.items():
            if text.startswith(name):
                raise ConfigError(f"{flag} {getattr(args, flag[2:].replace('-', '_'))}: {text}") from None
        raise
    props = mdl.mass_properties(aosat)
    envelope = mdl.inertia_envelope(args.regolith_mass_kg, args.model) if args.envelope else None
    report = info_report(aosat, props, envelope)
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(_info_text(report))
    return 0


def info_report(aosat, props, envelope=None) -> dict:
    """The ``info --json`` document (SI units, body axes B)."""
    from aosat_mj.constants import RAD_S_PER_RPM

    h_max = aosat.wheel_inertia_kgm2 * aosat.wheel_max_speed_rpm * RAD_S_PER_RPM
    report = props.to_json()
    report.update(
        principal_axes_body=props.principal_axes_body.tolist(),
        principal_axis_tilt_deg=np.rad2deg(props.principal_axis_tilt_rad()).tolist(),
        n_particles=aosat.n_particles,
        wheel={
            "inertia_kgm2": aosat.wheel_inertia_kgm2,
            "max_torque_nm": aosat.wheel_max_torque_nm,
            "max_speed_rpm": aosat.wheel_max_speed_rpm,
            "momentum_capacity_nms": h_max,
        },
        # Bus spin the wheel's whole momentum can buy from rest: J_xx w = h_max.
        max_spin_rate_rpm=h_max / props.inertia_body_kgm2[0, 0] * 30 / np.pi,
    )
    if aosat.n_particles:
        report["particle_radius_mm"] = {"min": float(aosat.particle_radii_m.min() * 1e3),
                                        "max": float(aosat.particle_radii_m.max() * 1e3)}
    if envelope is not None:
        report["envelope"] = [p.to_json() for p in envelope]
    return report


def _vec_cm(v) -> str:
    return "(" + ", ".join(f"{100 * x:+.3f}" for x in v) + ") cm"


def _info_text(r: dict) -> str:
    w = r["wheel"]
    regolith = (f"{r['n_particles']} loose particles" if r["n_particles"] else "regolith stowed")
    lines = [
        f"AOSAT-1, {regolith}",
        f"  mass                 {r['mass_kg']:.4f} kg",
        f"  centre of mass       {_vec_cm(r['com_body_m'])} in body axes",
        "  inertia about CoM    [kg m^2], body axes",
        *("    " + "  ".join(f"{x:+.5e}" for x in row) for row in r["inertia_body_kgm2"]),
        "  principal moments    " + "  ".join(f"{x:.5e}" for x in r["principal_moments_kgm2"]) + " kg m^2",
        "  axis tilt x, y, z    " + "  ".join(f"{x:.2f}" for x in r["principal_axis_tilt_deg"]) + " deg",
        f"  reaction wheel       J = {w['inertia_kgm2']:.3e} kg m^2, {1e3 * w['max_torque_nm']:.1f} mN m, "
        f"{w['max_speed_rpm']:.0f} rpm ({w['momentum_capacity_nms']:.4f} N m s)",
        f"  max spin from rest   {r['max_spin_rate_rpm']:.2f} rpm (wheel capacity / Jxx)",
    ]
    if "envelope" in r:
        lines += ["", "Inertia envelope: regolith lumped at chamber corners, edges and faces",
                  "  regolith at [cm]        CoM [cm]                 Jxx       Jyy       Jzz    "
                  "   tilt x [deg]"]
        for p in r["envelope"]:
            j = np.diag(p["inertia_body_kgm2"])
            lines.append("  " + " ".join(f"{100 * x:+5.1f}" for x in p["regolith_at_body_m"]) + "   "
                         + " ".join(f"{100 * x:+6.3f}" for x in p["com_body_m"]) + "   "
                         + " ".join(f"{x:.3e}" for x in j)
                         + f"   {p['principal_axis_tilt_deg'][0]:6.2f}")
    return "\n".join(lines)


# --------------------------------------------------------------------------
# run
# --------------------------------------------------------------------------


def _cmd_run(args: argparse.Namespace) -> int:
    from aosat_mj.outputs import recording
    from aosat_mj.loading import load_scenario
    from aosat_mj.apps.run import fly

    scenario = load_scenario(args.scenario, args.overrides, duration_s=args.duration, seed=args.seed)
    if args.rerun:  # every output checked before the run, and before --out is made
        if not args.rerun.endswith(".rrd") or Path(args.rerun).is_dir():
            raise ConfigError(f"--rerun = {args.rerun!r} is not allowed: expected a FILE.rrd (not a folder)")
        recording.check_output_dir(Path(args.rerun).parent, f"--rerun {args.rerun!r}: its folder")
    out = recording.check_output_dir(args.out) if args.out else None
    summary = fly(scenario, out_dir=out, rrd=args.rerun, records_format=args.format,
                  progress=not args.quiet and sys.stderr.isatty(), full_rate=args.full_rate)
    if not args.quiet:
        print(_run_line(summary))
    if summary["error"]:
        raise SimulationError(summary["error"] + " (records up to then were kept)")
    return 0


def _run_line(s: dict) -> str:
    return (f"{s['scenario']}: {s['duration_s']:.1f} s simulated in {s['wall_time_s']:.2f} s "
            f"({s['real_time_factor']:.0f}x real time); final rate {s['final_rate_rad_s']:.4g} rad/s, "
            f"wheel {s['final_wheel_speed_rpm']:.1f} rpm, momentum drift "
            f"{s['angular_momentum_drift_rel']:.2e}")


def _cmd_batch(args: argparse.Namespace) -> int:
    from aosat_mj.batch import batch_line, run_batch

    stats = run_batch(args.sweep, args.out, workers=args.workers, executor=args.executor,
                      scheduler=args.scheduler, resume=args.resume, quick=args.quick,
                      save_records=args.save_records, save_rrd=args.save_rrd,
                      progress=not args.quiet and sys.stderr.isatty(), overrides=args.overrides,
                      run_timeout_s=args.run_timeout, engine=args.engine, worlds_per_task=args.worlds_per_task)
    if not args.quiet:
        print(batch_line(stats))
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from aosat_mj.report import report_command

    return report_command(args.directory, args.out, args.quiet)


def _cmd_gravity(args: argparse.Namespace) -> int:
    from aosat_mj.apps.gravity_page import gravity_page

    gravity_page(args.directory, args.out, args.spacing_mm * 1e-3, args.quiet)
    return 0


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from aosat_mj.loading import builtin_scenarios, load_scenario

    for name in builtin_scenarios():
        print(f"{name:18s} {load_scenario(name).scenario.description}")
    return 0


def _cmd_sweeps(args: argparse.Namespace) -> int:
    from aosat_mj.batch.sweep import builtin_sweeps, load_sweep

    for name in builtin_sweeps():
        sweep = load_sweep(name)
        print(f"{name:18s} {len(sweep.runs):5d} runs  {sweep.resolved.get('description', '')}")
    return 0
