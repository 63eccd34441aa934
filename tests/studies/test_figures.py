"""Figure helpers shared by the study kinds (saddlectl.studies.figures)."""

import numpy as np
import pytest
from matplotlib.contour import ContourSet

from saddlectl.studies.figures import level_line, new_figure


def _contours(ax):
    return [a for a in ax.get_children() if isinstance(a, ContourSet)]


@pytest.mark.parametrize(("values", "level", "drawn"), [
    (np.array([[0.5, 2.0, 3.0], [0.2, 0.9, 4.0]]), 1.0, True),  # crossed
    (np.array([[False, True, True], [False, False, True]]), 0.5, True),  # a stable region's edge
    (np.array([[np.nan, 2.0, 3.0], [1.5, np.nan, 4.0]]), 1.0, False),  # all finite values above
    (np.array([[0.5, 1.0, 3.0], [0.2, 0.9, 4.0]]), 4.0, False),  # the level is the largest value
    (np.full((2, 3), np.nan), 1.0, False),  # every point failed: no line and no warning
])
def test_level_line_is_drawn_only_where_the_map_crosses_the_level(values, level, drawn):
    _, ax = new_figure(figsize=(3, 2))
    assert level_line(ax, [1.0, 2.0, 3.0], [0.1, 1.0], values, level, colors="k") is drawn
    contours = _contours(ax)
    assert len(contours) == int(drawn)
    if drawn:
        np.testing.assert_array_equal(contours[0].levels, [level])


def test_level_line_needs_two_points_along_each_axis():
    _, ax = new_figure(figsize=(3, 2))
    assert not level_line(ax, [1.0, 2.0, 3.0], [0.1], np.array([[0.5, 2.0, 3.0]]), 1.0)
    assert not _contours(ax)
