"""Model mismatch and noise: the robust option and the sweep."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dualstage import experiment, sets, study, workflow
from dualstage.config import Mismatch, Study
from dualstage.controllers import make
from dualstage.simulate import simulate


def test_robust_margins_grow_with_the_bound(cfg):
    margins = [
        sets.robust_margins(dataclasses.replace(cfg, robust=dataclasses.replace(cfg.robust, natural_frequency=b)))
        for b in (0.05, 0.1, 0.2)
    ]
    assert np.all(np.diff(np.array(margins), axis=0) > 0)
    noise = sets.robust_margins(dataclasses.replace(cfg, robust=dataclasses.replace(cfg.robust, noise_position=1e-4)))
    assert noise[0] == pytest.approx(1e-4, rel=0.05)  # a position error shows up as itself at first


def test_mismatch_does_not_freeze_the_loop(cfg, resources, small_pattern, small_reference):
    """A plant 20 % faster than the model: the measured state leaves the set, and the loop carries on."""
    mis = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, mismatch=Mismatch(0.2, 0.0)))
    run = simulate(make("ecg", "ecg", cfg.controllers["ecg"].params, mis, resources), small_pattern, small_reference, mis)
    assert len(run.machined["j"]) == len(small_pattern)
    assert np.any(run.steps["status"] != "optimal")  # the mismatch is felt


@pytest.mark.slow
def test_sweep_nominal_against_robust(cfg, small_pattern):
    """With the plant 20 % faster and 20 % less damped, the nominal set is exceeded, the robust one is not."""
    small = dataclasses.replace(cfg, study=Study("pcb", "ecg", (0.0, 0.2), (-0.2,), (0.0,), cfg.study.robust_bound))
    table = study.sweep(small, small_pattern)
    assert len(table) == 4 and set(table.set) == {"nominal", "robust"}
    worst = table[(table.natural_frequency_error == 0.2)].set_index("set")
    assert worst.loc["nominal", "max_excess_rel"] > 0.01
    assert worst.loc["robust", "max_excess_rel"] == 0.0
    assert table.complete.all()
    md = study.markdown(table)
    assert "| +20% | -20% | 0 | robust | yes |" in md and "| noise [µm] |" in md


def test_the_robust_variant_records_its_own_values(cfg, small_pattern):
    """The robust option is a dataclasses.replace variant: run.json, the set's params and the workflow's
    signature carry its bound and its V', not the nominal ones (they once recorded the nominal ``robust``)."""
    robust = study.robust_config(cfg)
    bound = dataclasses.asdict(cfg.study.robust_bound)
    assert robust.robust != cfg.robust and robust.sets.steady_state_margin > cfg.sets.steady_state_margin
    assert sets.set_params(robust)["robust"] == bound != sets.set_params(cfg)["robust"]
    assert sets.set_params(robust)["sets"]["steady_state_margin"] == robust.sets.steady_state_margin
    assert workflow.signature(robust, "robust", "sets") != workflow.signature(cfg, "robust", "sets")
    # a short run on a short horizon (a quick set): what run.json records
    short = dataclasses.replace(
        robust, governor=dataclasses.replace(robust.governor, nbar=3), simulation=dataclasses.replace(robust.simulation, time_limit_s=0.2)
    )
    run = experiment.run(short, small_pattern, cfg.study.controller)
    assert run.info["config"]["robust"] == bound
    assert run.info["config"]["sets"]["steady_state_margin"] == robust.sets.steady_state_margin
    assert run.info["config"]["simulation"]["time_limit_s"] == 0.2
