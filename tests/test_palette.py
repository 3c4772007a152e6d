"""One colour per controller, whichever others are shown."""

from __future__ import annotations

from dualstage import palette


def test_builtin_controllers_have_fixed_distinct_colours():
    names = ["ecg", "mpc", "freqsplit", "freqsplit_fastest", "next_point", "hold", "ecg_track", "offline",
             "ecg_eq21_interval_end", "ecg_track_eq21_machined_by", "freqsplit_tuned"]
    colours = [palette.colour(n) for n in names]
    assert len(set(colours)) == len(names) and palette.PATTERN not in colours
    assert palette.colour("ecg") == "#1f77b4" and palette.colour("mpc") == "#d62728"


def test_another_controller_never_recolours_one_shown():
    """A user's controller gets a colour from its name alone (stable across runs), not from its position."""
    before = {n: palette.colour(n) for n in ("ecg", "mpc")}
    extra = palette.colour("my_baseline")
    assert extra == palette.colour("my_baseline") and extra in palette.SPARE
    assert {n: palette.colour(n) for n in ("ecg", "mpc")} == before
    assert palette.rgb("ecg") == (0x1F, 0x77, 0xB4)


def test_every_configured_controller_has_its_own_fixed_colour(cfg):
    """The comparison shows every configured controller at once: no two may share a colour."""
    colours = {name: palette.colour(name) for name in cfg.controllers}
    assert set(cfg.controllers) <= set(palette.FIXED)
    assert len(set(colours.values())) == len(colours)
