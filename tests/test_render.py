"""Rendering of a recorded mission: figure structure, glyph orientation, animation frames."""

from __future__ import annotations

import numpy as np
import pytest

from usv_formation_env import make_config
from usv_formation_env.render import plots
from usv_formation_env.rollout import run_mission

pytest.importorskip("matplotlib")


@pytest.fixture(scope="module")
def record():
    return run_mission(make_config("paper2006", max_time=2.0), seed=0)


def test_hull_glyph_points_along_the_heading():
    # psi = 0 faces north (+y in the plot), psi = pi/2 faces east (+x).
    eta = np.array([[10.0, 20.0, 0.0], [10.0, 20.0, np.pi / 2]])
    glyphs = plots.hull_polygons(eta, length=4.0)
    assert glyphs.shape == (2, len(plots._HULL_OUTLINE), 2)
    np.testing.assert_allclose(glyphs[0, 0], [20.0, 12.0], atol=1e-12)
    np.testing.assert_allclose(glyphs[1, 0], [22.0, 10.0], atol=1e-12)


def test_snapshots_have_nine_equal_aspect_panels(record):
    fig = plots.plot_snapshots(record, label="paper2006")
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert len(panels) == 9
    assert all(ax.get_aspect() == 1.0 for ax in panels), "NED plots need equal aspect"
    steps = plots.default_snapshot_steps(record)
    assert steps[0] == 0 and steps[-1] == len(record.time) - 1


def test_error_figures_label_units(record):
    for make in (plots.plot_obstacle_error, plots.plot_barycenter_error, plots.plot_formation_error):
        (ax,) = make(record).axes
        assert "(m)" in ax.get_ylabel() and "(s)" in ax.get_xlabel()
        assert ax.get_title().startswith("Fig. ")


def test_paths_figure_draws_one_line_per_vessel(record):
    (ax,) = plots.plot_paths(record).axes
    n = record.eta.shape[2]
    assert len(ax.get_lines()) >= n + 1  # vessels, barycenter (and the desired path)
    assert ax.get_xlabel() == "east (m)" and ax.get_ylabel() == "north (m)"


def test_animation_writes_the_requested_frames(record, tmp_path):
    image = pytest.importorskip("PIL.Image")
    path = plots.animate_mission(record, tmp_path / "m.gif", frames=8, dpi=40)
    with image.open(path) as gif:
        assert gif.n_frames == 8
