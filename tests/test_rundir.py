"""The run directory: written atomically, read back and validated."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dualstage import rundir
from dualstage.errors import InputError


@pytest.fixture(scope="module")
def run(ecg_run):
    return ecg_run


def test_round_trip(tmp_path, run):
    out = rundir.write(run, tmp_path / "r", recording=False)
    back = rundir.read(out)
    assert set(rundir.RUN_KEYS) <= set(back.info)
    assert list(back.steps.columns[:9]) == list(rundir.STEP_COLUMNS)
    np.testing.assert_allclose(back.pattern, run.pattern, rtol=5e-12, atol=0)  # CSV: 12 significant digits
    np.testing.assert_array_equal(back.machined["j"], run.machined["j"])
    m = back.metrics
    assert m["complete"] and m["n_machined"] == len(run.pattern)
    assert m["machining_time_s"] == pytest.approx(float(run.machined["t"].iloc[-1]))
    assert m["lower_bound_s"] <= m["machining_time_s"]
    assert m["max_excess_tf"]["vel"] <= 0 and m["max_excess_tf"]["acc"] <= 0
    assert back.info["plant"]["A"][1][0] == pytest.approx(-((2 * np.pi * 4.0) ** 2))


def test_steps_are_consistent(run, cfg):
    s = run.steps
    np.testing.assert_allclose(s["t"], s["k"] * cfg.timing.Ts)
    assert np.all(np.diff(s["j"]) >= 0) and s["j"].iloc[0] == 0
    # j counts points machined before t_k: it matches the machining times
    for k in (1, len(s) // 2, len(s) - 1):
        assert s["j"].iloc[k] == int((run.machined["t"] < s["t"].iloc[k] - 1e-12).sum())


def test_failed_write_leaves_nothing(tmp_path, run, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(rundir, "write_csv", broken)
    with pytest.raises(RuntimeError):
        rundir.write(run, tmp_path / "r", recording=False)
    assert list(tmp_path.iterdir()) == []


def test_rewrite_replaces(tmp_path, run):
    rundir.write(run, tmp_path / "r", recording=False)
    rundir.write(run, tmp_path / "r", recording=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


def test_bad_run_directories(tmp_path, run):
    with pytest.raises(InputError, match="no run.json"):
        rundir.read(tmp_path)
    out = rundir.write(run, tmp_path / "r", recording=False)
    info = json.loads((out / "run.json").read_text())
    del info["metrics"]
    (out / "run.json").write_text(json.dumps(info))
    with pytest.raises(InputError, match="missing key 'metrics'"):
        rundir.read(out)


def test_parquet_files_carry_units(tmp_path, run):
    """Every column of every Parquet file names its unit in the schema (field and table metadata)."""
    import json

    import pyarrow.parquet as pq

    out = rundir.write(run, tmp_path / "r", recording=False)
    for name in ("steps", "machined", "samples"):
        schema = pq.read_schema(out / f"{name}.parquet")
        units = json.loads(schema.metadata[b"units"])
        assert set(units) == set(schema.names), name
        for field in schema:
            assert field.metadata[b"unit"].decode() == units[field.name]
    steps = pq.read_schema(out / "steps.parquet")
    assert json.loads(steps.metadata[b"units"])["excess_acc_tf"] == "m/s^2"
