"""Stability maps: grid parameters, dataset layout, reference boundaries, per-point status, Monte Carlo."""

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from saddlectl.config.loading import validate
from saddlectl.errors import ConfigError
from saddlectl.stability.lab_frame import lab_floquet
from saddlectl.studies import map_tasks as maps
from saddlectl.studies.kinds import stability_map
from saddlectl.studies.registry import StudyContext, get_kind

MBAR = 100.0  # Pa


def run_map(model, **params):
    kind = get_kind("stability_map")
    p = validate(kind.params_model, params, prefix="params.")
    return kind.compute(model, p, StudyContext(seed=0, show_progress=False))


def test_dataset_has_the_documented_variables_dims_and_units(table1):
    ds = run_map(table1, x={"param": "beam.ellipticity", "values": [0.0, 0.2]},
                 y={"param": "omega_ratio", "values": [0.92, 1.5]})
    assert ds["stable"].dims == ("beam_ellipticity", "omega_ratio")
    for name in ("max_abs_multiplier", "growth_rate_per_s", "stable", "period_s", "omega_rad_s",
                 "frame", "status", "omega_c_closed_form_rad_s", "omega_c_linearised_rad_s"):
        assert "units" in ds[name].attrs, name
    assert ds["growth_rate_per_s"].attrs["units"] == "1/s"
    assert ds["beam_ellipticity"].attrs == {"units": "1", "parameter": "beam.ellipticity",
                                            "scale": "linear"}
    assert (ds["status"] == "ok").all()
    assert ds["stable"].values.tolist() == [[True, True], [False, True]]
    oc = table1.omega_c_closed_form()
    for e in (0.0, 0.2):
        for r in (0.92, 1.5):
            direct = lab_floquet(table1, r * oc, ellipticity=e)
            point = ds.sel(beam_ellipticity=e, omega_ratio=r)
            assert float(point["growth_rate_per_s"]) == pytest.approx(direct.growth_rate_per_s,
                                                                       rel=1e-9)
            assert float(point["max_abs_multiplier"]) == pytest.approx(
                math.exp(direct.growth_rate_per_s * math.pi / (r * oc)), rel=1e-9)
            assert float(point["period_s"]) == pytest.approx(math.pi / (r * oc), rel=1e-14)
    # the reference (closed form) does not depend on the ellipticity
    assert_allclose(ds["omega_c_closed_form_rad_s"], oc, rtol=1e-14)
    assert ds["ideal_trap"].values.tolist() == [True, False]


def test_pressure_boundary_follows_the_rotating_frame_linearisation(table1):
    ratios = np.linspace(0.85, 1.05, 41)
    ds = run_map(table1, x={"param": "gas.pressure", "values": ["1e-6 mbar", "100 mbar"]},
                 y={"param": "omega_ratio", "values": ratios.tolist()})
    assert_allclose(ds["gas_pressure"], [1e-6 * MBAR, 100 * MBAR], rtol=1e-12)
    assert ds["gas_pressure"].attrs["units"] == "Pa"
    oc = table1.omega_c_closed_form()
    step = ratios[1] - ratios[0]
    for k in range(2):
        stable = ds["stable"].isel(gas_pressure=k).values
        lowest = ratios[np.argmax(stable)]
        assert stable[np.argmax(stable):].all()  # one boundary, stable above it
        boundary = float(ds["omega_c_linearised_rad_s"][k]) / oc
        assert lowest - step <= boundary <= lowest
    # heavier damping lowers the closed-form Omega_c (paper Eq. stability_criteria)
    closed = ds["omega_c_closed_form_rad_s"].values
    assert closed[1] < closed[0] < 1.001 * oc


def test_log_grid_with_units():
    axis = stability_map.AxisParams(param="gas.pressure", start="1e-6 mbar", stop="100 mbar", num=9,
                                    scale="log").axis()
    assert axis.units == "Pa" and axis.dim == "gas_pressure"
    assert_allclose(axis.values, np.geomspace(1e-4, 1e4, 9), rtol=1e-12)
    freq = stability_map.AxisParams(param="modulation.rotation_frequency", start="50 kHz",
                                    stop="1.5 MHz", num=3).axis()
    assert freq.units == "Hz" and freq.values == pytest.approx((5e4, 7.75e5, 1.5e6))


@pytest.mark.parametrize(("params", "message"), [
    ({"x": {"param": "gas.pressur", "values": [1]}, "y": {"param": "omega_ratio", "values": [1]}},
     r"params\.x: .*gas\.pressur: unknown key; allowed keys here: pressure"),
    ({"x": {"param": "gas.species", "values": [1]}, "y": {"param": "omega_ratio", "values": [1]}},
     r"gas\.species: not a numeric setup value"),
    ({"x": {"param": "omega", "values": [1]}, "y": {"param": "omega_ratio", "values": [1]}},
     r"at most one axis can be a rotation rate"),
    ({"x": {"param": "gas.pressure", "values": [1]}, "y": {"param": "gas.pressure", "values": [2]}},
     r"sweep the same parameter"),
    ({"x": {"param": "gas.pressure", "start": 0, "stop": 1, "scale": "log"},
      "y": {"param": "omega_ratio", "values": [1]}}, r"a log grid needs positive ends"),
    ({"x": {"param": "gas.pressure", "start": "1 kg", "stop": 1},
      "y": {"param": "omega_ratio", "values": [1]}}, r"start: '1 kg' has dimension \[mass\]"),
    ({"x": {"param": "gas.pressure", "values": [1]}, "y": {"param": "omega_ratio", "start": 1}},
     r"give start and stop"),
    ({"x": {"param": "gas.pressure", "values": [1]}, "y": {"param": "omega_ratio", "values": [1]},
      "bogus": 1}, r"params\.bogus: unknown key"),
])
def test_bad_map_parameters_are_one_line_config_errors(params, message):
    with pytest.raises(ConfigError, match=message) as info:
        validate(get_kind("stability_map").params_model, params, prefix="params.")
    assert "\n" not in str(info.value)


