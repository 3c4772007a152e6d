"""The ``dualstage`` command line: one subcommand per workflow rule.

Bad input (a file, a field, a configuration value) is reported on one line
and the command exits with status 2 having written nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import signal
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Sequence

import yaml

from .errors import InputError, did_you_mean
from .io import atomic_file

if TYPE_CHECKING:  # numpy and the configuration (jsonschema) load when a command needs them: --help stays quick
    import numpy as np

    from .config import Config

log = logging.getLogger("dualstage")
QUIET = {"on": False}  # set by --quiet: results are not echoed on stdout

EXIT_BAD_INPUT = 2
EXIT_INCOMPLETE = 3  # `dualstage run` left points unmachined (unless --allow-incomplete)


def _say(*lines) -> None:
    """A command's result (what it wrote, its summary) on stdout, unless --quiet."""
    if not QUIET["on"]:
        print(*lines)


def _logging(args: argparse.Namespace) -> None:
    """The standard logging module on stderr: INFO by default, DEBUG with --verbose, errors only with --quiet."""
    level = logging.DEBUG if args.verbose else logging.WARNING if args.quiet else logging.INFO
    # other libraries keep to warnings; the package's loggers ("dualstage.*") follow the flags
    logging.basicConfig(level=logging.WARNING, stream=sys.stderr, format=f"dualstage {args.command}: %(message)s", force=True)
    log.setLevel(level)
    QUIET["on"] = bool(args.quiet)


class IncompleteRun(Exception):
    """A run that left points unmachined: its run directory is written, but the command fails."""


def _config(args: argparse.Namespace) -> Config:
    from .config import load_config

    return load_config(args.config, overrides=dict(args.set or []))


def _key_value(text: str) -> tuple[str, object]:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE (got {text!r})")
    key, value = text.split("=", 1)
    return key.strip(), yaml.safe_load(value)


def _read_pattern(path: str | Path, cfg: Config) -> np.ndarray:
    from .patterns import read_pattern_file

    return read_pattern_file(path, cfg.reference_range)


# -- subcommands ---------------------------------------------------------------------------


def cmd_pattern(args: argparse.Namespace) -> None:
    """Generate a pattern (a configured one by name, or a family with parameters)."""
    from .patterns import make_pattern, validate_params, write_csv

    cfg = _config(args)
    if args.from_file:
        points = _read_pattern(args.from_file, cfg)
        write_csv(args.out, points)
        _say(f"{args.out}: {len(points)} points (from {args.from_file})")
        return
    if args.name:
        if args.name not in cfg.patterns:
            raise InputError(
                f"--name: unknown pattern {args.name!r} (configured: {', '.join(cfg.patterns)}"
                f"{did_you_mean(args.name, cfg.patterns)})"
            )
        spec = cfg.patterns[args.name]
        name, family, params = spec.name, spec.family, dict(spec.params)
    else:
        name, family = args.family, args.family
        given = {"family": family, **dict(args.param or [])}
        if args.seed is not None:
            given["seed"] = args.seed
        params = validate_params(name, given)
    points = make_pattern(name, family, params, cfg.reference_range)
    write_csv(args.out, points)
    _say(f"{args.out}: {len(points)} points ({family})")


def cmd_reference(args: argparse.Namespace) -> None:
    """Minimal-motion reference (20) of a pattern, written as x,y per pattern point."""
    cfg = _config(args)
    points = _read_pattern(args.pattern, cfg)
    from .patterns import write_csv
    from .reference import minimal_motion_reference, total_variation

    half_width = cfg.stroke.half_width
    ref = minimal_motion_reference(points, half_width, args.method)
    write_csv(args.out, ref)
    tv = ", ".join(f"{total_variation(ref[:, i]):.6g}" for i in range(2))
    _say(f"{args.out}: reference by {args.method}, travel (x, y) = ({tv}) m")


