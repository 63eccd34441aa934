"""The real lens against the paraxial model (saddlectl.stability.lens)."""

import math

import numpy as np
import pytest

from saddlectl.config.loading import validate_setup
from saddlectl.model import TrapModel
from saddlectl.stability.lens import LensPoint, lens_point, saddle_limit, setup_lens_window


def test_saddle_limit_interpolates_the_first_downward_crossing():
    f0s = [0.4, 0.6, 0.8, 1.0]
    assert saddle_limit(f0s, [2.0, 1.0, -1.0, 3.0]) == pytest.approx(0.7, rel=1e-12)
    # a NaN point is skipped: the crossing is between its neighbours
    assert saddle_limit(f0s, [2.0, np.nan, -2.0, -1.0]) == pytest.approx(0.6, rel=1e-12)
    assert saddle_limit(f0s, [1.0, 2.0, 3.0, 4.0]) == math.inf
    assert math.isnan(saddle_limit(f0s, [-1.0, -2.0, -3.0, -4.0]))
    assert math.isnan(saddle_limit(f0s, [np.nan] * 4))


def test_paraxial_focus_is_rigid_and_its_threshold_the_closed_form(table1):
    """The paraxial LG focus keeps its shape as it turns: the Floquet threshold is the closed form
    and no growth map is computed; omega_x^2 > 0 (anti-trapping: the saddle), y' and z trap."""
    point = lens_point(table1, omega_ratios=(0.9, 1.5))
    assert point.status == "ok" and table1.rigid
    stiffness = table1.focal_stiffness()
    assert point.omega_x2 == stiffness[0] > 0
    assert point.omega_rad_s[0] == pytest.approx(math.sqrt(stiffness[0]), rel=1e-15)
    assert point.omega_rad_s[1:] == pytest.approx(np.sqrt(stiffness[1:]), rel=1e-15)
    assert point.omega_c_floquet_rad_s == point.omega_c_rad_s == table1.omega_c_closed_form()
    assert point.z_eq_m == table1.z_eq_m and point.transmission == 1.0
    assert len(point.growth_per_s) == 2 and np.isnan(point.growth_per_s).all()


@pytest.mark.slow
def test_vectorial_linear_focus_has_a_floquet_threshold_near_the_average_shape(table1):
    """A vectorial focus in x polarisation behind NA 0.6 at f0 = 0.6 is not rigid: its Floquet
    threshold is computed and differs from the average shape's closed form by a few per cent
    at most; below it the growth rate is positive, well above it negative."""
    setup = validate_setup(table1.setup.model_dump(mode="json"), {
        "beam.focusing.model": "vectorial", "beam.focusing.filling_factor": 0.6,
        "beam.focusing.aperture": True, "laser.polarization": "x", "forces.scattering": False},
        notify=False)
    point = lens_point(TrapModel(setup), omega_ratios=(0.8, 2.0))
    assert point.status == "ok" and point.omega_x2 > 0
    assert 0 < point.transmission < 1
    assert point.omega_c_floquet_rad_s == pytest.approx(point.omega_c_rad_s, rel=0.1)
    assert point.growth_per_s[0] > 0 > point.growth_per_s[1]


def test_a_failed_point_is_nan_with_its_message():
    point = LensPoint.failed("beam.focusing.filling_factor: got 100", 3)
    assert point.status == "failed: beam.focusing.filling_factor: got 100"
    assert np.isnan([point.transmission, point.omega_x2, point.z_eq_m, point.omega_c_rad_s,
                     point.omega_c_floquet_rad_s, *point.omega_rad_s, *point.growth_per_s]).all()
    assert len(point.growth_per_s) == 3


@pytest.mark.slow
def test_window_of_the_table1_lens_behind_na_06(table1):
    """Issue 28's window at NA 0.6: an axial equilibrium above f0 ~ 0.61, a saddle below ~ 0.77."""
    setup = validate_setup(table1.setup.model_dump(mode="json"), {
        "beam.focusing.model": "vectorial", "beam.focusing.aperture": True,
        "laser.numerical_aperture": 0.6}, notify=False)
    window = setup_lens_window(setup)
    assert window.numerical_aperture == 0.6
    assert 0.55 < window.axial_equilibrium_filling_factor_min < 0.7 < window.saddle_filling_factor_max < 0.8
