from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

from dualstage.config import expand_dotted, load_config, schema
from dualstage.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def test_paper_parameters(cfg):
    """Sec. V of the paper, in SI units."""
    assert cfg.timing.Ts == pytest.approx(0.0356)
    assert (cfg.timing.M, cfg.timing.N, cfg.governor.nbar) == (500, 3, 40)
    assert cfg.timing.Tp == pytest.approx(0.0356 / 3)
    assert cfg.timing.Tf == pytest.approx(0.0356 / 500)
    assert (cfg.governor.Q, cfg.governor.R) == (1.0, 0.01)
    assert cfg.limits.position == (0.0, 0.25)
    assert cfg.limits.velocity == (-0.1, 0.1)
    assert cfg.limits.acceleration == (-10.0, 10.0)
    assert cfg.stroke.delta == 0.025
    assert 0 < cfg.stroke.eps < cfg.stroke.delta


def test_frozen(cfg):
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.stroke.delta = 1.0
    with pytest.raises(TypeError):
        cfg.patterns["new"] = None


def test_every_parameter_has_a_comment():
    """Each value of the model sections of config.yaml carries a comment citing its source."""
    section = None
    for line in (ROOT / "config" / "config.yaml").read_text().splitlines():
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        if not line.startswith(" "):
            section = line.split(":")[0]
        code = line.split("#")[0]
        has_value = ":" in code and code.split(":", 1)[1].strip()
        if section in {"timing", "limits", "stroke", "plant", "governor", "sets", "tolerances"} and has_value:
            assert "#" in line, f"no comment on: {line!r}"


def test_workflow_schema_is_the_package_schema():
    wf = yaml.safe_load((ROOT / "workflow" / "schemas" / "config.schema.yaml").read_text())
    assert wf == schema()


def test_dotted_overrides():
    assert expand_dotted({"a.b.c": 1, "a.d": 2}) == {"a": {"b": {"c": 1}, "d": 2}}
    cfg = load_config(overrides={"stroke.delta": 0.02, "governor.nbar": 10})
    assert cfg.stroke.delta == 0.02 and cfg.governor.nbar == 10
    assert cfg.limits.position == (0.0, 0.25)  # the rest comes from the default


def test_partial_file_merges_over_default(tmp_path):
    f = tmp_path / "c.yaml"
    f.write_text("timing: {M: 250}\n")
    cfg = load_config(f)
    assert cfg.timing.M == 250 and cfg.timing.N == 3


@pytest.mark.parametrize(
    "override, key",
    [
        ({"stroke.delta": 0}, "stroke.delta"),
        ({"stroke.eps": 0.03}, "stroke.eps"),
        ({"limits.velocity": [0.1, -0.1]}, "limits.velocity"),
        ({"limits.velocity": [0.0, 0.1]}, "limits.velocity"),
        ({"limits.position": [0.0]}, "limits.position"),
        ({"timing.M": 0}, "timing.M"),
        ({"timing.Ts": -1.0}, "timing.Ts"),
        ({"governor.nbar": 0}, "governor.nbar"),
        ({"governor.nbar": "forty"}, "governor.nbar"),
        ({"sets.intersample": "sometimes"}, "sets.intersample"),
        ({"sets.intersample_points": 1}, "sets.intersample_points"),  # the hull needs a tangent vertex
        ({"plant.slow.damping": -0.1}, "plant.slow.damping"),
        ({"tolerances.stroke_box_margin": 0.001}, "tolerances.stroke_box_margin"),
        ({"typo": 1}, "<top level>"),
        ({"default_pattern": "nope"}, "default_pattern"),
        ({"patterns.paper_like.n_points": 1}, "patterns.paper_like.n_points"),
        ({"patterns.paper_like.colour": "red"}, "patterns.paper_like.colour"),
        ({"patterns.mine": {"family": "hexagon"}}, "patterns.mine.family"),
    ],
)
def test_bad_values_name_the_key(override, key):
    with pytest.raises(ConfigError) as err:
        load_config(overrides=override)
    msg = str(err.value)
    assert f"'{key}'" in msg and "\n" not in msg


