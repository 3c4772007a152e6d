"""Identification from measured records: known models recovered, the CLI, and bad records refused."""

from __future__ import annotations

import control
import numpy as np
import pytest
import yaml

from dualstage import identify
from dualstage.cli import main
from dualstage.config import load_config
from dualstage.plant import slow_stage

DT = 1e-3
W4, W25 = 2 * np.pi * 4.0, 2 * np.pi * 25.0
SERVO = control.tf([W4**2], [1.0, 2 * 0.8 * W4, W4**2])  # the default slow stage
RESONANT = SERVO * control.tf([W25**2], [1.0, 2 * 0.05 * W25, W25**2])  # with a lightly damped 25 Hz mode
NOISE = 0.01  # measurement noise std, as a fraction of the response's range


def _record(model, t, command, noise=NOISE, seed=0):
    """A measured response: the true model from rest (python-control), plus Gaussian noise."""
    y = command[0] + control.forced_response(model, t, command - command[0]).outputs
    rng = np.random.default_rng(seed)
    return identify.Record("sim.csv", t, command, y + noise * np.ptp(y) * rng.standard_normal(t.size))


def _step(t):
    return 0.1 + 0.01 * (t >= 0.1)


def _staircase(t):
    return 0.1 + 0.01 * (t >= 0.1) + 0.01 * (t >= 0.6) - 0.015 * (t >= 1.1) + 0.02 * (t >= 1.5)


def _chirp(t):  # 0.5 to 40 Hz over the record
    return 0.1 + 0.005 * np.sin(2 * np.pi * (0.5 * t + 39.5 / (2 * t[-1]) * t**2)) * (t >= 0.05)


def _write(path, record):
    np.savetxt(path, np.column_stack([record.t, record.command, record.position]), delimiter=",",
               header="t,command,position", comments="", fmt="%.10g")  # fmt: skip
    return path


def _step_nrmse(fit, true):
    """NRMSE of the fitted model's unit step response against the true one's (over 1.5 s)."""
    t = np.arange(0.0, 1.5, DT)
    fitted = control.step_response(control.zpk(fit.zeros, fit.poles, fit.gain), t).outputs
    return identify.nrmse(fitted, control.step_response(true, t).outputs)


@pytest.mark.parametrize(
    "model, order, zeros, command",
    [
        (SERVO, 2, 0, _step),
        (RESONANT, 4, 0, _staircase),
        (RESONANT, 4, 0, _chirp),
        (control.tf([W4**2 / 15, W4**2], [1.0, 2 * 0.8 * W4, W4**2]) * control.tf([40.0], [1.0, 40.0]), 3, 1, _staircase),
    ],
    ids=["order2-step", "order4-staircase", "order4-chirp", "order3-zero-staircase"],
)
def test_known_models_are_recovered(model, order, zeros, command):
    """Records of known models with 1 % noise: the fitted step response is within 2 % NRMSE of the true one."""
    t = np.arange(0.0, 2.0, DT)
    record = _record(model, t, command(t))
    identify.check(record, order, zeros)
    fit = identify.fit(record, order, zeros)
    assert _step_nrmse(fit, model) < 0.02
    assert fit.nrmse_holdout < 2 * NOISE  # the residual is the noise, not a misfit
    assert fit.dc_gain == pytest.approx(1.0, abs=0.01)
    np.testing.assert_allclose(np.sort_complex(fit.poles), np.sort_complex(control.poles(model)), rtol=0.1)
    np.testing.assert_allclose(np.sort_complex(fit.zeros), np.sort_complex(control.zeros(model)), rtol=0.1)


def test_the_lightly_damped_mode_is_found():
    """The 25 Hz, zeta 0.05 mode from a chirp record: frequency within 1 %, damping within 20 %."""
    t = np.arange(0.0, 2.0, DT)
    fit = identify.fit(_record(RESONANT, t, _chirp(t)), 4)
    mode = fit.poles[np.argmax(np.abs(fit.poles))]
    assert abs(mode) == pytest.approx(W25, rel=0.01)
    assert -mode.real / abs(mode) == pytest.approx(0.05, rel=0.2)


def test_the_fit_agrees_with_python_control_and_the_snippet_loads():
    """The fit's own simulation equals python-control's of the written model, which loads as plant.slow / slow_y."""
    t = np.arange(0.0, 2.0, DT)
    record = _record(RESONANT, t, _staircase(t))
    fit = identify.fit(record, 4)
    model = control.zpk(fit.zeros, fit.poles, fit.gain)
    again = fit.offset + control.forced_response(model, t, record.command - record.command[0]).outputs
    np.testing.assert_allclose(fit.fitted, again, atol=1e-9 * np.ptp(record.position))
    for axis, key in (("x", "slow"), ("y", "slow_y")):
        cfg = load_config(yaml.safe_load(identify.snippet(fit, "sim.csv", axis)))
        loaded = getattr(cfg.plant, key)
        assert loaded.form == "zeros_poles_gain" and loaded.order == 4
        np.testing.assert_allclose(np.sort_complex(control.poles(slow_stage(loaded))), np.sort_complex(fit.poles), rtol=1e-9)
        assert control.dcgain(slow_stage(loaded))[0] == pytest.approx(1.0, abs=1e-9)  # normalised


