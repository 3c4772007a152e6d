"""Excellon drill files as patterns, checked against the real files' published hole counts and tool travel."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dualstage.errors import InputError
from dualstage.patterns import excellon, read_pattern_file

DATA = Path(__file__).resolve().parents[1] / "data" / "excellon"
LIME, A64, HACKRF = (DATA / f for f in ("limesdr-usb-1v4-roundholes.drl", "a64-olinuxino-revG-pth.drl", "hackrf-one.drl"))


def per_tool(drill):
    return [int((drill.tool == t).sum()) for t in range(len(drill.diameters))]


def test_limesdr_matches_the_cam_report():
    """Altium's drill report (LimeSDR-USB_1v4.DRR): hole counts per tool exactly, tool travel to 0.01 mm."""
    d = excellon.read_drill(LIME)
    assert d.unit == "mm" and d.hits == 2144 and d.slots == 0
    names = {0.2: "T1", 0.381: "T2", 0.75: "T3", 0.9: "T5", 0.9652: "T6", 1.25: "T7", 3.0: "T8", 1.0: "T9"}
    counts = {"T1": 2099, "T2": 5, "T3": 4, "T5": 8, "T6": 5, "T7": 5, "T8": 4, "T9": 14}
    travel_mm = {"T1": 3212.35, "T2": 3.47, "T3": 60.77, "T5": 16.75, "T6": 71.54, "T7": 20.02, "T8": 236.90, "T9": 245.23}
    for t, dia in enumerate(d.diameters):
        name = names[round(dia * 1e3, 4)]
        hits = d.points[d.tool == t] * 1e3
        assert len(hits) == counts[name]
        assert np.hypot(*np.diff(hits, axis=0).T).sum() == pytest.approx(travel_mm[name], abs=0.01)
    lo, hi = d.points.min(axis=0) * 1e3, d.points.max(axis=0) * 1e3
    np.testing.assert_allclose([lo[0], hi[0], lo[1], hi[1]], [0.725, 99.275, -0.1, 60.1], atol=1e-9)


def test_a64_inch_decimal_with_slots():
    d = excellon.read_drill(A64, slots="skip")
    assert d.unit == "inch" and d.hits == 1248 and d.slots == 13 and len(d.points) == 1248
    assert len(d.diameters) == 12  # T7 is used only for slots, which are skipped
    hits = per_tool(d)
    assert hits == [542, 31, 427, 5, 15, 140, 2, 63, 14, 2, 4, 3]
    lo, hi = d.points.min(axis=0) * 1e3, d.points.max(axis=0) * 1e3
    np.testing.assert_allclose([lo[0], hi[0]], [100.838, 189.357], atol=1e-3)
    drilled = excellon.read_drill(A64, slots="drill", slot_pitch=0.5)
    assert len(drilled.points) > 1248 + 2 * 13  # every slot is at least its two ends


def test_slot_is_a_row_of_overlapping_hits():
    d = excellon.read_drill(A64, slots="drill", slot_pitch=0.5)
    slot_points = d.points[1248:]
    gaps = np.hypot(*np.diff(slot_points, axis=0).T)
    tools = d.tool[1248:]
    same_slot = gaps < 2 * d.diameters[tools[1:]]
    assert np.all(gaps[same_slot] <= 0.5 * d.diameters[tools[1:]][same_slot] + 1e-12)


def test_hackrf_implied_format_and_duplicate_tools():
    """No format hint: 2.4 is the only reading that fits the 120 x 75 mm board; T1/T2 share a diameter."""
    d = excellon.read_drill(HACKRF)
    assert d.unit == "inch" and d.hits == 797 and len(d.diameters) == 14
    assert per_tool(d) == [2, 112, 14, 120, 122, 17, 252, 2, 10, 2, 4, 130, 4, 6]
    assert d.diameters[0] == d.diameters[1]
    extent = (d.points.max(axis=0) - d.points.min(axis=0)) * 1e3
    np.testing.assert_allclose(extent, [117.0, 71.399], atol=1e-3)


@pytest.mark.parametrize("path", [LIME, A64, HACKRF])
def test_placed_centred_and_reachable(cfg, path):
    points = read_pattern_file(path, cfg.reference_range)
    lo, hi = cfg.reference_range
    mid = (points.min(axis=0) + points.max(axis=0)) / 2
    np.testing.assert_allclose(mid, (lo + hi) / 2, atol=1e-12)
    assert points.min() >= lo and points.max() <= hi


