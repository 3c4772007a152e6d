"""The rerun recording, read back with rerun's own reader."""

from __future__ import annotations

import numpy as np
import pytest
from rerun.chunk import RrdReader

from dualstage import recording, rundir
from dualstage.simulate import initial_state


@pytest.fixture(scope="module")
def rrd(tmp_path_factory, cfg, ecg_run, small_pattern, small_reference):
    run = rundir.assemble(ecg_run, small_pattern, small_reference, initial_state(small_reference), cfg, "ecg", "s.csv", "small")
    out = rundir.write(run, tmp_path_factory.mktemp("rec") / "run")
    return out / "recording.rrd", run


def rows(path):
    counts, timelines = {}, {}
    for chunk in RrdReader(path).stream().to_chunks():
        counts[chunk.entity_path] = counts.get(chunk.entity_path, 0) + chunk.num_rows
        timelines.setdefault(chunk.entity_path, set()).update(chunk.timeline_names)
    return counts, timelines


def test_recording_holds_the_run(rrd):
    path, run = rrd
    counts, timelines = rows(path)
    n_steps, n_machined = len(run.steps), len(run.machined)
    assert counts["/pattern/targets"] == 1 and counts["/pattern/reference"] == 1  # static
    assert counts["/pattern/machined"] == n_machined
    assert counts["/stage/position"] == n_steps
    assert counts["/progress/machined"] == n_steps
    assert counts["/controller/solve_ms"] == n_steps
    assert counts["/stroke/x/value"] == n_machined
    for axis in "xy":
        for q in ("position", "velocity", "acceleration"):
            assert counts[f"/stage/{axis}/{q}/value"] == len(run.samples)
            assert counts[f"/stage/{axis}/{q}/upper"] == 2
    assert {"time", "step"} <= timelines["/stage/position"]
    assert "time" in timelines["/pattern/machined"]


def test_recording_values_and_times(rrd):
    """The machined points' times arrive as integer nanoseconds on the 'time' timeline."""
    path, run = rrd
    chunks = [c for c in RrdReader(path).stream().to_chunks() if c.entity_path == "/progress/machined"]
    batch = chunks[0].to_record_batch()
    names = batch.schema.names
    time_col = next(n for n in names if n == "time")
    t = batch.column(time_col).to_numpy(zero_copy_only=False).astype("timedelta64[ns]").astype(np.int64)
    np.testing.assert_array_equal(t[:5], np.round(run.steps["t"].to_numpy()[:5] * 1e9).astype(np.int64))
    scalar_col = next(n for n in names if "scalars" in n.lower())
    values = np.concatenate(batch.column(scalar_col).to_pylist())
    np.testing.assert_array_equal(values[: len(t)], run.steps["j"].to_numpy()[: len(t)])


def test_blueprint_is_saved(rrd):
    path, _ = rrd
    assert len(RrdReader(path).blueprints()) == 1


def test_comparison_recording(tmp_path, rrd):
    _, run = rrd
    other = rundir.Run({**run.info, "controller": "other"}, run.steps, run.machined, run.samples, run.pattern, run.reference)
    recording.write_comparison([run, other], tmp_path / "c.rrd")
    counts, _ = rows(tmp_path / "c.rrd")
    assert counts["/small/ecg/pattern/machined"] == counts["/small/other/pattern/machined"] == len(run.machined)
