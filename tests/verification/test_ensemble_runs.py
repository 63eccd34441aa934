"""The step-convergence observables of a run (saddlectl.verification.ensemble_runs)."""

import math

import numpy as np
import pytest
import xarray as xr

from saddlectl.verification.ensemble_runs import OBSERVABLES, step_observables


def _run(position, survived, escape_time, dt=1e-7):
    n_t = position.shape[0]
    return xr.Dataset({"position": (("time", "particle", "axis"), position),
                       "survived": (("particle",), np.asarray(survived)),
                       "escape_time": (("particle",), np.asarray(escape_time, float))},
                      coords={"time": np.arange(n_t) * dt, "axis": ["x", "y", "z"]})


def test_observables_of_a_partly_escaped_ensemble():
    n_t = 100
    pos = np.zeros((n_t, 4, 3))
    pos[:, 0, 0] = 2.0  # survivor at r = 2 (about the equilibrium at the origin)
    pos[:, 1, 1] = 4.0  # survivor at r = 4
    pos[:, 2:] = np.nan
    values, sigmas, per = step_observables(_run(pos, [True, True, False, False],
                                                [np.nan, np.nan, 1e-6, 3e-6]), np.zeros(6))
    assert OBSERVABLES == ("survival", "escape_time_s", "r2_m2", "peak_hz")
    assert values[0] == 0.5 and sigmas[0] == pytest.approx(math.sqrt(0.25 / 4))
    assert values[1] == pytest.approx(2e-6) and sigmas[1] == pytest.approx(1e-6)
    # per-particle r^2 of 4 and 16: std (ddof=1) sqrt(72), over sqrt(2): 6
    assert values[2] == pytest.approx(10.0) and sigmas[2] == pytest.approx(6.0)
    assert np.isnan(values[3])  # not every particle survived: no PSD peak
    np.testing.assert_allclose(per[1], [4.0, 16.0, np.nan, np.nan])


def test_psd_peak_of_a_trapped_ensemble_within_a_bin():
    n_t, dt, f = 4096, 1e-7, 2.0e5
    t = np.arange(n_t) * dt
    pos = np.zeros((n_t, 3, 3))
    pos[:, :, 0] = np.cos(2 * np.pi * f * t)[:, None] * np.array([1.0, 0.8, 1.2])
    values, sigmas, _ = step_observables(_run(pos, [True] * 3, [np.nan] * 3, dt), np.zeros(6))
    assert values[0] == 1.0
    assert abs(values[3] - f) <= sigmas[3]
    assert sigmas[3] == pytest.approx(1 / (2048 * dt))
