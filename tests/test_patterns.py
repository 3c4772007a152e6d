from __future__ import annotations

import numpy as np
import pytest

from dualstage.errors import ConfigError, InputError
from dualstage.patterns import FAMILIES, check_reachable, make_pattern, read_csv, validate_params, write_csv


def generate(cfg, name, **changes):
    spec = cfg.patterns[name]
    params = validate_params(name, {"family": spec.family, **spec.params, **changes})
    return make_pattern(name, spec.family, params, cfg.reference_range)


@pytest.mark.parametrize("name", ["paper_like", "pcb", "spiral", "raster"])
def test_seeded_and_in_range(cfg, name):
    a, b = generate(cfg, name), generate(cfg, name)
    np.testing.assert_array_equal(a, b)
    assert a.ndim == 2 and a.shape[1] == 2 and len(a) >= 1000
    margin = cfg.patterns[name].params["margin"]
    lo, hi = cfg.reference_range
    assert a.min() >= lo + margin - 1e-15 and a.max() <= hi - margin + 1e-15
    # the pattern spans far more than the stroke, so the slow stage must travel
    assert np.ptp(a, axis=0).min() > 4 * cfg.stroke.delta


@pytest.mark.parametrize("name", ["paper_like", "pcb", "spiral"])
def test_seed_changes_pattern(cfg, name):
    assert not np.array_equal(generate(cfg, name, seed=1), generate(cfg, name, seed=2))


def test_paper_like_varies_rapidly_within_a_few_delta(cfg):
    """Consecutive points jump by a sizeable part of the stroke, but stay within a band of a few delta."""
    p = generate(cfg, "paper_like")
    step = np.abs(np.diff(p, axis=0))
    delta = cfg.stroke.delta
    assert 0.2 * delta < np.median(step) < 2 * delta
    assert step.max() < 3 * delta


def test_family_registry_has_params():
    for module in FAMILIES.values():
        assert hasattr(module, "Params") and hasattr(module, "generate")


def test_margin_too_large(cfg):
    with pytest.raises(ConfigError, match=r"'patterns.spiral.margin'"):
        generate(cfg, "spiral", margin=0.2)


def test_csv_round_trip(tmp_path):
    pts = np.random.default_rng(0).uniform(0.01, 0.2, (50, 2))
    f = tmp_path / "p.csv"
    write_csv(f, pts)
    np.testing.assert_allclose(read_csv(f), pts, rtol=5e-12, atol=0)  # 12 significant digits: half a unit in the 12th


def test_csv_without_float_noise(tmp_path):
    """0.1 + 0.07453 is 0.17453000000000002 in binary; the file says 0.17453."""
    f = tmp_path / "p.csv"
    write_csv(f, np.array([[0.1 + 0.07453, 0.2]]))
    assert f.read_text() == "x,y\n0.17453,0.2\n"


def test_csv_other_columns_and_order(tmp_path):
    f = tmp_path / "p.csv"
    f.write_text("id,Y,x,tool\n1,0.2,0.1,T1\n2,0.21,0.11,T2\n")
    np.testing.assert_array_equal(read_csv(f), [[0.1, 0.2], [0.11, 0.21]])


@pytest.mark.parametrize(
    "text, match",
    [
        ("", "empty file"),
        ("x,y\n", "no data rows"),
        ("x,z\n0.1,0.1\n", "line 1: missing column 'y'"),
        ("a,b\n", "missing column 'x'"),
        ("x,y\n0.1,0.1\n0.1,abc\n", "line 3: column y is not a number"),
        ("x,y\n0.1\n", "line 2: column y is not a number"),
        ("x,y\nnan,0.1\n", "line 2: column x is nan"),
        ("x,y\n0.1,inf\n", "line 2: column y is inf"),
        ("x,y\n0.1,-Infinity\n", "line 2: column y is -Infinity"),
    ],
)
def test_csv_bad_input(tmp_path, text, match):
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(InputError, match=match) as err:
        read_csv(f)
    assert str(f) in str(err.value) and "\n" not in str(err.value)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such pattern file"):
        read_csv(tmp_path / "nope.csv")


def test_out_of_range(cfg):
    pts = np.array([[0.1, 0.1], [0.1, 0.3], [0.26, 0.1]])
    with pytest.raises(InputError, match=r"f.csv: point 1 .* outside the reachable range .* \(2 such points\)"):
        check_reachable(pts, cfg.reference_range, "f.csv")
