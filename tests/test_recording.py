"""The rerun recording, read back with rerun's own reader."""

from __future__ import annotations

import numpy as np
import pytest
from rerun.chunk import RrdReader

from dualstage import recording, rundir


@pytest.fixture(scope="module")
def rrd(tmp_path_factory, ecg_run):
    run = ecg_run
    out = rundir.write(run, tmp_path_factory.mktemp("rec") / "run")
    return out / "recording.rrd", run


def rows(path):
    """Rows on a timeline per entity (static rows apart), and the timelines of each entity."""
    counts, timelines = {}, {}
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.timeline_names:
            counts[chunk.entity_path] = counts.get(chunk.entity_path, 0) + chunk.num_rows
        timelines.setdefault(chunk.entity_path, set()).update(chunk.timeline_names)
    return counts, timelines


def statics(path):
    """The static components logged at each entity: {entity: {column name: values}}."""
    out = {}
    for chunk in RrdReader(path).stream().to_chunks():
        if not chunk.timeline_names:
            batch = chunk.to_record_batch()
            out.setdefault(chunk.entity_path, {}).update({n: batch.column(n).to_pylist() for n in batch.schema.names})
    return out


def test_recording_holds_the_run(rrd):
    path, run = rrd
    counts, timelines = rows(path)
    n_steps, n_machined = len(run.steps), len(run.machined)
    assert "/pattern/targets" not in counts and "/pattern/reference" not in counts  # static only
    assert counts["/pattern/machined"] == n_machined
    assert counts["/stage/position"] == n_steps
    assert counts["/progress/machined"] == n_steps
    assert counts["/controller/solve_ms"] == n_steps
    assert counts["/stroke/x/value"] == n_machined
    assert counts["/stroke/x/upper"] == counts["/stroke/x/lower"] == 2  # both sides of the stroke, +-delta
    for axis in "xy":
        for q in ("position", "velocity", "acceleration"):
            assert counts[f"/stage/{axis}/{q}/value"] == len(run.samples)
            assert counts[f"/stage/{axis}/{q}/upper"] == 2
    assert {"time", "step"} <= timelines["/stage/position"]
    assert "time" in timelines["/pattern/machined"]


def test_stroke_is_signed_within_both_limits(rrd):
    """c - y_s of the machined points takes both signs (so -delta is worth drawing) and stays within +-delta."""
    path, run = rrd
    delta = run.info["delta"]
    for axis in "xy":
        e = run.machined[f"e{axis}"].to_numpy()
        assert e.min() < 0 < e.max() and np.abs(e).max() <= delta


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


def _static(path, entity, field):
    """The first value of a static component whose column name contains ``field``."""
    cols = statics(path)[entity]
    name = next(n for n in cols if field in n.lower())
    value = cols[name][0]
    return value[0] if isinstance(value, list) else value


def test_series_named_and_coloured_once(rrd):
    """Each series has a name and a colour, set statically: the controller's colour (palette) for its
    values, grey for the limits, so 'lower' and 'value' never share a colour."""
    from dualstage import palette

    path, _ = rrd
    ecg = int.from_bytes(bytes([*palette.rgb("ecg"), 255]), "big")
    for axis in "xy":
        value, lower = f"/stage/{axis}/position/value", f"/stage/{axis}/position/lower"
        assert _static(path, value, "names") == f"ecg: {axis} position"
        assert _static(path, lower, "names") == "lower position limit"
        assert _static(path, value, "colors") == ecg != _static(path, lower, "colors")
    assert _static(path, "/stage/position", "colors") == ecg
    radii = statics(path)  # the stage's dots are smaller than the reference would need to hide it
    assert recording.STAGE_RADIUS < 2 * recording.REFERENCE_RADIUS and radii


@pytest.mark.slow
def test_the_real_viewer_shows_the_combined_recording(tmp_path, rrd):
    """Open a comparison recording in the real rerun viewer (headless: Xvfb, Mesa's software Vulkan) and
    check its screenshot is not blank: many colours, and the controllers' own colours among them."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("viewer_screenshot", Path(__file__).resolve().parents[1] / "scripts" / "viewer_screenshot.py")
    shot = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(shot)
    if shot.missing():
        pytest.skip(f"not installed: {', '.join(shot.missing())} (.ci/run installs them)")
    from PIL import Image

    from dualstage import palette

    _, run = rrd
    other = rundir.Run({**run.info, "controller": "mpc"}, run.steps, run.machined, run.samples, run.pattern, run.reference)
    recording.write_comparison([run, other], tmp_path / "c.rrd")
    png = shot.screenshot(tmp_path / "c.rrd", tmp_path / "viewer.png", window="1200x800")
    image = np.asarray(Image.open(png).convert("RGB"))
    assert image.shape[0] >= 800 and image.shape[1] >= 1200
    assert image.std() > 10 and len(np.unique(image.reshape(-1, 3), axis=0)) > 200  # not a blank screen
    for name in ("ecg", "mpc"):
        near = np.abs(image.astype(int) - np.array(palette.rgb(name))).max(axis=2) < 20
        assert near.sum() > 200, f"{name}'s colour is not on the screen"