def cmd_reference_table(args: argparse.Namespace) -> None:
    """Travel and time of the minimal-motion reference by every method, per pattern and axis."""
    cfg = _config(args)
    patterns = {path: _read_pattern(path, cfg) for path in args.pattern}
    import pandas as pd

    from .reference import minimal_motion_axis, total_variation

    half_width = cfg.stroke.half_width
    rows = []
    for path, points in patterns.items():
        for i, axis in enumerate("xy"):
            row = {"pattern": Path(path).stem, "axis": axis, "n_points": len(points)}
            for method in cfg.reference.methods:
                minimal_motion_axis(points[:2, i], half_width, method)  # warm (JIT, imports)
                t0 = time.perf_counter()
                ref = minimal_motion_axis(points[:, i], half_width, method)
                row[f"time_{method}_s"] = time.perf_counter() - t0
                row[f"travel_{method}_m"] = total_variation(ref)
            rows.append(row)
    table = pd.DataFrame(rows)
    if {"travel_taut_m", "travel_lp_m"} <= set(table):
        # relative to the LP's travel, or to the tube's half width when the travel is ~0
        scale = table.travel_lp_m.abs().clip(lower=half_width)
        table["travel_rel_diff"] = (table.travel_taut_m - table.travel_lp_m).abs() / scale
        table["speedup_lp_over_taut"] = table.time_lp_s / table.time_taut_s
    with atomic_file(args.out) as tmp:
        table.to_csv(tmp, index=False, float_format="%.9g")
    _say(table.to_string(index=False))


def cmd_figures(args: argparse.Namespace) -> None:
    """The paper's Figs. 1, 2, 4 and 5 for a pattern and its reference."""
    from .patterns import read_csv

    cfg = _config(args)
    points = _read_pattern(args.pattern, cfg)
    ref = read_csv(args.reference)
    if ref.shape != points.shape:
        raise InputError(f"{args.reference}: {len(ref)} rows, but the pattern {args.pattern} has {len(points)} points")
    from . import plots

    written = plots.reference_figures(points, ref, cfg, Path(args.out_dir), Path(args.pattern).stem)
    for path in written:
        _say(path)


def cmd_run_figures(args: argparse.Namespace) -> None:
    """The paper's Figs. 6-10 from a run directory."""
    from . import plots, rundir

    for path in plots.run_figures(rundir.read(args.run), Path(args.out_dir)):
        _say(path)


def cmd_compare(args: argparse.Namespace) -> None:
    """One table row per run directory: comparison.csv and comparison.md."""
    from . import compare, recording, rundir

    runs = [rundir.read(path) for path in args.run]
    table = compare.table(runs)
    written = compare.write_table(table, Path(args.out_dir))
    if args.figure_dir:
        for name in sorted({r.info["pattern_name"] for r in runs}):
            group = [r for r in runs if r.info["pattern_name"] == name]
            written.append(compare.figure(group, Path(args.figure_dir) / f"comparison_{name}.png"))
    if args.recording:
        with atomic_file(args.recording) as tmp:
            recording.write_comparison(runs, tmp)
        written.append(Path(args.recording))
    _say(compare.markdown(table))
    for path in written:
        _say(path)


def cmd_study(args: argparse.Namespace) -> None:
    """The mismatch and noise sweep of the study controller on a pattern, nominal against robust set."""
    cfg = _config(args)
    points = _read_pattern(args.pattern, cfg)
    from . import study

    log.info("sweeping %d settings x 2 sets on %s (%d points)", study.n_settings(cfg), args.pattern, len(points))
    table = study.sweep(cfg, points)
    written = study.write(table, Path(args.out_dir))
    if args.figure:
        written.append(study.figure(table, Path(args.figure)))
    _say(study.markdown(table))
    for path in written:
        _say(path)


def cmd_sets(args: argparse.Namespace) -> None:
    """Compute the constraint-admissible set P-tilde (5) and write it as .npz."""
    cfg = _config(args)
    nbar = cfg.governor.nbar if args.nbar is None else args.nbar
    if nbar < 0:
        raise InputError(f"--nbar: must be >= 0 (got {nbar})")
    from . import sets

    axis = sets.AXIS_NAMES.index(args.axis)
    aset = sets.admissible_set(cfg, nbar, axis)
    sets.save(aset, args.out)
    t = aset.timings
    _say(
        f"{args.out}: nbar={aset.nbar} N={aset.N} kstar={aset.kstar} sub-steps, rows {aset.rows_before} -> "
        f"{aset.rows_after} irredundant, {t['total_s']:.3f} s (redundancy removal {t['redundancy_s']:.3f} s)"
    )