def test_rotation_offset_and_order(cfg):
    raw = excellon.read_drill(LIME).points
    base = excellon.Params(path=str(LIME))
    turned = excellon.generate(excellon.Params(path=str(LIME), rotation_deg=90.0), cfg.reference_range, None)
    placed = excellon.generate(base, cfg.reference_range, None)
    d = lambda p: np.hypot(*(p[1:200] - p[0]).T)  # noqa: E731
    np.testing.assert_allclose(d(turned), d(placed), atol=1e-12)  # a rigid motion
    np.testing.assert_allclose(np.ptp(turned, axis=0), np.ptp(placed, axis=0)[::-1], atol=1e-12)
    shifted = excellon.generate(excellon.Params(path=str(LIME), offset=[0.05, 0.06]), cfg.reference_range, None)
    np.testing.assert_allclose(shifted, raw + [0.05, 0.06])
    nearest = excellon.generate(excellon.Params(path=str(LIME), order="nearest"), cfg.reference_range, None)
    assert sorted(map(tuple, nearest)) == sorted(map(tuple, placed))
    travel = lambda p: np.hypot(*np.diff(p, axis=0).T).sum()  # noqa: E731
    assert travel(nearest) < travel(placed)


@pytest.mark.parametrize(
    "content, match",
    [
        ("", "empty file"),
        ("hello world\n", "line 1: unknown or malformed command 'hello world'"),
        ("M48\nMETRIC\nT1C0.5\n%\nT1\nX1.0Y1.0\n", "line 6: the file ends after 'X1.0Y1.0' without the end-of-program code M30"),
        ("M48\nMETRIC\nT1C0.5\n%\nT1\nX1.0Y1.0\nX2.0Y-05", "line 7: coordinate 'X2.0Y-05' is cut mid-number"),
        ("M48\nMETRIC\nT1C0.5\n%\nT1\nX1.0Y1.0\nQ7\nM30\n", "line 7: unknown or malformed command 'Q7'"),
        ("M48\nMETRIC\nT1C0.5\n%\nT1\nM30\nX1.0Y1.0\n", "line 7: 'X1.0Y1.0' after the end of program M30"),
        ("M48\nMETRIC\nT1C0.5\n%\nT1\nXabcY1\nM30\n", "line 6"),
        ("M48\nT1C0.5\n%\nT1\nX1.0Y1.0\nM30\n", "unknown units"),
        ("M48\nMETRIC,TZ\n%\nM30\n", "no holes"),
    ],
    ids=["empty", "garbage", "no-end-code", "cut-mid-number", "unknown-command", "after-end", "bad-number", "no-units", "no-holes"],
)
def test_bad_drill_files(tmp_path, content, match):
    f = tmp_path / "bad.drl"
    f.write_text(content)
    with pytest.raises(InputError, match=match) as err:
        excellon.read_drill(f)
    assert str(f) in str(err.value) and "\n" not in str(err.value)


def test_board_larger_than_the_range(cfg):
    small_stage = (0.05, 0.12)  # 70 mm of range: the 98.55 mm LimeSDR does not fit
    with pytest.raises(InputError, match="the board's holes span 98.5 x 60.2 mm, more than the reachable range 70.0 mm"):
        excellon.generate(excellon.Params(path=str(LIME)), small_stage, None)


def test_unknown_pattern_file_type(tmp_path, cfg):
    f = tmp_path / "board.gbr"
    f.write_text("G04*")
    with pytest.raises(InputError, match="unknown pattern file type '.gbr'"):
        read_pattern_file(f, cfg.reference_range)


@pytest.mark.parametrize("path", [LIME, A64, HACKRF], ids=lambda p: p.stem)
def test_a_truncated_board_is_never_machined(tmp_path, path):
    """Cut each real board at many random byte offsets: either refused (InputError, exit 2), or, cut after
    the end code, exactly the full board's holes."""
    data = path.read_bytes()
    full = excellon.read_drill(path)
    end = data.rindex(b"M30") + len(b"M30")
    rng = np.random.default_rng(13)
    cuts = sorted(set(rng.integers(1, len(data), 150).tolist()) | set(range(end - 6, len(data))) | {300})
    cut_file = tmp_path / path.name
    refused = 0
    for n in cuts:
        cut_file.write_bytes(data[:n])
        if n < end:
            with pytest.raises(InputError) as err:
                excellon.read_drill(cut_file)
            assert str(cut_file) in str(err.value) and "\n" not in str(err.value)
            refused += 1
        else:
            got = excellon.read_drill(cut_file)
            np.testing.assert_array_equal(got.points, full.points)
            np.testing.assert_array_equal(got.tool, full.tool)
    assert refused >= 100


def test_the_cut_from_the_issue_exits_2(tmp_path, capsys):
    """hackrf-one.drl cut to 300 bytes ends in the half-written coordinate Y-0567: exit 2, one line, no output."""
    from dualstage.cli import main

    cut = tmp_path / "hackrf-300.drl"
    cut.write_bytes(HACKRF.read_bytes()[:300])
    out = tmp_path / "p.csv"
    assert main(["pattern", "--from", str(cut), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "hackrf-300.drl: line" in err and "cut mid-number" in err
    assert not out.exists()
