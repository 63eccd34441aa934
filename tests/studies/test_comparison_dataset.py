"""The comparison dataset of quantum_expansion: protocol figures present for some protocols only."""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from saddlectl.studies.comparison_dataset import (
    check_summary,
    check_variables,
    protocol_extras,
    protocol_variables,
)


def _dataset(rows, checks):
    data = {**protocol_variables(rows), **check_variables(checks)}
    return xr.Dataset(data, coords={"protocol": [r["label"] for r in rows], "check": list(checks),
                                    "axis": ["x", "y", "z"]})


def test_protocol_extras_keep_what_each_protocol_has():
    base = {"knot_time": [0.0, 1e-6], "knot_omega": [1.0, 0.0], "escape_probability": 0.0,
            "light_off_s": math.nan, "stop_time_s": 1e-6, "decoherence_factor": 1.0,
            "gaussian_decoherence_factor": 1.0, "light_on_coherence_length_gain": 2.0,
            "light_on_purity_final": 0.5}
    solver = {**base, "label": "a", "solver_status": "Solve_Succeeded", "solver_iterations": 9,
              "solver_time_s": 1.5, "solver_kkt_residual": 2e-11}
    mpc = {**base, "label": "b", "knot_time": [0.0, 1e-6, 2e-6], "knot_omega": [1.0, 0.5, 0.0],
           "admissible": 1, "ramp_duration_s": 2e-6, "searched_ramp_duration_s": [3e-6, 8e-6, 9e-6],
           "searched_coherence_length_gain": [15.0, 0.5, 0.1], "active_force_fraction": 0.25}
    figures = {"simulated_position_std_m": [1.0, 2.0, 3.0], "mc_predicted_position_std_m": [1.0, 2.0, 3.1],
               "std_ratio_sigma": 0.1, "survival_fraction": 1.0, "linear_failure_time_s": math.inf,
               "n_particles": 24}
    ds = _dataset([solver, mpc], {"a": figures})
    assert protocol_extras(ds, "a") == {"escape_probability": 0.0, "n_particles": 24,
                                        "solver_status": "Solve_Succeeded", "solver_iterations": 9,
                                        "solver_time_s": 1.5, "solver_kkt_residual": 2e-11}
    assert protocol_extras(ds, "b") == {"escape_probability": 0.0, "admissible": 1, "ramp_duration_s": 2e-6,
                                        "searched_ramp_duration_s": [3e-6, 8e-6, 9e-6],
                                        "searched_coherence_length_gain": [15.0, 0.5, 0.1],
                                        "active_force_fraction": 0.25}
    # the shorter knot series is padded, not truncated
    np.testing.assert_array_equal(ds.knot_time.sel(protocol="a").values[:2], [0.0, 1e-6])
    assert np.isnan(ds.knot_time.sel(protocol="a").values[2])
    assert check_summary(ds, "b") == {}
    assert check_summary(ds, "a")["simulated_position_std_m"] == {"x": 1.0, "y": 2.0, "z": 3.0}