def cmd_set_figure(args: argparse.Namespace) -> None:
    """Slices of P-tilde, with the constraint boundaries marked."""
    cfg = _config(args)
    if not Path(args.set_file).is_file():
        raise InputError(f"{args.set_file}: no such set file (make one with `dualstage sets`)")
    from . import plots, sets

    aset = sets.load(args.set_file, expect=sets.set_params(cfg))
    _say(plots.set_slices(aset, cfg, Path(args.out)))


def cmd_run(args: argparse.Namespace) -> None:
    """Machine a pattern with a controller; write the run directory."""
    from .io import check_writable

    cfg = _config(args)
    if args.controller not in cfg.controllers:
        raise InputError(
            f"--controller: unknown controller {args.controller!r} (configured: {', '.join(cfg.controllers)}"
            f"{did_you_mean(args.controller, cfg.controllers)})"
        )
    points = _read_pattern(args.pattern, cfg)
    check_writable(args.out)  # fail before the work, not after it
    # the heavy modules (python-control, cvxpy, numba) only now, after every check: bad input fails fast
    from . import experiment
    from .controllers import Resources

    spec = cfg.controllers[args.controller]
    resources = Resources(cfg, args.set_file or [])  # a stale or foreign set artifact is refused before the run
    log.info("machining %d points of %s with %s (%s)", len(points), args.pattern, spec.name, spec.kind)
    log.debug("controller parameters: %s", dataclasses.asdict(spec.params))
    progress = sys.stderr.isatty() if args.progress is None else args.progress
    run = experiment.run(
        cfg, points, spec.name, args.out, source=args.pattern, resources=resources, progress=progress,
        recording=not args.no_recording,
    )  # fmt: skip
    wall = run.metrics["wall_time_s"]
    m = run.metrics
    n, total = m["n_machined"], run.info["n_points"]
    if m["complete"]:
        outcome = (
            f"machined {n}/{total} points in {m['machining_time_s']:.3f} s "
            f"(lower bound {m['lower_bound_s']:.3f} s, ratio {m['time_over_bound']:.3f}; stops bound {m['lower_bound_stops_s']:.3f} s, tightest {m['lower_bound_tightest_s']:.3f} s)"
        )
    else:
        outcome = f"INCOMPLETE: stuck after point {n} of {total} (lower bound {m['lower_bound_s']:.3f} s)"
    _say(
        f"{args.out}: {spec.name} {outcome}; {m['machining']} machining, stroke violations {m['stroke_violations']}, "
        f"clip engaged on {m['clip_engaged_ticks']} ticks; max |v| {m['max_velocity_tf']:.4g} m/s, "
        f"max |a| {m['max_acceleration_tf']:.4g} m/s^2 on the T_f grid; fallbacks {m['fallbacks']}; "
        f"controller median {m['controller_time_median_s'] * 1e3:.3f} ms; wall {wall:.2f} s"
    )
    if not m["complete"] and not args.allow_incomplete:
        raise IncompleteRun(f"{args.out}: {total - n} of {total} points left unmachined (exit {EXIT_INCOMPLETE}; "
                            f"--allow-incomplete accepts this)")


def cmd_sweep_point(args: argparse.Namespace) -> None:
    """Write one sweep point's configuration: the base with the swept values, validated, without sweeps."""
    import json

    from . import sweeps

    cfg = _config(args)
    if args.for_artifact:
        found = sweeps.point_for(cfg, args.for_artifact)
        values, point = found.values, found.cfg
    else:
        try:
            values = json.loads(args.point)
        except json.JSONDecodeError as err:
            raise InputError(f"--point: not a JSON object of dotted keys ({err.msg})") from None
        if not isinstance(values, dict):
            raise InputError(f"--point: must be a JSON object of dotted keys (got {args.point!r})")
        point = sweeps.point_config(sweeps.base_config(cfg), values)
    data = sweeps.base_config(point)
    with atomic_file(args.out) as tmp:
        tmp.write_text(yaml.safe_dump(data, sort_keys=False))
    _say(f"{args.out}: {sweeps.point_id(values)} ({', '.join(f'{k}={v}' for k, v in values.items())})")


