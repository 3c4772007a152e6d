"""The rerun recording of a run, made from its tables (never during the simulation).

Entity tree::

    /pattern/targets            Points2D, static: every target c_j
    /pattern/reference          LineStrips2D, static: the minimal-motion reference c-hat
    /pattern/machined           Points2D, one per machined point at its machining time
    /stage/position             Points2D: the slow stage at t_k (trail in the 2-D view)
    /stage/{x,y}/{position,velocity,acceleration}/value   Scalars at the T_p instants
    /stage/{x,y}/{position,velocity,acceleration}/{lower,upper}   the limits
    /stroke/{x,y}/value         Scalars: c_j - y_s of each machined point; /upper, /lower: +delta, -delta
    /progress/machined          Scalars: j(t), points machined before t_k
    /controller/solve_ms        Scalars: controller wall time per step [ms]

Every series is named and coloured once, statically (``SeriesLines``, as rerun's plot examples do):
a controller's series in its colour (:mod:`dualstage.palette`, the same as in the figures), limits
in grey; the pattern grey, the reference white and thin on top, the stage as small dots.

Timelines: ``time`` (simulated time, integer nanoseconds) and ``step`` (k).
Each run is logged from its own :class:`rerun.RecordingStream` (runs execute
in parallel), under an optional entity root so several runs can share one
recording (:func:`write_comparison`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

import numpy as np

from .palette import PATTERN, rgb

APP_ID = "dualstage"
LIMIT_RGB = (150, 150, 150)  # every limit line: grey, so that only the controller's own series has its colour
REFERENCE_RGB = (255, 255, 255)  # white on the viewer's dark background
# sizes in scene units (m): the reference must stay visible under the stage's dots
TARGET_RADIUS = 0.0004
MACHINED_RADIUS = 0.0005
STAGE_RADIUS = 0.0003
REFERENCE_RADIUS = 0.00025
QUANTITIES = (("position", "y", 0), ("velocity", "yd", 1), ("acceleration", "ydd", 2))


def _ns(t) -> np.ndarray:
    """Seconds to integer nanoseconds, as numpy durations (exact, so rows line up)."""
    return np.round(np.asarray(t, dtype=float) * 1e9).astype(np.int64).astype("timedelta64[ns]")


def blueprint(roots: Iterable[str] = ("",)):
    """One 2-D view of the pattern and the stage, time series of each axis, progress and controller time.

    Runs under roots ``/{pattern}/{controller}`` get one tab per pattern, holding that pattern's runs
    (one tab per ``/{pattern}/{point}`` for a sweep's roots).
    """
    import rerun.blueprint as rrb

    roots = list(roots)
    patterns = list(dict.fromkeys(r.rsplit("/", 1)[0] for r in roots))
    if len(patterns) > 1:
        tabs = [_layout([r for r in roots if r.rsplit("/", 1)[0] == p], name=p.strip("/")) for p in patterns]
        return rrb.Blueprint(rrb.Tabs(*tabs), collapse_panels=True)
    return rrb.Blueprint(_layout(roots), collapse_panels=True)


def _layout(roots: list[str], name: str | None = None):
    """The views of the runs under ``roots`` (one pattern)."""
    import rerun.blueprint as rrb

    # everything up to the cursor: the machined points accumulate and the stage leaves its path
    history = rrb.VisibleTimeRange("time", start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.cursor_relative())
    plan = rrb.Spatial2DView(
        name=f"{name}: pattern and slow stage" if name else "pattern and slow stage",
        origin="/",
        contents=[f"+ {r}/pattern/**" for r in roots] + [f"+ {r}/stage/position" for r in roots],
        time_ranges=[history],
    )
    series = []
    for axis in "xy":
        for quantity, _, _ in QUANTITIES:
            series.append(
                rrb.TimeSeriesView(
                    name=f"{axis}: {quantity}", origin="/", contents=[f"+ {r}/stage/{axis}/{quantity}/**" for r in roots]
                )
            )
    side = rrb.Vertical(
        rrb.Tabs(*series, name="slow stage"),
        rrb.TimeSeriesView(name="stroke use", origin="/", contents=[f"+ {r}/stroke/**" for r in roots]),
        rrb.TimeSeriesView(name="points machined j(t)", origin="/", contents=[f"+ {r}/progress/**" for r in roots]),
        rrb.TimeSeriesView(name="controller time [ms]", origin="/", contents=[f"+ {r}/controller/**" for r in roots]),
    )
    return rrb.Horizontal(plan, side, column_shares=[3, 2], name=name)


def log_run(rec, run, root: str = "") -> None:
    """Log one run (a :class:`dualstage.rundir.Run`) into the recording stream ``rec`` under ``root``."""
    import rerun as rr

    info, steps, machined, samples = run.info, run.steps, run.machined, run.samples
    points = run.pattern
    reference = run.reference
    limits = info["limits"]
    t_end = float(max(steps["t"].iloc[-1] + info["Ts"], machined["t"].max() if len(machined) else 0.0))
    step_time = rr.TimeColumn("time", duration=_ns(steps["t"]))
    step_seq = rr.TimeColumn("step", sequence=steps["k"].to_numpy())
    ends = rr.TimeColumn("time", duration=_ns([0.0, t_end]))

    name = info["controller"]
    colour = rgb(name)
    grey = tuple(int(PATTERN[i : i + 2], 16) for i in (1, 3, 5))

    def series(path: str, label: str, rgb_: tuple[int, int, int]) -> None:  # name and colour, once
        rr.log(path, rr.SeriesLines(colors=[rgb_], names=[label], widths=[1.5]), static=True, recording=rec)

    rr.log(f"{root}/pattern/targets", rr.Points2D(points, radii=TARGET_RADIUS, colors=[grey]), static=True, recording=rec)
    rr.log(
        f"{root}/pattern/reference",
        rr.LineStrips2D([reference], radii=REFERENCE_RADIUS, colors=[REFERENCE_RGB], draw_order=40.0),
        static=True,
        recording=rec,
    )
    if len(machined):
        rr.send_columns(
            f"{root}/pattern/machined",
            indexes=[rr.TimeColumn("time", duration=_ns(machined["t"]))],
            columns=rr.Points2D.columns(positions=points[machined["j"].to_numpy()], radii=np.full(len(machined), MACHINED_RADIUS)),
            recording=rec,
        )
        rr.log(f"{root}/pattern/machined", rr.Points2D.from_fields(colors=[colour]), static=True, recording=rec)
        for a, axis in enumerate("xy"):
            series(f"{root}/stroke/{axis}/value", f"{name}: c - y_s on {axis} (stroke used)", colour)
            rr.send_columns(
                f"{root}/stroke/{axis}/value",
                indexes=[rr.TimeColumn("time", duration=_ns(machined["t"]))],
                columns=rr.Scalars.columns(scalars=machined[f"e{axis}"].to_numpy()),
                recording=rec,
            )
            for side, sign in (("upper", 1.0), ("lower", -1.0)):
                series(f"{root}/stroke/{axis}/{side}", f"stroke limit {'+' if sign > 0 else '-'}delta on {axis}", LIMIT_RGB)
                rr.send_columns(
                    f"{root}/stroke/{axis}/{side}", indexes=[ends], columns=rr.Scalars.columns(scalars=[sign * info["delta"]] * 2), recording=rec
                )
    rr.send_columns(
        f"{root}/stage/position",
        indexes=[step_time, step_seq],
        columns=rr.Points2D.columns(positions=steps[["yx", "yy"]].to_numpy(), radii=np.full(len(steps), STAGE_RADIUS)),
        recording=rec,
    )
    rr.log(f"{root}/stage/position", rr.Points2D.from_fields(colors=[colour], draw_order=30.0), static=True, recording=rec)
    sample_time = rr.TimeColumn("time", duration=_ns(samples["t"]))
    for axis in "xy":
        for quantity, col, _ in QUANTITIES:
            base = f"{root}/stage/{axis}/{quantity}"
            series(f"{base}/value", f"{name}: {axis} {quantity}", colour)
            rr.send_columns(f"{base}/value", indexes=[sample_time], columns=rr.Scalars.columns(scalars=samples[f"{col}{axis}"].to_numpy()), recording=rec)
            for side, value in zip(("lower", "upper"), limits[quantity]):
                series(f"{base}/{side}", f"{side} {quantity} limit", LIMIT_RGB)
                rr.send_columns(f"{base}/{side}", indexes=[ends], columns=rr.Scalars.columns(scalars=[value, value]), recording=rec)
    series(f"{root}/progress/machined", f"{name}: points machined", colour)
    series(f"{root}/controller/solve_ms", f"{name}: step time [ms]", colour)
    rr.send_columns(f"{root}/progress/machined", indexes=[step_time, step_seq], columns=rr.Scalars.columns(scalars=steps["j"].to_numpy(dtype=float)), recording=rec)
    rr.send_columns(f"{root}/controller/solve_ms", indexes=[step_time, step_seq], columns=rr.Scalars.columns(scalars=steps["solve_s"].to_numpy() * 1e3), recording=rec)


def write_recording(run, path: str | Path) -> None:
    """A recording of one run, with its blueprint."""
    import rerun as rr

    rec = rr.RecordingStream(APP_ID, recording_id=f"{run.info['pattern_name']}-{run.info['controller']}")
    rec.save(str(path), default_blueprint=blueprint())
    rec.send_recording_name(f"{run.info['controller']} on {run.info['pattern_name']}")
    log_run(rec, run)
    rec.flush()
    rec.disconnect()


def write_comparison(runs, path: str | Path, roots: list[str] | None = None, name: str = "comparison") -> None:
    """One recording with each run under its own root (default ``/<pattern>/<controller>``), scrubbed side by side.

    The blueprint has a tab for each group of roots that differ only in their last part (a sweep
    passes ``/<pattern>/<point>/<controller>``: a tab per pattern and point).
    """
    import rerun as rr

    roots = roots or [f"/{r.info['pattern_name']}/{r.info['controller']}" for r in runs]
    rec = rr.RecordingStream(APP_ID, recording_id=name)
    rec.save(str(path), default_blueprint=blueprint(roots))
    rec.send_recording_name(name)
    for run, root in zip(runs, roots):
        log_run(rec, run, root)
    rec.flush()
    rec.disconnect()
