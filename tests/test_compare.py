"""The comparison table, figure and combined recording, from run directories."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from dualstage import compare, rundir


@pytest.mark.slow
def test_table_figure_and_notes(tmp_path, cfg, ecg_run, small_pattern):
    run = ecg_run
    stuck = rundir.Run(
        {**run.info, "controller": "zz", "metrics": {**run.metrics, "complete": False, "n_machined": 10}},
        run.steps, run.machined.iloc[:10], run.samples, run.pattern, run.reference,
    )
    planner = rundir.Run(
        {**run.info, "controller": "offline", "controller_kind": "offline", "metrics": {**run.metrics, "machining_time_s": run.metrics["machining_time_s"] / 2}},
        run.steps, run.machined, run.samples, run.pattern, run.reference,
    )
    table = compare.table([stuck, run])
    assert list(table.controller) == ["ecg", "zz"] and len(table) == 2
    assert table.offline_s.isna().all()  # no offline run of this pattern: no gap
    gaps = compare.table([stuck, run, planner]).set_index("controller")
    assert gaps.loc["ecg", "time_over_offline"] == 2.0 and gaps.loc["offline", "time_over_offline"] == 1.0
    assert np.isnan(gaps.loc["zz", "time_over_offline"])  # incomplete: no gap
    m = run.metrics
    assert gaps.loc["ecg", "time_over_stops_bound"] == m["machining_time_s"] / m["lower_bound_stops_s"] <= gaps.loc["ecg", "time_over_bound"]
    md = compare.markdown(table)
    assert md.count("\n") == 3
    head, _, done, stuck_row = md.splitlines()
    assert [c.strip() for c in head.strip("|").split("|")] == [
        "pattern", "controller", "machining time [s]", "lower bound [s]", "time / bound", "complete",
        "max velocity excess [mm/s]", "max acceleration excess [mm/s²]", "step time, median [ms]", "note",
    ]  # fmt: skip
    cells = [c.strip() for c in stuck_row.strip("|").split("|")]
    assert cells[2] == f"stuck after point 10 of {len(small_pattern)}" and cells[4] == "—"  # no time for an unfinished run
    assert cells[5] == f"no (10/{len(small_pattern)})"
    cells = [c.strip() for c in done.strip("|").split("|")]
    assert cells[2] == f"{run.metrics['machining_time_s']:.2f}" and cells[5] == "yes"
    assert cells[8] == f"{run.metrics['controller_time_median_s'] * 1e3:.3g}"
    written = compare.write_table(table, tmp_path)
    back = pd.read_csv(written[0])
    assert np.isclose(back.machining_time_s[0], run.metrics["machining_time_s"])
    png = compare.figure([run, stuck], tmp_path / "c.png")
    assert png.read_bytes()[:4] == b"\x89PNG"