def _sweep(args: argparse.Namespace):
    cfg = _config(args)
    if args.sweep not in cfg.sweeps:
        raise InputError(
            f"--sweep: unknown sweep {args.sweep!r} (configured: {', '.join(cfg.sweeps) or 'none'}"
            f"{did_you_mean(args.sweep, cfg.sweeps)})"
        )
    from . import sweeps

    return sweeps.expand(cfg, args.sweep)


def cmd_sweep_plan(args: argparse.Namespace) -> None:
    """Validate a sweep's points and say how many runs, sets and patterns it needs."""
    from . import sweeps

    expansion = _sweep(args)
    _say(expansion.summary())
    for point in expansion.points:
        _say(f"  {point.id}: {point.label()}  -> {sweeps.point_path(args.sweep, point.id)}")


def cmd_sweep_table(args: argparse.Namespace) -> None:
    """Collect a finished sweep: table.csv and .parquet, its figure and one recording of all its runs."""
    from . import recording, rundir, sweeps

    expansion = _sweep(args)
    if args.finished:  # a sweep still running, or one whose slowest runs were given up: the runs there are
        expansion = sweeps.finished(expansion)
        log.info("%d runs finished", len(expansion.runs))
    runs = [rundir.read(spec.path) for spec in expansion.runs]
    table = sweeps.table(expansion, runs)
    out = Path(args.out_dir)
    written = sweeps.write_table(table, out)
    written.append(sweeps.figure(table, expansion.sweep, out / "figure.png"))
    with atomic_file(out / "recording.rrd") as tmp:
        roots = [f"/{s.pattern}/{s.point.id}/{s.controller}" for s in expansion.runs]
        recording.write_comparison(runs, tmp, roots=roots, name=f"sweep {args.sweep}")
    written.append(out / "recording.rrd")
    _say(expansion.summary())
    for path in written:
        _say(path)


def cmd_identify(args: argparse.Namespace) -> None:
    """Fit a slow-stage model to a measured command/position record; write a config snippet and a figure."""
    from . import identify
    from .config import load_config
    from .io import check_writable

    holdout = identify.HOLDOUT if args.holdout is None else args.holdout
    record = identify.read_record(args.data)
    identify.check(record, args.order, args.zeros, holdout)
    figure = Path(args.figure) if args.figure else Path(args.out).with_suffix(".png")
    for path in (args.out, figure):
        check_writable(path)
    fit = identify.fit(record, args.order, args.zeros, holdout)
    text = identify.snippet(fit, args.data, args.axis)
    try:
        load_config(yaml.safe_load(text))
    except InputError as err:
        raise InputError(f"{args.out}: the fitted model is not a valid configuration ({err})") from None
    with atomic_file(figure) as tmp:
        identify.figure(record, fit, tmp)
    with atomic_file(args.out) as tmp:
        tmp.write_text(text)
    _say(
        f"{args.out}: order {fit.order} with {fit.zeros.size} zeros fitted to {args.data}: NRMSE {fit.nrmse_holdout:.3%} "
        f"held out ({fit.nrmse_fit:.3%} fitted), DC gain {fit.dc_gain:.6g}; measured against fitted in {figure}"
    )


# -- parser --------------------------------------------------------------------------------

EXAMPLES = {
    "pattern": "dualstage pattern --name paper_like --out results/patterns/paper_like.csv\n"
    "  dualstage pattern --family spiral --param turns=5 --seed 1 --out spiral.csv\n"
    "  dualstage pattern --from data/excellon/hackrf-one.drl --out hackrf.csv",
    "reference": "dualstage reference --pattern results/patterns/paper_like.csv --out ref.csv",
    "reference-table": "dualstage reference-table --pattern a.csv --pattern b.csv --out reference.csv",
    "figures": "dualstage figures --pattern pattern.csv --reference ref.csv --out-dir figures/",
    "run": "dualstage run --pattern data/excellon/hackrf-one.drl --controller ecg --out runs/hackrf/ecg\n"
    "  dualstage run --pattern pattern.csv --controller mpc --set stroke.delta=0.02 --out runs/p/mpc",
    "run-figures": "dualstage run-figures --run results/runs/paper_like/ecg --out-dir figures/",
    "compare": "dualstage compare --run runs/p/ecg --run runs/p/mpc --out-dir tables/ --figure-dir figures/",
    "study": "dualstage study --pattern results/patterns/paper_like.csv --out-dir tables/ --figure robustness.png",
    "sets": "dualstage sets --nbar 40 --out results/sets/nbar40.npz",
    "set-figure": "dualstage set-figure --set-file results/sets/nbar40.npz --out set_slices.png",
    "sweep-point": "dualstage sweep-point --point '{\"stroke.delta\": 0.02}' --out results/sweeps/delta/points/p1.yaml",
    "sweep-plan": "dualstage sweep-plan --config config/sweeps/delta.yaml --sweep delta",
    "sweep-table": "dualstage sweep-table --config results/config.effective.yaml --sweep delta --out-dir results/sweeps/delta",
    "identify": "dualstage identify --data config/examples/resonant_stage_response.csv --order 4 --out plant.yaml",
}
EXIT_CODES = (
    "exit status: 0 done; 2 bad input (one line on stderr, nothing written); "
    f"{EXIT_INCOMPLETE} `run` left points unmachined (the run directory is written; --allow-incomplete gives 0)\n"
)


