import numpy as np
import pytest
from scipy.integrate import trapezoid

from saddlectl.linalg.lyapunov import stationary_covariance
from saddlectl.simulator.analysis import (
    lab_psd_from_rotating,
    natural_frequencies,
    welch_psd,
)
from saddlectl.simulator.core import simulate
from saddlectl.studies.kinds.psd import peaks


@pytest.mark.parametrize("ratio", [1.1, 2.0])
def test_analytic_lab_psd_integrates_to_lyapunov_variance(table1, ratio):
    omega = ratio * table1.omega_c_closed_form()
    a, b = table1.rotating_frame_matrices(omega)
    s_f = table1.force_psd_two_sided
    p = stationary_covariance(a, b @ np.diag(s_f * np.ones(3)) @ b.T)
    f = np.linspace(0.0, 4e6, 400001)
    psd = lab_psd_from_rotating(a, b, s_f, omega, f)
    # lab x = x' cos - y' sin: time-averaged variance (P'_x'x' + P'_y'y') / 2
    assert trapezoid(psd["x"], f) == pytest.approx((p[0, 0] + p[1, 1]) / 2, rel=2e-3)
    assert trapezoid(psd["z"], f) == pytest.approx(p[2, 2], rel=2e-3)


@pytest.mark.parametrize("ratio", [1.1, 2.0])
def test_analytic_psd_peaks_are_the_natural_frequencies(table1, ratio):
    omega = ratio * table1.omega_c_closed_form()
    a, b = table1.rotating_frame_matrices(omega)
    f = np.linspace(1e3, 1.5e6, 60000)
    psd = lab_psd_from_rotating(a, b, table1.force_psd_two_sided, omega, f)["x"]
    found = np.array(peaks(f, psd, psd)["analytic"])
    natural = natural_frequencies(a, omega)["lab"] / (2 * np.pi)
    # every analytic peak sits on a natural frequency (the two slow ones merge at 2 Omega_c,
    # 2.6 kHz apart, less than the 4.4 kHz linewidth gamma / 2 pi)
    for peak in found:
        assert np.min(np.abs(natural - peak)) < 0.012 * peak
    assert len(found) >= 3


def test_simulated_linear_psd_matches_analytic(table1):
    # 24 particles x 1 ms at 2 Omega_c; after dropping 0.2 ms each particle gives ~ 0.8 ms / (2/gamma)
    # ~ 11 independent samples, N_eff ~ 260, so the band power has sigma ~ sqrt(2/260) = 9 %:
    # the test allows 3 sigma; peak positions within 2 frequency bins.
    omega = 2.0 * table1.omega_c_closed_form()
    ds = simulate(table1, omega=omega, duration_s=1e-3, dt_s=10e-9, n_particles=24, seed=21,
                  plant="linear", save_every=10)
    freqs, sim = welch_psd(ds.sel(time=slice(0.2e-3, None)), "x", nperseg=25000)
    a, b = table1.rotating_frame_matrices(omega)
    analytic = lab_psd_from_rotating(a, b, table1.force_psd_two_sided, omega, freqs)["x"]
    band = (freqs > 50e3) & (freqs < 1.5e6)
    assert trapezoid(sim[band], freqs[band]) / trapezoid(analytic[band], freqs[band]) == \
        pytest.approx(1.0, abs=3 * 0.09)
    found = peaks(freqs[band], analytic[band], sim[band])
    df = freqs[1] - freqs[0]
    for fa, fs in zip(found["analytic"], found["simulated"], strict=True):
        assert abs(fa - fs) <= 2 * df