def test_unreadable_config_file(tmp_path):
    with pytest.raises(ConfigError, match="no such configuration file"):
        load_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("timing: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(bad)


def test_a_file_naming_another_slow_model_replaces_the_default_one(tmp_path):
    """plant.slow with another model does not mix with the default's natural_frequency_hz and damping."""
    f = tmp_path / "c.yaml"
    f.write_text("plant:\n  slow: {model: transfer_function, num: [100.0], den: [1.0, 14.0, 100.0]}\n")
    cfg = load_config(f)
    assert cfg.plant.slow.form == "transfer_function" and cfg.plant.slow.order == 2
    assert cfg.plant.fast == load_config().plant.fast  # the rest of plant still merges
    # without model, the keys are read as the default second_order's, and the mix is refused by name
    f.write_text("plant:\n  slow: {num: [100.0], den: [1.0, 14.0, 100.0]}\n")
    with pytest.raises(ConfigError, match=r"'plant\.slow\.num': not a key of model second_order.*set plant\.slow\.model"):
        load_config(f)
    # a dotted override of one default key still merges
    assert load_config(overrides={"plant.slow.damping": 0.5}).plant.slow.natural_frequency_hz == 4.0


def test_shipped_resonant_stage_example_loads():
    """config/examples/resonant_stage.yaml: a 4th-order x axis with a 25 Hz, zeta 0.05 mode; a 6 Hz y axis."""
    import numpy as np

    from dualstage.config import SlowStage
    from dualstage.plant import dc_gain, slow_stage

    cfg = load_config(Path(__file__).resolve().parents[1] / "config" / "examples" / "resonant_stage.yaml")
    x = slow_stage(cfg.plant.slow_axis(0))
    assert x.nstates == 4 and cfg.plant.slow.notes == ()  # minimal, DC gain 1 as typed
    np.testing.assert_allclose(dc_gain(x), [1.0, 0.0, 0.0], atol=1e-9)
    poles = np.linalg.eigvals(x.A)
    mode = poles[np.argmax(np.abs(poles))]
    assert abs(mode) / (2 * np.pi) == pytest.approx(25.0, rel=1e-9) and -mode.real / abs(mode) == pytest.approx(0.05, rel=1e-9)
    assert cfg.plant.slow_axis(1) == SlowStage(6.0, 0.7)


@pytest.mark.parametrize("source", [None, Path(__file__).resolve().parents[1] / "config" / "examples" / "resonant_stage.yaml"])
def test_to_dict_is_derived_from_the_dataclasses_and_loads_back(source):
    """What is recorded (run.json, set params, signatures) reads back as the same configuration."""
    cfg = load_config(source)
    data = cfg.to_dict()
    assert load_config(data) == cfg
    assert load_config(yaml.safe_load(yaml.safe_dump(data))) == cfg  # as the workflow's effective config file


def test_a_replaced_variant_records_its_own_values(cfg):
    """dataclasses.replace gives a configuration that records, and reloads as, its own values."""
    variant = dataclasses.replace(cfg, stroke=dataclasses.replace(cfg.stroke, delta=0.02), governor=dataclasses.replace(cfg.governor, nbar=7))
    data = variant.to_dict()
    assert data["stroke"]["delta"] == 0.02 and data["governor"]["nbar"] == 7
    assert load_config(data) == variant


def test_derived_quantities(cfg):
    assert cfg.stroke.half_width == pytest.approx(cfg.stroke.delta - cfg.stroke.eps)
    assert cfg.box_half_width == pytest.approx(cfg.stroke.delta - cfg.tolerances.stroke_box_margin)
    assert cfg.stroke.half_width < cfg.box_half_width  # the reference's tube lies strictly inside the stroke boxes
