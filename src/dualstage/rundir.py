"""The run directory: the one format every controller writes and everything downstream reads.

::

    run.json           controller, pattern, n_points, Ts, M, delta, limits, plant, x0, metrics, config
    steps.parquet      one row per T_s step: k, t, vx, vy, yx, yy, j, solve_s, status (+ diagnostics)
    machined.parquet   one row per machined point: j (0-based pattern index), t (on the T_f grid)
    samples.parquet    slow-stage outputs at the T_p instants: t, y/yd/ydd of each axis
    pattern.csv        the points as machined, x,y in slow-stage coordinates [m]
    reference.csv      the minimal-motion reference c-hat of the pattern, x,y [m]
    recording.rrd      the rerun recording (made from the tables above)

It is written into a temporary folder beside its destination and moved into
place only when complete, so a folder that exists is a finished run.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .errors import InputError
from .io import atomic_dir, write_parquet
from .patterns import read_csv, write_csv

FORMAT_VERSION = 1
STEP_COLUMNS = ("k", "t", "vx", "vy", "yx", "yy", "j", "solve_s", "status")
MACHINED_COLUMNS = ("j", "t")
# The unit of every column the simulation writes, stored in each Parquet file's schema ("1": a count or an index).
UNITS = {
    "k": "1", "t": "s", "vx": "m", "vy": "m", "yx": "m", "yy": "m", "j": "1", "solve_s": "s", "status": "text",
    "vel_max_tf": "m/s", "acc_max_tf": "m/s^2", "vel_max_tp": "m/s", "acc_max_tp": "m/s^2",
    "excess_pos_tf": "m", "excess_vel_tf": "m/s", "excess_acc_tf": "m/s^2",
    "excess_pos_tp": "m", "excess_vel_tp": "m/s", "excess_acc_tp": "m/s^2",
    "fast_max": "m", "tool_error": "m", "stroke_max": "m", "path_x": "m", "path_y": "m", "ex": "m", "ey": "m",
    "violations": "1", "clipped": "1",  # per step: planned points out of stroke, ticks the fast-stage clip engaged
    "ydx": "m/s", "yddx": "m/s^2", "ydy": "m/s", "yddy": "m/s^2",
}  # fmt: skip
RUN_KEYS = ("controller", "pattern", "n_points", "Ts", "M", "delta", "limits", "plant", "x0", "metrics")


@dataclass
class Run:
    """A run directory in memory."""

    info: dict[str, Any]
    steps: pd.DataFrame
    machined: pd.DataFrame
    samples: pd.DataFrame
    pattern: np.ndarray
    reference: np.ndarray
    path: Path | None = None

    @property
    def metrics(self) -> dict[str, Any]:
        return self.info["metrics"]


def write(run: Run, path: str | Path, recording: bool = True) -> Path:
    """Write ``run`` to the folder ``path`` atomically (with its rerun recording unless told not to)."""
    from . import recording as rec

    path = Path(path)
    with atomic_dir(path) as tmp:
        (tmp / "run.json").write_text(json.dumps(run.info, indent=2, default=_jsonable) + "\n")
        for name in ("steps", "machined", "samples"):
            write_parquet(getattr(run, name), tmp / f"{name}.parquet", UNITS)
        write_csv(tmp / "pattern.csv", run.pattern)
        write_csv(tmp / "reference.csv", run.reference)
        if recording:
            rec.write_recording(run, tmp / "recording.rrd")
    run.path = path
    return path


def read(path: str | Path) -> Run:
    """Read and validate a run directory (any controller's, including external ones)."""
    path = Path(path)
    info_file = path / "run.json"
    if not info_file.exists():
        raise InputError(f"{path}: not a run directory (no run.json)")
    try:
        info = json.loads(info_file.read_text())
    except json.JSONDecodeError as err:
        raise InputError(f"{info_file}: not valid JSON ({err.msg}, line {err.lineno})") from None
    missing = [k for k in RUN_KEYS if k not in info]
    if missing:
        raise InputError(f"{info_file}: missing key '{missing[0]}' (a run.json needs {', '.join(RUN_KEYS)})")
    tables = {}
    for name, columns in (("steps", STEP_COLUMNS), ("machined", MACHINED_COLUMNS)):
        f = path / f"{name}.parquet"
        if not f.exists():
            raise InputError(f"{f}: missing (a run directory needs {name}.parquet)")
        table = pd.read_parquet(f)
        absent = [c for c in columns if c not in table.columns]
        if absent:
            raise InputError(f"{f}: missing column '{absent[0]}' (needs {', '.join(columns)})")
        tables[name] = table
    samples_file = path / "samples.parquet"
    samples = pd.read_parquet(samples_file) if samples_file.exists() else pd.DataFrame()
    pattern = read_csv(path / "pattern.csv")
    if len(pattern) != info["n_points"]:
        raise InputError(f"{path / 'pattern.csv'}: {len(pattern)} points, but run.json says n_points = {info['n_points']}")
    ref_file = path / "reference.csv"
    reference = read_csv(ref_file) if ref_file.exists() else pattern
    return Run(info, tables["steps"], tables["machined"], samples, pattern, reference, path=path)


def assemble(result, points: np.ndarray, reference: np.ndarray, x0: np.ndarray, cfg, controller: str, source: str, name: str) -> Run:
    """A :class:`Run` from a simulation result: tables, metrics and run.json."""
    from .config import plain
    from .metrics import run_metrics
    from .plant import as_matrices, axes_differ, perturbed, slow_model

    info = {
        "format_version": FORMAT_VERSION,
        "controller": controller,
        "controller_kind": cfg.controllers[controller].kind if controller in cfg.controllers else controller,
        "pattern": str(source),
        "pattern_name": name,
        "n_points": int(len(points)),
        "Ts": cfg.timing.Ts,
        "M": cfg.timing.M,
        "N": cfg.timing.N,
        "delta": cfg.stroke.delta,
        "limits": plain(cfg.limits),
        "plant": as_matrices(slow_model(cfg.plant.slow)),  # the x axis's (and the y axis's, without plant_y)
        "simulated_plant": as_matrices(slow_model(perturbed(cfg.plant.slow, cfg.simulation.mismatch.natural_frequency, cfg.simulation.mismatch.damping))),
        **({"plant_y": as_matrices(slow_model(cfg.plant.slow_axis(1)))} if axes_differ(cfg) else {}),
        "x0": {"x": x0[0].tolist(), "y": x0[1].tolist()},
        "metrics": run_metrics(result.steps, result.machined, points, x0, cfg, result.machining),
        "config": cfg.to_dict(),
    }
    steps = pd.DataFrame(result.steps)
    steps["status"] = steps["status"].astype(str)
    return Run(info, steps, pd.DataFrame(result.machined), pd.DataFrame(result.samples), points, reference)


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
