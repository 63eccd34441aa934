"""simulate_record: one particle's record as independent segments from the stationary state."""

import numpy as np
import pytest
from scipy import signal

from saddlectl.errors import ConfigError
from saddlectl.linalg.lyapunov import stationary_covariance
from saddlectl.simulator import simulate_record, to_rotating_frame

#: a Welch band power differs between the segmented and the continuous record by less than this
#: many of its combined standard errors (6 bands; a Gaussian |z| > 4 has probability 6e-5)
Z_BAND = 4.0
#: a variance estimate from n states lies within this many sigma = var sqrt(2 / (n - 1)) of theory
Z_VARIANCE = 4.0


def _band_powers(x: np.ndarray, nperseg: int, bands) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard error over the (non-overlapping) windows of each band's power [m^2].

    x: (time, records); each record is cut into windows of ``nperseg`` samples, none across the
    records' ends.
    """
    windows = []
    for record in x.T:
        n = record.size // nperseg
        windows.append(record[:n * nperseg].reshape(n, nperseg))
    windows = np.vstack(windows)
    freqs, psd = signal.periodogram(windows - windows.mean(axis=1, keepdims=True), fs=1e7,
                                    window="hann", axis=1)
    df = freqs[1] - freqs[0]
    power = np.stack([psd[:, (freqs >= lo) & (freqs < hi)].sum(axis=1) * df for lo, hi in bands],
                     axis=1)
    return power.mean(axis=0), power.std(axis=0, ddof=1) / np.sqrt(power.shape[0])


def test_a_segmented_record_has_the_psd_of_a_continuous_one(table1):
    # linear plant at 1.5 Omega_c; 8 ms sampled at 100 ns (fs = 1e7 Hz): one continuous trajectory
    # against 16 segments of 0.5 ms; Welch windows of 50 us (160 in either record)
    omega = 1.5 * table1.omega_c_closed_form()
    kwargs = dict(omega_rad_s=omega, duration_s=8e-3, dt_s=20e-9, plant="linear", save_every=5,
                  technical_noise=False)
    continuous = simulate_record(table1, seed=3, segments=1, **kwargs)
    segmented = simulate_record(table1, seed=4, segments=16, **kwargs)
    assert segmented.sizes["segment"] == 16 and segmented.attrs["segments"] == 16
    assert segmented.attrs["segment_s"] == pytest.approx(0.5e-3)
    assert "not one continuous trajectory" in segmented.attrs["record"]
    bands = [(lo, 2 * lo) for lo in (2e4, 4e4, 8e4, 1.6e5, 3.2e5, 6.4e5)]
    means, errors = [], []
    for ds in (continuous, segmented):
        x = ds["position"].sel(axis="x").values[1:]  # (time, segment); the start is sample 0
        mean, error = _band_powers(x, 500, bands)
        means.append(mean)
        errors.append(error)
    z = (means[1] - means[0]) / np.hypot(errors[0], errors[1])
    assert np.all(np.abs(z) < Z_BAND), z
    assert np.all(errors[0] < 0.2 * means[0])  # the test resolves the band powers (5 sigma at 100 %)


def test_segments_start_and_stay_in_the_stationary_state(table1):
    # 512 segments of 20 us (linear plant): the rotating-frame variances of x', y', z at the start,
    # the middle and the end all match the Lyapunov solution of the rotating-frame linearisation
    omega = 1.5 * table1.omega_c_closed_form()
    ds = simulate_record(table1, omega_rad_s=omega, duration_s=512 * 20e-6, dt_s=20e-9, seed=11,
                         segments=512, plant="linear", save_every=500, technical_noise=False)
    a, _ = table1.rotating_frame_matrices(omega)
    q = np.zeros((6, 6))
    q[3:, 3:] = np.diag(table1.force_psd_two_sided) / table1.mass_kg**2
    theory = np.diag(stationary_covariance(a, q))[:3]
    rotating = to_rotating_frame(ds)["position"].values - table1.equilibrium_state[:3]
    n = rotating.shape[1]
    for index in (0, rotating.shape[0] // 2, -1):
        variance = rotating[index].var(axis=0, ddof=1)
        sigma = theory * np.sqrt(2.0 / (n - 1))
        assert np.all(np.abs(variance - theory) < Z_VARIANCE * sigma), (index, variance / theory)


def test_bad_records_are_refused(table1):
    omega = 1.5 * table1.omega_c_closed_form()
    kwargs = dict(omega_rad_s=omega, duration_s=1e-5, dt_s=1e-9, seed=0)
    with pytest.raises(ConfigError, match=r"segments: got 3, .*whole number"):
        simulate_record(table1, segments=3, save_every=7, **kwargs)
    with pytest.raises(ConfigError, match="segments"):
        simulate_record(table1, segments=0, **kwargs)
    with pytest.raises(ConfigError, match="initial: not an option"):
        simulate_record(table1, initial=np.zeros((16, 6)), **kwargs)
    with pytest.raises(ConfigError, match=r"omega: got .* no stationary state"):
        simulate_record(table1, omega_rad_s=0.5 * table1.omega_c_closed_form(), duration_s=1e-5,
                        dt_s=1e-9, seed=0)
    with pytest.raises(ConfigError, match="omega_rad_s: got"):
        simulate_record(table1, omega_rad_s=lambda t: t, duration_s=1e-5, dt_s=1e-9, seed=0)