class _Parser(argparse.ArgumentParser):
    """argparse, with a suggestion for a mistyped subcommand or choice."""

    def error(self, message: str):
        if "invalid choice: '" in message and "(choose from " in message:
            given = message.split("invalid choice: '", 1)[1].split("'", 1)[0]
            choices = [c.strip(" '") for c in message.split("(choose from ", 1)[1].rstrip(")").split(",")]
            message += did_you_mean(given, choices)
        super().error(message)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE", help="configuration YAML, merged over the default config/config.yaml")
    p.add_argument(
        "--set", metavar="KEY=VALUE", action="append", type=_key_value, help="override one value, dotted key (repeatable)"
    )


def _add(sub, name: str, summary: str, description: str, func: Callable) -> argparse.ArgumentParser:
    p = sub.add_parser(
        name,
        help=summary,
        description=f"{summary[0].upper()}{summary[1:]}.\n\n{description}",
        epilog=f"example:\n  {EXAMPLES[name]}\n\n{EXIT_CODES}",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.set_defaults(func=func)
    talk = p.add_mutually_exclusive_group()
    talk.add_argument("-v", "--verbose", action="store_true", help="log each step in detail (DEBUG)")
    talk.add_argument("-q", "--quiet", action="store_true", help="print only errors")
    return p


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    parser = _Parser(
        prog="dualstage",
        description="Constraint-enforcing motion splitting for dual-stage machines (ECG, Kalabic et al., ACC 2017).",
        epilog="`dualstage COMMAND --help` explains a command and shows an example.\n" + EXIT_CODES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"dualstage {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=_Parser)

    p = _add(sub, "pattern", "generate a pattern of target points as CSV (x,y)",
             "A configured pattern by name, a family with parameters, or a user's CSV or Excellon drill file,\n"
             "checked (every point reachable) and written as x,y in metres.", cmd_pattern)  # fmt: skip
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--name", help="a pattern configured under 'patterns'")
    src.add_argument("--family", help="a pattern family (paper_like, pcb, spiral, raster)")
    src.add_argument("--from", dest="from_file", metavar="FILE", help="a CSV or an Excellon drill file (.drl), placed centred")
    p.add_argument("--seed", type=int, help="random seed (with --family)")
    p.add_argument("--param", metavar="KEY=VALUE", action="append", type=_key_value, help="family parameter (repeatable)")
    p.add_argument("--out", required=True, metavar="FILE.csv")
    _common(p)

    p = _add(sub, "reference", "minimal-motion slow-stage reference (eq. 20) of a pattern",
             "The slow stage's path of least travel that keeps every target within the fast stage's\n"
             "stroke (delta - eps), one x,y row per pattern point.", cmd_reference)  # fmt: skip
    p.add_argument("--pattern", required=True, metavar="FILE.csv")
    p.add_argument("--out", required=True, metavar="REF.csv")
    p.add_argument("--method", choices=["taut", "lp"], default="taut", help="taut string (exact, O(N); default) or LP")
    _common(p)

    p = _add(sub, "reference-table", "travel and time of the reference by every method",
             "For each pattern and axis: the reference's travel and compute time by each configured\n"
             "method (config reference.methods), and how far the methods agree.", cmd_reference_table)  # fmt: skip
    p.add_argument("--pattern", required=True, action="append", metavar="FILE.csv", help="repeatable")
    p.add_argument("--out", required=True, metavar="TABLE.csv")
    _common(p)

    p = _add(sub, "figures", "the paper's Figs. 1, 2, 4, 5 for a pattern and its reference",
             "Pattern, targets and the minimal-motion reference of each axis, as PNG files.", cmd_figures)  # fmt: skip
    p.add_argument("--pattern", required=True, metavar="FILE.csv")
    p.add_argument("--reference", required=True, metavar="REF.csv")
    p.add_argument("--out-dir", required=True, metavar="DIR")
    _common(p)

    p = _add(sub, "run", "machine a pattern with a controller (two-time-scale simulation) into a run directory",
             "Simulates the dual-stage machine on the fine T_f grid with the chosen slow-stage controller\n"
             "and writes the run directory (tables, metrics, recording) atomically.", cmd_run)  # fmt: skip
    p.add_argument("--pattern", required=True, metavar="FILE", help="a pattern CSV or an Excellon drill file")
    p.add_argument("--controller", required=True, help="a controller configured under 'controllers' (ecg, ...)")
    p.add_argument("--out", required=True, metavar="DIR", help="the run directory (written atomically)")
    p.add_argument(
        "--set-file",
        action="append",
        metavar="FILE.npz",
        help="admissible set artifact(s) from `dualstage sets` (the workflow passes them); "
        "without it the run recomputes the set first (7-13 s for the default horizon on a loaded 2-core machine)",
    )
    p.add_argument("--no-recording", action="store_true", help="skip the rerun recording")
    p.add_argument(
        "--allow-incomplete",
        action="store_true",
        help=f"exit 0 even if points are left unmachined (otherwise exit {EXIT_INCOMPLETE}; the run directory is written either way)",
    )
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None, help="progress bar (default: on a terminal)")
    _common(p)

    p = _add(sub, "run-figures", "the paper's Figs. 6-10 from a run directory",
             "Step response, stroke use per axis, velocity and acceleration, and points machined over\n"
             "time, from a run directory written by `dualstage run`.", cmd_run_figures)  # fmt: skip
    p.add_argument("--run", required=True, metavar="DIR")
    p.add_argument("--out-dir", required=True, metavar="DIR")

    p = _add(sub, "compare", "the comparison table of run directories (CSV and Markdown)",
             "One row per run: machining time against the lower bound, completeness, constraint excess\n"
             "and step time; optionally a figure per pattern and one recording of all runs.", cmd_compare)  # fmt: skip
    p.add_argument("--run", required=True, action="append", metavar="DIR", help="repeatable")
    p.add_argument("--out-dir", required=True, metavar="DIR", help="for comparison.csv and comparison.md")
    p.add_argument("--figure-dir", metavar="DIR", help="also write comparison_{pattern}.png here")
    p.add_argument("--recording", metavar="FILE.rrd", help="also write one recording of all runs, each under /{pattern}/{controller}")

    p = _add(sub, "study", "model-mismatch and noise sweep (config 'study'), nominal against robust set",
             "Runs the study controller on a pattern for every mismatch and noise level of config 'study',\n"
             "with the nominal and the robust admissible set, and tabulates the constraint excess.", cmd_study)  # fmt: skip
    p.add_argument("--pattern", required=True, metavar="FILE")
    p.add_argument("--out-dir", required=True, metavar="DIR", help="for robustness.csv and robustness.md")
    p.add_argument("--figure", metavar="FIG.png")
    _common(p)

    p = _add(sub, "sets", "the constraint-admissible set P-tilde of the ECG (eqs. 4, 5, 14) as .npz",
             "The polytope of states and plans whose predicted response keeps every constraint, with\n"
             "redundant rows removed; nbar 0 gives the reference governor's set.", cmd_sets)  # fmt: skip
    p.add_argument("--out", required=True, metavar="FILE.npz")
    p.add_argument("--nbar", type=int, help="horizon (default governor.nbar; 0 gives the reference-governor set)")
    p.add_argument("--axis", choices=["x", "y"], default="x", help="the axis whose model the set is for (x: plant.slow, y: plant.slow_y)")
    _common(p)

    p = _add(sub, "set-figure", "slices of P-tilde with the constraint boundaries",
             "Two-dimensional slices of a set artifact, with the position, velocity and acceleration\n"
             "limits drawn.", cmd_set_figure)  # fmt: skip
    p.add_argument("--set-file", required=True, metavar="FILE.npz", help="a set artifact from `dualstage sets`")
    p.add_argument("--out", required=True, metavar="FIG.png")
    _common(p)

    p = _add(sub, "sweep-point", "write one sweep point's configuration",
             "The configuration with a point's swept values (dotted keys, as JSON) applied, validated and\n"
             "written without its sweeps section; the workflow runs the point with --config on it.", cmd_sweep_point)  # fmt: skip
    which = p.add_mutually_exclusive_group(required=True)
    which.add_argument("--point", metavar="JSON", help='the swept values, e.g. \'{"stroke.delta": 0.02}\'')
    which.add_argument("--for", dest="for_artifact", metavar="FILE",
                       help="a shared set or pattern file (results/sets/sig-....npz, results/patterns/sig-.../NAME.csv): "
                            "the configuration of a configured sweep's point that reads it")  # fmt: skip
    p.add_argument("--out", required=True, metavar="POINT.yaml")
    _common(p)

    p = _add(sub, "sweep-plan", "validate a sweep and count its points, runs, sets and patterns",
             "Expands a configured sweep (config 'sweeps'), validates every point like a configuration and\n"
             "lists the points with the files the workflow writes for them.", cmd_sweep_plan)  # fmt: skip
    p.add_argument("--sweep", required=True, help="a sweep configured under 'sweeps'")
    _common(p)

    p = _add(sub, "sweep-table", "collect a finished sweep: table (CSV, Parquet), figure, recording",
             "One row per (point, pattern, controller) from the run directories and set artifacts the\n"
             "workflow wrote, the metrics against each swept key, and one recording of every run.", cmd_sweep_table)  # fmt: skip
    p.add_argument("--sweep", required=True, help="a sweep configured under 'sweeps'")
    p.add_argument("--out-dir", required=True, metavar="DIR", help="for table.csv, table.parquet, figure.png, recording.rrd")
    p.add_argument("--finished", action="store_true", help="only the runs finished so far (the workflow never passes it)")
    _common(p)

    p = _add(sub, "identify", "fit a slow-stage model to a measured response; write a config snippet",
             "Fits a stable continuous-time closed loop of K poles (and optional zeros) to a measured\n"
             "command/position record and writes a config snippet usable with --config, with the fit's\n"
             "normalised RMS error on a held-out part of the record and a figure.", cmd_identify)  # fmt: skip
    p.add_argument("--data", required=True, metavar="RESPONSE.csv", help="columns t [s], command [m], position [m]; "
                   "uniformly sampled, starting at rest; a step, a staircase or a chirp")  # fmt: skip
    p.add_argument("--order", required=True, type=int, help="number of poles K (2..8)")
    p.add_argument("--zeros", type=int, default=0, help="number of zeros (0..K-2; default 0)")
    p.add_argument("--holdout", type=float, help="fraction of the record, at its end, not fitted but validated (default 0.25)")
    p.add_argument("--axis", choices=["x", "y"], default="x", help="write plant.slow (x, default) or plant.slow_y (y)")
    p.add_argument("--out", required=True, metavar="PLANT.yaml", help="config snippet, usable with --config")
    p.add_argument("--figure", metavar="FIG.png", help="measured against fitted (default: --out with .png)")
    return parser


def _terminate(signum, frame):  # SIGTERM unwinds like Ctrl-C: temporary outputs are removed
    raise SystemExit(128 + signum)


def main(argv: Sequence[str] | None = None) -> int:
    signal.signal(signal.SIGTERM, _terminate)
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], None] = args.func
    _logging(args)
    t0 = time.perf_counter()
    try:
        func(args)
        log.info("done in %.2f s", time.perf_counter() - t0)
    except InputError as err:
        print(f"dualstage {args.command}: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except IncompleteRun as err:
        print(f"dualstage {args.command}: INCOMPLETE: {err}", file=sys.stderr)
        return EXIT_INCOMPLETE
    return 0


if __name__ == "__main__":
    sys.exit(main())
