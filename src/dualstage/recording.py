"""The rerun recording of a run, made from its tables (never during the simulation).

Entity tree::

    /pattern/targets            Points2D, static: every target c_j
    /pattern/reference          LineStrips2D, static: the minimal-motion reference c-hat
    /pattern/machined           Points2D, one per machined point at its machining time
    /stage/position             Points2D: the slow stage at t_k (trail in the 2-D view)
    /stage/{x,y}/{position,velocity,acceleration}/value   Scalars at the T_p instants
    /stage/{x,y}/{position,velocity,acceleration}/{lower,upper}   the limits
    /stroke/{x,y}/value         Scalars: |c_j - y_s| of each machined point; /limit: delta
    /progress/machined          Scalars: j(t), points machined before t_k
    /controller/solve_ms        Scalars: controller wall time per step [ms]

Timelines: ``time`` (simulated time, integer nanoseconds) and ``step`` (k).
Each run is logged from its own :class:`rerun.RecordingStream` (runs execute
in parallel), under an optional entity root so several runs can share one
recording (:func:`write_comparison`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

import numpy as np

APP_ID = "dualstage"
QUANTITIES = (("position", "y", 0), ("velocity", "yd", 1), ("acceleration", "ydd", 2))


def _ns(t) -> np.ndarray:
    """Seconds to integer nanoseconds, as numpy durations (exact, so rows line up)."""
    return np.round(np.asarray(t, dtype=float) * 1e9).astype(np.int64).astype("timedelta64[ns]")


def blueprint(roots: Iterable[str] = ("",)):
    """One 2-D view of the pattern and the stage, time series of each axis, progress and controller time."""
    import rerun.blueprint as rrb

    roots = list(roots)
    # everything up to the cursor: the machined points accumulate and the stage leaves its path
    history = rrb.VisibleTimeRange("time", start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.cursor_relative())
    plan = rrb.Spatial2DView(
        name="pattern and slow stage",
        origin="/",
        contents=[f"+ {r}/pattern/**" for r in roots] + [f"+ {r}/stage/position" for r in roots],
        time_ranges=[history],
    )
    series = []
    for axis in "xy":
        for name, _, _ in QUANTITIES:
            series.append(
                rrb.TimeSeriesView(
                    name=f"{axis}: {name}", origin="/", contents=[f"+ {r}/stage/{axis}/{name}/**" for r in roots]
                )
            )
    side = rrb.Vertical(
        rrb.Tabs(*series, name="slow stage"),
        rrb.TimeSeriesView(name="stroke use", origin="/", contents=[f"+ {r}/stroke/**" for r in roots]),
        rrb.TimeSeriesView(name="points machined j(t)", origin="/", contents=[f"+ {r}/progress/**" for r in roots]),
        rrb.TimeSeriesView(name="controller time [ms]", origin="/", contents=[f"+ {r}/controller/**" for r in roots]),
    )
    return rrb.Blueprint(rrb.Horizontal(plan, side, column_shares=[3, 2]), collapse_panels=True)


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

    rr.log(f"{root}/pattern/targets", rr.Points2D(points, radii=0.0004, colors=[150, 150, 150]), static=True, recording=rec)
    rr.log(f"{root}/pattern/reference", rr.LineStrips2D([reference], radii=0.0003, colors=[220, 60, 60]), static=True, recording=rec)
    if len(machined):
        rr.send_columns(
            f"{root}/pattern/machined",
            indexes=[rr.TimeColumn("time", duration=_ns(machined["t"]))],
            columns=rr.Points2D.columns(positions=points[machined["j"].to_numpy()], radii=np.full(len(machined), 0.0006)),
            recording=rec,
        )
        for a, axis in enumerate("xy"):
            rr.send_columns(
                f"{root}/stroke/{axis}/value",
                indexes=[rr.TimeColumn("time", duration=_ns(machined["t"]))],
                columns=rr.Scalars.columns(scalars=machined[f"e{axis}"].to_numpy()),
                recording=rec,
            )
            rr.send_columns(
                f"{root}/stroke/{axis}/limit", indexes=[ends], columns=rr.Scalars.columns(scalars=[info["delta"]] * 2), recording=rec
            )
    rr.send_columns(
        f"{root}/stage/position",
        indexes=[step_time, step_seq],
        columns=rr.Points2D.columns(positions=steps[["yx", "yy"]].to_numpy(), radii=np.full(len(steps), 0.0012)),
        recording=rec,
    )
    sample_time = rr.TimeColumn("time", duration=_ns(samples["t"]))
    for axis in "xy":
        for name, col, i in QUANTITIES:
            base = f"{root}/stage/{axis}/{name}"
            rr.send_columns(f"{base}/value", indexes=[sample_time], columns=rr.Scalars.columns(scalars=samples[f"{col}{axis}"].to_numpy()), recording=rec)
            for side, value in zip(("lower", "upper"), limits[name]):
                rr.send_columns(f"{base}/{side}", indexes=[ends], columns=rr.Scalars.columns(scalars=[value, value]), recording=rec)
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


def write_comparison(runs, path: str | Path) -> None:
    """One recording with each run under its own root (``/<pattern>/<controller>``), scrubbed side by side."""
    import rerun as rr

    roots = [f"/{r.info['pattern_name']}/{r.info['controller']}" for r in runs]
    rec = rr.RecordingStream(APP_ID, recording_id="comparison")
    rec.save(str(path), default_blueprint=blueprint(roots))
    rec.send_recording_name("comparison")
    for run, root in zip(runs, roots):
        log_run(rec, run, root)
    rec.flush()
    rec.disconnect()
