"""Model mismatch and measurement noise: a sweep of the closed loop, nominal against robust set.

For every setting of the sweep (``study`` in the configuration) -- the
simulated plant's natural frequency and damping off by a relative error
(mode by mode for a model of higher order: :func:`dualstage.plant.perturbed`),
and Gaussian noise on the measured position -- the controller machines the
study pattern twice: with the nominal admissible set, and with the robust
option, the set whose constraints are tightened by
:func:`dualstage.sets.robust_margins` for the configured bound. Each row
reports completion, machining time, the largest constraint excess on the
T_f grid (relative to the limit) and the fallbacks.
"""

from __future__ import annotations

import dataclasses
import itertools
import logging
import time
from pathlib import Path

import numpy as np
import pandas as pd

from . import experiment, io
from .config import Config, Mismatch, Noise
from .controllers import Resources
from .controllers.base import STATUS_UNVERIFIED
from .reference import minimal_motion_reference
from .sets import robust_position_margin

log = logging.getLogger(__name__)
STEADY_STATE_FACTOR = 2.0  # V' keeps this multiple of the robust position margin from the limits


def robust_config(cfg: Config) -> Config:
    """The configuration of the robust option: the study's bound, V' shrunk to stay inside the tightened Y."""
    robust = cfg.study.robust_bound
    cfg = dataclasses.replace(cfg, robust=robust)
    margin = robust_position_margin(cfg) + cfg.sets.steady_state_margin
    return dataclasses.replace(cfg, sets=dataclasses.replace(cfg.sets, steady_state_margin=max(cfg.sets.steady_state_margin, STEADY_STATE_FACTOR * margin)))


def n_settings(cfg: Config) -> int:
    """How many mismatch and noise settings the sweep runs (each with both sets)."""
    st = cfg.study
    return len(st.natural_frequency) * len(st.damping) * len(st.noise_position)


def sweep(cfg: Config, points: np.ndarray) -> pd.DataFrame:
    """Run the study's controller on ``points`` at every setting, nominal and robust."""
    st = cfg.study
    variants = {"nominal": cfg, "robust": robust_config(cfg)}
    resources = {name: Resources(c) for name, c in variants.items()}
    reference = minimal_motion_reference(points, cfg.stroke.half_width)  # the same in every setting
    rows = []
    cases = list(itertools.product(itertools.product(st.natural_frequency, st.damping, st.noise_position), variants.items()))
    for case, ((fw, fz, noise), (variant, vcfg)) in enumerate(cases, start=1):
        t0 = time.perf_counter()
        sim = dataclasses.replace(vcfg.simulation, mismatch=Mismatch(fw, fz), noise=Noise(noise, 0.0, 0))
        run_cfg = dataclasses.replace(vcfg, simulation=sim)
        run = experiment.run(run_cfg, points, st.controller, source="study", reference=reference, resources=resources[variant])
        m = run.metrics
        # the run keeps the larger excess of the two sides, not which side: each is a share of the tighter limit,
        # exact on that side and never understated on the other (the position's, of the range)
        lim = cfg.limits
        excess = {
            q: m["max_excess_tf"][q] / scale
            for q, scale in (("pos", lim.position[1] - lim.position[0]), ("vel", lim.tighter("velocity")), ("acc", lim.tighter("acceleration")))
        }
        rows.append(
            {
                "natural_frequency_error": fw,
                "damping_error": fz,
                "noise_position_m": noise,
                "set": variant,
                "complete": m["complete"],
                "machined": m["n_machined"],
                "machining_time_s": m["machining_time_s"],
                "max_excess_rel": max(0.0, *excess.values()),
                "velocity_excess_rel": max(0.0, excess["vel"]),
                "acceleration_excess_rel": max(0.0, excess["acc"]),
                "fallbacks": m["fallbacks"],
                "unverified": m["statuses"].get(STATUS_UNVERIFIED, 0),
            }
        )
        r = rows[-1]
        log.info(
            "study %d/%d: omega_n %+.0f%%, zeta %+.0f%%, noise %.3g µm, %s set: %s, largest excess %.2f %% of a limit (%.1f s)",
            case, len(cases), fw * 100, fz * 100, noise * 1e6, variant,
            f"complete in {r['machining_time_s']:.2f} s" if r["complete"] else f"stuck after point {r['machined']} of {len(points)}",
            r["max_excess_rel"] * 100, time.perf_counter() - t0,
        )  # fmt: skip
    return pd.DataFrame(rows)


def markdown(table: pd.DataFrame) -> str:
    cols = ["natural_frequency_error", "damping_error", "noise_position_m", "set", "complete", "machining_time_s", "velocity_excess_rel", "acceleration_excess_rel", "fallbacks", "unverified"]
    heads = ["omega_n error", "zeta error", "noise [µm]", "set", "complete", "machining time [s]", "velocity excess [% of limit]", "acceleration excess [% of limit]", "fallbacks", "unverified"]
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for _, r in table[cols].iterrows():
        cells = [
            f"{r.natural_frequency_error:+.0%}", f"{r.damping_error:+.0%}", f"{r.noise_position_m * 1e6:.3g}", r.set, "yes" if r.complete else "no",
            f"{r.machining_time_s:.2f}", f"{r.velocity_excess_rel * 100:.2f}", f"{r.acceleration_excess_rel * 100:.2f}", str(r.fallbacks), str(r.unverified),
        ]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def figure(table: pd.DataFrame, path: Path) -> Path:
    """Largest excess and machining time against the natural-frequency error, nominal against robust."""
    from .plots import plt, save

    fig, (ax_e, ax_t) = plt.subplots(1, 2, figsize=(12, 4.5))
    for (variant, noise), group in table.groupby(["set", "noise_position_m"]):
        worst = group.groupby("natural_frequency_error").agg(excess=("max_excess_rel", "max"), time=("machining_time_s", "max"))
        style = "-o" if variant == "nominal" else "--s"
        label = f"{variant} set, noise {noise * 1e6:.3g} µm" if noise else f"{variant} set, no noise"
        ax_e.plot(worst.index * 100, worst.excess * 100, style, label=label)
        ax_t.plot(worst.index * 100, worst.time, style, label=label)
    ax_e.set_xlabel("natural-frequency error of the plant [%] (worst over the damping errors)")
    ax_e.set_ylabel("largest excess over a limit on the $T_f$ grid [% of limit]")
    ax_t.set_xlabel("natural-frequency error of the plant [%]")
    ax_t.set_ylabel("machining time [s] (worst over the damping errors)")
    for ax in (ax_e, ax_t):
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    fig.suptitle("Model mismatch and measurement noise: nominal set against the robust option")
    return save(fig, path)


def write(table: pd.DataFrame, out_dir: Path) -> list[Path]:
    return io.write_table(table, out_dir, "robustness", markdown(table))
