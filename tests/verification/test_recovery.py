"""The capture scan and the statistics of the recovery check (saddlectl.verification.recovery)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from saddlectl.model import load_model
from saddlectl.verification.recovery import CaptureScan, assess_recovery, capture_radius, capture_scan
from saddlectl.verification.survival import clopper_pearson_lower

MODELS = Path(__file__).resolve().parents[2] / "models"


def test_capture_scan_excursions():
    """Particles at rest in the rotating frame: the excursion is at least the start radius; close to
    the centre they survive, far out (0.6 um, beyond the peaks) they are lost."""
    model = load_model(MODELS / "paper_feedback.yaml")
    w0 = 1.5 * model.omega_c_closed_form()
    scan = capture_scan(CaptureScan(model, w0, (5e-8, 6e-7), 4, 1e-6, 4e-6, 1e-9, "full", 1))
    assert scan["start_radius_m"].tolist() == [5e-8] * 4 + [6e-7] * 4
    assert np.all(scan["excursion_m"] >= scan["start_radius_m"] * (1 - 1e-9))
    assert scan["survived"][:4].all() and not scan["survived"][4:].any()


def test_capture_radius_is_the_smallest_excursion_of_a_lost_particle():
    scan = {"excursion_m": np.array([1e-7, 3e-7, 2.5e-7, 2e-7, 4e-7]),
            "survived": np.array([True, False, False, True, True])}
    assert capture_radius(scan) == (2.5e-7, 4e-7)  # a survivor may go further than the first loss
    r_cap, largest = capture_radius({"excursion_m": np.array([1e-7, 2e-7]), "survived": np.ones(2, bool)})
    assert np.isnan(r_cap) and largest == 2e-7  # nothing lost: the radii did not reach far enough
    assert capture_radius({"excursion_m": np.array([1e-7]), "survived": np.zeros(1, bool)}) == (1e-7, 0.0)


def test_assess_recovery_counts_recapture_recooling_and_excursions():
    """Ten particles, eight inside at the end: recapture 0.8 with the binomial sigma and its
    Clopper-Pearson bound; re-cooled at the first snapshot after settle within the tolerance widened
    by 3 sqrt(2 / 8); the excursion statistics of the ten."""
    times = np.array([0.0, 1e-6, 2e-6, 3e-6, 4e-6])
    allowed = np.array([1.0, 1.0, 2.0])
    widened = allowed * (1 + 3 * np.sqrt(2 / 8))
    occupation = np.array([[0.5, 0.5, 0.5],  # before settle: does not count
                           [5.0, 5.0, 5.0], [1.01 * widened[0], 0.5, 0.5], [widened[0], 0.5, 0.5],
                           [0.1, 0.1, 0.1]])
    excursion = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0]) * 1e-8
    run = {"time": times, "occupation": occupation, "inside": np.array([10, 9, 9, 8, 8]),
           "max_excursion_m": excursion}
    out = assess_recovery(run, settle_s=1e-6, allowed=allowed, n_particles=10, radius_m=3.5e-8,
                          capture_radius_m=8.5e-8, excursion_radii_m=[0.0, 5.5e-8, 2e-7],
                          quantiles=(0.5, 1.0))
    assert out.recapture.fraction == 0.8 and out.recapture.sigma == pytest.approx(np.sqrt(0.8 * 0.2 / 10))
    assert out.recapture.lower_95 == pytest.approx(clopper_pearson_lower(8, 10))
    assert out.time_to_recool_s == pytest.approx(2e-6)  # from settle to t = 3 us (at the widened edge)
    np.testing.assert_allclose(out.inside_fraction, [1.0, 0.9, 0.9, 0.8, 0.8])
    np.testing.assert_allclose(out.exceedance, [1.0, 0.5, 0.0])
    np.testing.assert_allclose(out.excursion_quantiles_m, [5.5e-8, 1e-7])
    assert (out.outside_linear_fraction, out.beyond_capture_fraction) == (0.7, 0.2)
    never = assess_recovery({**run, "occupation": occupation * 100}, settle_s=1e-6, allowed=allowed,
                            n_particles=10, radius_m=3.5e-8, capture_radius_m=8.5e-8,
                            excursion_radii_m=[0.0], quantiles=(0.5,))
    assert np.isnan(never.time_to_recool_s)


def test_recovery_variables_stack_the_comparisons():
    """Series of different lengths are NaN after the shorter one's end, numbers are one per recovery
    (seconds for *_s), texts stay texts; every series of RECOVERY_SERIES is there with its units."""
    import xarray as xr

    from saddlectl.verification.recovery import RECOVERY_SERIES, recovery_variables

    def comparison(n_snapshots, label, settle):
        sizes = {"snapshot": n_snapshots, "predicted_snapshot": 6, "knot": 4, "particle": 8,
                 "excursion_radius": 5, "quantile": 4, "mode": 3}
        series = {key: np.ones(tuple(sizes[d] for d in dims)) for key, (dims, _) in RECOVERY_SERIES.items()}
        return {**series, "time": np.arange(n_snapshots) * 1e-6, "label": label, "settle_time_s": settle,
                "recapture_fraction": 0.5}

    ds = xr.Dataset(recovery_variables([comparison(3, "first", 1e-5), comparison(5, "second", 2e-5)]))
    assert set(RECOVERY_SERIES) <= set(ds.data_vars)
    np.testing.assert_array_equal(ds["time"].values, [[0, 1e-6, 2e-6, np.nan, np.nan],
                                                      np.arange(5) * 1e-6])
    assert ds["occupation"].dims == ("recovery", "snapshot", "mode")
    assert ds["knot_omega"].attrs["units"] == "rad/s" and ds["time"].attrs["units"] == "s"
    assert ds["label"].values.tolist() == ["first", "second"] and ds["label"].attrs["units"] == "1"
    np.testing.assert_array_equal(ds["settle_time_s"].values, [1e-5, 2e-5])
    assert ds["settle_time_s"].attrs["units"] == "s" and ds["recapture_fraction"].attrs["units"] == "1"
