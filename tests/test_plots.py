"""The figures: scaled to what they show, coloured by controller, named by pattern and controller."""

from __future__ import annotations

import numpy as np
import pytest

from dualstage import palette, plots


@pytest.fixture
def run(ecg_run):
    return ecg_run


@pytest.fixture
def drawn(monkeypatch):
    """The figures drawn, instead of saved."""
    figures = []
    monkeypatch.setattr(plots, "save", lambda fig, path: figures.append(fig) or path)
    return figures


def test_fig10_is_scaled_to_the_bars(run, drawn, tmp_path):
    plots.fig10_machined(run, tmp_path / "f.png")
    bars = drawn[0].axes[1]
    top = max(p.get_height() for p in bars.patches)
    assert top < run.info["M"] / 2  # the case of the issue: bars far below M
    assert bars.get_ylim()[1] <= 1.3 * top  # the bars fill the panel


def test_figure_names_say_pattern_and_controller(run, cfg, small_pattern, small_reference, drawn, tmp_path):
    paths = plots.run_figures(run, tmp_path) + plots.reference_figures(small_pattern, small_reference, cfg, tmp_path, "small")
    assert all(p.stem.endswith("_small_ecg") for p in paths[:5])
    assert all(p.stem.endswith("_small") for p in paths[5:])


def test_fig1_draws_the_reference_over_the_pattern(run, cfg, small_pattern, small_reference, drawn, tmp_path):
    plots.fig1_pattern(small_pattern, small_reference, cfg, tmp_path / "f.png")
    pattern_line, reference_line = drawn[0].axes[0].lines[:2]
    assert reference_line.get_zorder() > pattern_line.get_zorder()
    assert reference_line.get_linewidth() > 3 * pattern_line.get_linewidth()


def test_controller_colour_in_fig6(run, drawn, tmp_path):
    plots.fig6_response_2d(run, tmp_path / "f.png")
    stage = drawn[0].axes[0].lines[1]
    assert stage.get_color() == palette.colour("ecg")
    np.testing.assert_allclose(stage.get_xdata(), run.samples["yx"])
