"""Write config/examples/resonant_stage_response.csv: a measured-like response to try `dualstage identify` on.

The x axis of config/examples/resonant_stage.yaml (4 Hz servo with a 25 Hz,
zeta 0.05 mode) simulated with python-control from rest at 0.1 m through a
staircase of command steps (+10, +10, -15, +20 mm), sampled at 1 kHz for 2 s,
with 0.2 mm (std) of Gaussian measurement noise, seeded.

    .venv/bin/python scripts/example_record.py
"""

from __future__ import annotations

from pathlib import Path

import control
import numpy as np

from dualstage.config import load_config
from dualstage.plant import slow_stage

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "config" / "examples" / "resonant_stage_response.csv"
DT, DURATION, START = 1e-3, 2.0, 0.1  # [s], [s], [m]
STEPS = ((0.1, 0.010), (0.6, 0.010), (1.1, -0.015), (1.5, 0.020))  # (time [s], command step [m])
NOISE, SEED = 2e-4, 14  # [m] std


def main() -> None:
    cfg = load_config(ROOT / "config" / "examples" / "resonant_stage.yaml")
    position = slow_stage(cfg.plant.slow)[0, 0]  # command -> position
    t = np.arange(0.0, DURATION, DT)
    command = START + sum(step * (t >= at) for at, step in STEPS)
    y = START + control.forced_response(position, t, command - START).outputs
    y = y + NOISE * np.random.default_rng(SEED).standard_normal(t.size)
    np.savetxt(OUT, np.column_stack([t, command, y]), delimiter=",", header="t,command,position", comments="", fmt="%.9g")
    print(f"{OUT.relative_to(ROOT)}: {t.size} samples")


if __name__ == "__main__":
    main()