@pytest.mark.slow
def test_cli_writes_a_loadable_config_and_a_figure(tmp_path, capsys):
    t = np.arange(0.0, 2.0, DT)
    data = _write(tmp_path / "response.csv", _record(RESONANT, t, _staircase(t)))
    out = tmp_path / "fit" / "plant.yaml"
    assert main(["identify", "--data", str(data), "--order", "4", "--out", str(out)]) == 0
    assert "held out" in capsys.readouterr().out
    cfg = load_config(out)
    assert cfg.plant.slow.order == 4 and cfg.plant.slow_y is None
    png = out.with_suffix(".png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_a_fit_that_does_not_explain_the_held_out_part_is_refused(tmp_path):
    """A drift that starts in the held-out part: the fit is good where fitted, bad where held out."""
    t = np.arange(0.0, 2.0, DT)
    record = _record(SERVO, t, _staircase(t), noise=0.002)
    drifted = identify.Record(record.path, t, record.command, record.position + 0.05 * np.clip(t - 1.5, 0, None))
    with pytest.raises(identify.InputError, match=r"sim\.csv: an order-2 model .* column 'position' \(held-out NRMSE"):
        identify.fit(drifted, 2)


def _bad(tmp_path, name):
    """A bad record (or options) and the words the one-line error must contain."""
    t = np.arange(0.0, 2.0, DT)
    good = _record(SERVO, t, _staircase(t))
    path = tmp_path / f"{name}.csv"
    args = ["--order", "2"]
    if name == "too_short":
        _write(path, identify.Record("", t[:60], good.command[:60], good.position[:60]))
        words = "column 't': 60 samples, too short"
    elif name == "too_noisy":
        _write(path, _record(SERVO, t, _staircase(t), noise=0.3))
        words = "column 'position': too noisy"
    elif name == "constant_command":
        _write(path, identify.Record("", t, np.full(t.size, 0.1), 0.1 + 1e-5 * np.sin(t)))
        words = "column 'command': constant"
    elif name == "late_step":
        _write(path, _record(SERVO, t, 0.1 + 0.01 * (t >= 1.8)))
        words = "column 'command': constant before the held-out part"
    elif name == "still_position":
        _write(path, identify.Record("", t, good.command, np.full(t.size, 0.1)))
        words = "column 'position': does not move"
    elif name == "uneven_t":
        _write(path, identify.Record("", t * (1 + 0.1 * t), good.command, good.position))
        words = "column 't': not uniformly sampled"
    elif name == "decreasing_t":
        _write(path, identify.Record("", t[::-1], good.command, good.position))
        words = "column 't': must be strictly increasing"
    elif name == "missing_column":
        path.write_text("t,command\n0,1\n")
        words = "no column 'position'"
    elif name == "not_a_number":
        path.write_text("t,command,position\n0,0.1,0.1\n0.001,abc,0.1\n")
        words = "line 3, column 'command': not a number"
    elif name == "no_file":
        path = tmp_path / "absent.csv"
        words = "no such file"
    elif name in ("order_1", "order_9", "zeros_too_many", "holdout_1"):
        _write(path, good)
        args, words = {
            "order_1": (["--order", "1"], "--order: must be 2..8"),
            "order_9": (["--order", "9"], "--order: must be 2..8"),
            "zeros_too_many": (["--order", "3", "--zeros", "2"], "--zeros: must be 0..1"),
            "holdout_1": (["--order", "2", "--holdout", "1"], "--holdout: must be in (0, 1)"),
        }[name]
    return path, args, words


@pytest.mark.parametrize(
    "name",
    ["too_short", "too_noisy", "constant_command", "late_step", "still_position", "uneven_t", "decreasing_t",
     "missing_column", "not_a_number", "no_file", "order_1", "order_9", "zeros_too_many", "holdout_1"],
)  # fmt: skip
def test_bad_records_get_one_line_and_nothing_written(tmp_path, capsys, name):
    data, args, words = _bad(tmp_path, name)
    out = tmp_path / "out" / "plant.yaml"
    assert main(["identify", "--data", str(data), *args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and words in err, err
    if not name.startswith(("order", "zeros", "holdout")):
        assert str(data) in err  # names the file
    assert not out.exists() and not out.with_suffix(".png").exists()


def test_an_unwritable_output_is_refused_before_the_fit(tmp_path, capsys):
    t = np.arange(0.0, 2.0, DT)
    data = _write(tmp_path / "response.csv", _record(SERVO, t, _staircase(t)))
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["identify", "--data", str(data), "--order", "2", "--out", str(blocker / "plant.yaml")]) == 2
    assert "cannot create output folder" in capsys.readouterr().err


@pytest.mark.slow
def test_the_shipped_example_record_gives_back_the_example_model(tmp_path):
    """config/examples/resonant_stage_response.csv (scripts/example_record.py) fitted at order 4: the x axis back."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    out = tmp_path / "plant.yaml"
    assert main(["identify", "--data", str(root / "config/examples/resonant_stage_response.csv"), "--order", "4",
                 "--out", str(out)]) == 0  # fmt: skip
    fitted = slow_stage(load_config(out).plant.slow)[0, 0]
    true = slow_stage(load_config(root / "config/examples/resonant_stage.yaml").plant.slow)[0, 0]
    t = np.arange(0.0, 1.5, DT)
    assert identify.nrmse(control.step_response(fitted, t).outputs, control.step_response(true, t).outputs) < 0.02
    poles = control.poles(fitted)
    mode = poles[np.argmax(np.abs(poles))]
    assert abs(mode) == pytest.approx(W25, rel=0.01)
