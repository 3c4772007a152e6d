"""The comparison table, figure and combined recording, from run directories."""

from __future__ import annotations

import numpy as np
import pandas as pd

from dualstage import compare, rundir
from dualstage.simulate import initial_state


def test_table_figure_and_notes(tmp_path, cfg, ecg_run, small_pattern, small_reference):
    x0 = initial_state(small_reference)
    run = rundir.assemble(ecg_run, small_pattern, small_reference, x0, cfg, "ecg", "s.csv", "small")
    stuck = rundir.Run(
        {**run.info, "controller": "zz", "metrics": {**run.metrics, "complete": False, "n_machined": 10}},
        run.steps, run.machined.iloc[:10], run.samples, run.pattern, run.reference,
    )
    table = compare.table([stuck, run])
    assert list(table.controller) == ["ecg", "zz"] and len(table) == 2
    assert table.loc[1, "note"] == f"stuck after point 10 of {len(small_pattern)}"
    md = compare.markdown(table)
    assert md.count("\n") == 3 and "machining time [s]" in md
    stuck_row = md.splitlines()[3]
    assert f"| stuck after point 10 of {len(small_pattern)} |" in stuck_row
    assert f"{stuck.metrics['machining_time_s']:.4g}" not in stuck_row.split("|")[3]  # no time for an unfinished run
    written = compare.write_table(table, tmp_path)
    back = pd.read_csv(written[0])
    assert np.isclose(back.machining_time_s[0], run.metrics["machining_time_s"])
    png = compare.figure([run, stuck], tmp_path / "c.png")
    assert png.read_bytes()[:4] == b"\x89PNG"