def test_a_bad_point_gets_a_status_and_the_rest_of_the_map_is_computed(table1):
    ds = run_map(table1, x={"param": "gas.pressure", "values": [-1.0, 1000.0]},
                 y={"param": "omega_ratio", "values": [1.5]})
    status = ds["status"].values[:, 0].tolist()
    assert status[0].startswith("failed: gas.pressure: got -1 (SI), expected a value >= 1e-15")
    assert status[1] == "ok"
    assert np.isnan(ds["growth_rate_per_s"].values[0, 0]) and not ds["stable"].values[0, 0]
    assert bool(ds["stable"].values[1, 0])
    summary = get_kind("stability_map").summarize(ds)
    assert summary["n_failed"] == 1 and summary["first_failure"].startswith("failed: gas.pressure")


@pytest.mark.parametrize(("key", "value"), [("modulation.power_depth", 0.1),
                                            ("beam.ellipticity", 0.1)])
def test_power_modulation_and_ellipticity_run_in_the_monte_carlo_check(table1, key, value):
    grid = maps.MapGrid(table1.setup.model_dump_json(), key, "modulation.power_frequency", 1.0, 1e6)
    out = maps.map_monte_carlo(maps.MapPoint(grid, value, 1e5, seed=1, n_particles=2, duration_s=1e-6,
                                             dt_s=1e-8, plant="full"))
    assert out == {"survival_fraction": 1.0, "center_fraction": out["center_fraction"],
                   "status": "ok"}
    assert 0.0 <= out["center_fraction"] <= 1.0


@pytest.mark.slow
def test_monte_carlo_survival_agrees_with_floquet(table1):
    """Nonlinear stochastic simulator on the sub-grid: escapes where Floquet says unstable."""
    ds = run_map(table1, x={"param": "beam.ellipticity", "values": [0.0]},
                 y={"param": "omega_ratio", "values": [0.5, 1.0, 1.5]},
                 monte_carlo={"enabled": True, "n_x": 1, "n_y": 2, "n_particles": 4,
                              "duration_s": 50e-6, "dt_s": 10e-9})
    assert ds["mc_survival_fraction"].dims == ("beam_ellipticity_mc", "omega_ratio_mc")
    assert ds["omega_ratio_mc"].values.tolist() == [0.5, 1.5]
    assert ds["mc_status"].values.ravel().tolist() == ["ok", "ok"]
    assert ds["mc_survival_fraction"].values.ravel().tolist() == [0.0, 1.0]
    # centred (within 0.1 w0): none where unstable, and never more than survive; with 4 thermal
    # particles after 50 us an exact count would be a statistical claim without a stated sigma
    centre = ds["mc_center_fraction"].values.ravel()
    assert centre[0] == 0.0 and 0.0 < centre[1] <= 1.0
    summary = get_kind("stability_map").summarize(ds)
    assert summary["mc_agreement_fraction"] == 1.0


@pytest.mark.slow
def test_monte_carlo_with_rotation_modulation_escapes_only_inside_the_tongue(table1):
    """Omega(t) modulated at 2 f_slow (520 kHz) ejects the particles; at 274 kHz they stay."""
    oc = table1.omega_c_closed_form()
    grid = maps.MapGrid(table1.setup.model_dump_json(), "modulation.rotation_frequency",
                        "modulation.rotation_depth", oc, 1.5 * oc)
    point = maps.MapPoint(grid, 0.0, 0.15, seed=5, n_particles=4, duration_s=0.2e-3, dt_s=10e-9,
                          plant="linear")
    inside = maps.map_monte_carlo(dataclasses.replace(point, x_value=520e3))
    outside = maps.map_monte_carlo(dataclasses.replace(point, x_value=274e3))
    assert inside == {"survival_fraction": 0.0, "center_fraction": 0.0, "status": "ok"}
    assert outside == {"survival_fraction": 1.0, "center_fraction": 1.0, "status": "ok"}
    growth = run_map(table1, x={"param": "modulation.rotation_frequency", "values": [274e3, 520e3]},
                     y={"param": "modulation.rotation_depth", "values": [0.15]}, omega_ratio=1.5)
    assert growth["stable"].values[:, 0].tolist() == [True, False]


def test_a_map_over_the_radius_keeps_the_density(table1):
    """A setup axis over particle.radius is an axis over spheres of the file's density (issue 25)."""
    from saddlectl.studies.map_tasks import point_setup

    point = point_setup(table1.setup.model_dump_json(), {"particle.radius": 1e-7})
    assert point.particle.radius == 1e-7
    assert point.particle.density == pytest.approx(table1.density_kg_m3, rel=1e-12)
    assert point.particle.mass == pytest.approx(table1.density_kg_m3 * 4 / 3 * math.pi * 1e-21, rel=1e-12)
