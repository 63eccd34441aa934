"""The verdicts of the step_convergence study on synthetic results (verified, failed, inconclusive)."""

import numpy as np
import xarray as xr

from saddlectl.studies.kinds.step_convergence import OBSERVABLES, summarize


def _dataset(r2, r2_sigma, per_particle_noise):
    dts = np.array([20e-9, 10e-9, 5e-9])
    n = 400
    values = np.full((1, 3, 4), np.nan)
    sigmas = np.full((1, 3, 4), np.nan)
    values[0, :, 0], sigmas[0, :, 0] = 1.0, 1 / n
    values[0, :, 2], sigmas[0, :, 2] = r2, r2_sigma
    rng = np.random.default_rng(0)
    base = rng.normal(1.0, 0.3, n)
    per = np.full((1, 3, 2, n), np.nan)
    for j in range(3):
        per[0, j, 1] = base * r2[j] + rng.normal(0, per_particle_noise, n)
    dims = ("omega_ratio", "dt", "observable")
    return xr.Dataset(
        {"value": (dims, values), "sigma": (dims, sigmas),
         "per_particle": (("omega_ratio", "dt", "quantity", "particle"), per)},
        coords={"omega_ratio": [1.6], "dt": dts, "observable": list(OBSERVABLES),
                "quantity": ["escape_time_s", "r2_m2"], "particle": np.arange(n)},
        attrs={"omega_c_rad_s": 1.0, "tolerance": 0.02, "auto_dt_s": [1.5e-8]})


def test_a_step_off_by_more_than_the_tolerance_fails_and_caps_the_verified_step():
    summary = summarize(_dataset(np.array([1.10, 1.005, 1.0]), np.full(3, 0.005), 0.01))
    assert summary["verdicts"]["1.6"] == {"2e-08": "failed", "1e-08": "verified"}
    assert summary["verified_dt_s"]["1.6"] == 1e-8 and summary["recommended_dt_s"] == 1e-8
    assert summary["auto_step_verified"] is False  # 15 ns > the verified 10 ns


def test_too_few_statistics_is_inconclusive_not_verified():
    # unpaired sigma 3 % per value and particle noise as large: the comparison cannot resolve 2 %
    summary = summarize(_dataset(np.array([1.0, 1.0, 1.0]), np.full(3, 0.03), 0.6))
    assert set(summary["verdicts"]["1.6"].values()) == {"inconclusive"}
    assert summary["verified_dt_s"]["1.6"] == 5e-9


def test_a_paired_comparison_resolves_what_the_spread_alone_cannot():
    # the same 3 % spread per value, but the particles agree step to step to 1 %: verified
    summary = summarize(_dataset(np.array([1.004, 1.002, 1.0]), np.full(3, 0.03), 0.01))
    assert set(summary["verdicts"]["1.6"].values()) == {"verified"}
    assert summary["verified_dt_s"]["1.6"] == 2e-8 and summary["auto_step_verified"] is True
