"""Choosing among designs by occupation (saddlectl.control.occupation_designs)."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from saddlectl import load_model
from saddlectl.control.occupation_designs import (
    GridColumn,
    OccupationGrid,
    Region,
    axis_efficiencies,
    column_occupations,
    design_names,
    grid_point_setup,
    lowest_occupations,
    lowest_point,
    lowest_total_design,
    point_occupations,
    region_below,
)
from saddlectl.errors import ConfigError

MODELS = Path(__file__).resolve().parents[2] / "models"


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


@pytest.fixture(scope="module")
def uhv():
    model = load_model(MODELS / "paper_feedback.yaml", overrides={"gas.pressure": "1e-9 mbar"})
    omega = 1.5 * model.omega_c_closed_form()
    return model, omega, 12 * omega / math.pi


def test_grid_point_setup_sets_pressure_and_efficiencies():
    data = yaml.safe_load((MODELS / "paper_feedback.yaml").read_text())
    setup = grid_point_setup(data, pressure_Pa=2e-5, efficiencies=(0.1, 0.2, 0.3))
    assert setup.gas.pressure == 2e-5
    assert setup.detection.efficiency.as_tuple() == (0.1, 0.2, 0.3)
    with pytest.raises(ConfigError, match=r"detection\.efficiency\.y"):
        grid_point_setup(data, pressure_Pa=2e-5, efficiencies=(0.1, 2.0, 0.3))


def test_column_is_the_point_occupations_of_each_efficiency(uhv):
    """Each point of a column is point_occupations of its setup; a bad point fails alone."""
    model, omega, fs = uhv
    names = ("periodic/occupation/0.001",)
    p = model.setup.gas.pressure
    column = column_occupations(GridColumn(json.dumps(model.setup.model_dump(mode="json")), omega,
                                           fs, p, ((0.5, 0.5, 0.5), (0.5, 1.5, 0.5)), names))
    point = point_occupations(load_model(MODELS / "paper_feedback.yaml", overrides={
        "gas.pressure": p, "detection.efficiency": {"x": 0.5, "y": 0.5, "z": 0.5}}), omega, fs, names)
    np.testing.assert_array_equal(column.occupation[0], point.occupation)
    np.testing.assert_array_equal(column.floor[0], point.floor)
    np.testing.assert_array_equal(column.gas_heating, point.gas_heating)
    assert column.status[0] == "ok"
    assert column.status[1].startswith("failed: ConfigError: detection.efficiency.y")
    assert np.all(np.isnan(column.occupation[1])) and np.all(np.isnan(column.weak_floor[1]))
    record = column.as_record()
    assert record["status"] == list(column.status) and len(record["occupation"]) == 2


def test_grid_assembles_columns_and_snaps_points():
    names = ("a", "b")
    col = {"occupation": [[[0.2, 3.0, 0.9], [0.4, 0.1, 0.8]]], "floor": [[0.1, 0.05, 0.5]],
           "weak_floor": [[0.1, 0.1, 0.1]], "weak_parameter": [[0.01, 0.01, 0.01]],
           "gas_heating": [1.0, 2.0, 3.0], "status": ["ok"]}
    grid = OccupationGrid.from_columns([col, "failed: task Boom"], pressures_Pa=[1e-7, 1e-3],
                                       efficiencies=[0.5], names=names)
    assert grid.occupation.shape == (2, 1, 2, 3)
    assert grid.status.tolist() == [["ok"], ["failed: task Boom"]]
    assert np.all(np.isnan(grid.occupation[1])) and np.all(np.isnan(grid.gas_heating[1]))
    best, name = grid.lowest()
    np.testing.assert_array_equal(best[0, 0], [0.2, 0.1, 0.8])
    assert name[0, 0].tolist() == ["a", "b", "b"] and name[1, 0].tolist() == ["", "", ""]
    assert grid.lowest_total_design(0, 0) == "b" and grid.lowest_total_design(1, 0) == ""
    # nearest in log: 9e-6 Pa is nearer to 1e-7 (x 90) than to 1e-3 (x 111), 2e-5 the other way
    assert grid.nearest(9e-6, 0.9) == (0, 0) and grid.nearest(2e-5, 0.01) == (1, 0)


def test_grid_variables_make_a_dataset_over_its_coordinates():
    """The grid's variables and coordinates build a dataset whose minimum over the designs, best
    design and floors are the grid's per point and mode; a failed column stays NaN with its status."""
    import xarray as xr

    names = ("a", "b")
    col = {"occupation": [[[0.2, 3.0, 0.9], [0.4, 0.1, 0.8]], [[0.5, 0.6, 0.7], [np.nan] * 3]],
           "floor": [[0.1, 0.05, 0.5], [0.2, 0.1, 0.6]], "weak_floor": [[0.1] * 3, [0.3] * 3],
           "weak_parameter": [[0.01] * 3, [0.02] * 3], "gas_heating": [1.0, 2.0, 3.0],
           "status": ["ok", "failed: designs b: SolverError: x"]}
    grid = OccupationGrid.from_columns([col, "failed: task Boom"], pressures_Pa=[1e-7, 1e-3],
                                       efficiencies=[0.1, 1.0], names=names)
    ds = xr.Dataset(grid.variables(), coords=grid.coordinates())
    assert dict(ds.sizes) == {"pressure_Pa": 2, "efficiency": 2, "design": 2, "mode": 3}
    assert ds["gas_heating_rate_quanta_per_s"].attrs["units"] == "1/s"
    assert ds["pressure_Pa"].attrs["units"] == "Pa" and ds["design"].values.tolist() == ["a", "b"]
    at = ds.sel(pressure_Pa=1e-7, efficiency=0.1)
    np.testing.assert_array_equal(at["min_occupation"], [0.2, 0.1, 0.8])
    assert at["best_design"].values.tolist() == ["a", "b", "b"]
    at = ds.sel(pressure_Pa=1e-7, efficiency=1.0)  # design b failed there: a is the best
    np.testing.assert_array_equal(at["min_occupation"], [0.5, 0.6, 0.7])
    assert str(at["status"].values).startswith("failed: designs b")
    np.testing.assert_array_equal(ds["floor_occupation"].sel(pressure_Pa=1e-7), col["floor"])
    failed = ds.sel(pressure_Pa=1e-3)
    assert np.all(np.isnan(failed["min_occupation"])) and set(failed["status"].values) == {
        "failed: task Boom"}


def test_region_below_and_lowest_point():
    p, eta = np.array([1e-7, 1e-5, 1e-3]), np.array([0.01, 0.1, 1.0])
    values = np.array([[2.0, 0.5, 0.2],      # lowest pressure: below 1 from eta = 0.1
                       [3.0, 1.5, 0.7],      # middle: only at eta = 1
                       [9.0, np.nan, 4.0]])  # highest: never
    region = region_below(values, p, eta, target=1.0)
    assert region == Region(max_pressure_Pa=1e-5, efficiency_at_max_pressure=1.0,
                            min_efficiency=0.1, pressure_at_min_efficiency_Pa=1e-7,
                            grid_fraction=3 / 9)
    assert region_below(values, p, eta, target=0.1) is None
    assert lowest_point(values) == (0, 2)
    assert lowest_point(np.full((2, 2), np.nan)) is None
