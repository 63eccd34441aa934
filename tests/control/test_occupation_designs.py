"""Choosing among designs by occupation (saddlectl.control.occupation_designs)."""

import numpy as np

from saddlectl.control.occupation_designs import (
    axis_efficiencies,
    design_names,
    lowest_occupations,
    lowest_total_design,
)


def test_design_names_and_efficiencies():
    assert design_names(("periodic", "lti"), ("occupation",), (1e-3, 10.0)) == [
        "periodic/occupation/0.001", "periodic/occupation/10", "lti/occupation/0.001",
        "lti/occupation/10"]
    assert axis_efficiencies(0.3, (0.2, 0.4, 0.1), "equal") == (0.3, 0.3, 0.3)
    np.testing.assert_allclose(axis_efficiencies(0.3, (0.2, 0.4, 0.1), "scaled"), (0.15, 0.3, 0.075))


def test_lowest_per_mode_may_come_from_different_designs():
    occ = np.array([[[1.0, 5.0, np.nan], [2.0, 0.5, np.nan]],      # point 0: mode 3 fails in both
                    [[np.nan, np.nan, np.nan], [3.0, 3.0, 3.0]]])  # point 1: design a failed
    best, name = lowest_occupations(occ, ["a", "b"])
    np.testing.assert_array_equal(best, [[1.0, 0.5, np.nan], [3.0, 3.0, 3.0]])
    np.testing.assert_array_equal(name, [["a", "b", ""], ["b", "b", "b"]])


def test_lowest_total_needs_every_mode():
    occ = np.array([[0.1, 0.1, np.nan], [1.0, 1.0, 1.0], [0.5, 0.5, 0.5]])
    assert lowest_total_design(occ, ["a", "b", "c"]) == "c"
    assert lowest_total_design(np.full((2, 3), np.nan), ["a", "b"]) == ""
