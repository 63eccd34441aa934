"""Benchmark: ``fit_records`` on a 1 s record at 10 MHz on three channels, against one model spectrum.

The record is drawn from the model itself (a Gaussian process with the lab-frame cross-spectral
matrix of the position of a hidden truth -- ``paper_feedback`` at 12 mbar and 0.465 W -- seen
through the detector gains, plus white floors; the simulator is not the subject here and would
take longer than the fit), then fitted
from the setup at 10 mbar and 0.5 W (``laser.power, gas.pressure`` free)::

    python benchmarks/bench_fit.py

Printed: the time of one model spectrum on the fit's bins (a setup rebuilt at new values plus
its lab-frame PSD convolved with the segment's window, as the fit evaluates it), the periodogram
of the record, the whole fit, their ratio, and last the headline
``fit time: <s> s (<ratio> model spectra)``. The issue's target is 30 s on 2 cores.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from saddlectl.calibration import averaged_periodogram, fit_records
from saddlectl.calibration.spectra import position_csd_m2_per_hz, windowed_position_csd_m2_per_hz
from saddlectl.io.detector_data import check_record
from saddlectl.model import load_model

ROOT = Path(__file__).resolve().parents[1]
SETUP = ROOT / "models" / "paper_feedback.yaml"
RATE_HZ = 10e6
DURATION_S = 1.0
GAINS_V_PER_M = np.array([2.0e5, 3.0e5, 1.0e5])
FLOORS_V2_PER_HZ = np.array([1.0e-11, 2.0e-11, 5.0e-12])


def synthetic_record(model, omega_rad_s: float, seed: int = 1):
    """A record [V] whose channels have the one-sided cross-spectral matrix ``g S_x g + floor`` of
    ``model`` (``S_x`` between 1 kHz and 2.5 MHz, which holds every peak; the floor alone elsewhere)."""
    n = int(RATE_HZ * DURATION_S)
    f = np.fft.rfftfreq(n, 1.0 / RATE_HZ)
    rng = np.random.default_rng(seed)
    noise = rng.normal(size=(f.size, 3)) + 1j * rng.normal(size=(f.size, 3))
    spec = noise * np.sqrt(FLOORS_V2_PER_HZ * RATE_HZ * n / 4.0)  # one-sided S: E|X|^2 = S fs n / 2
    band = np.nonzero((f > 1e3) & (f < 2.5e6))[0]  # the particle's motion; the floor elsewhere
    for chunk in np.array_split(band, max(1, band.size // 50_000)):
        csd = position_csd_m2_per_hz(model, omega_rad_s, f[chunk]) * np.outer(GAINS_V_PER_M,
                                                                                GAINS_V_PER_M)
        chol = np.linalg.cholesky(csd + np.diag(FLOORS_V2_PER_HZ))
        spec[chunk] = np.einsum("nij,nj->ni", chol, noise[chunk]) * np.sqrt(RATE_HZ * n / 4.0)
    values = {"sample_rate_hz": RATE_HZ}
    for k, c in enumerate("xyz"):
        values[c] = np.fft.irfft(spec[:, k], n)
    return check_record(values, source="synthetic 1 s at 10 MHz")


def main() -> None:
    start = load_model(SETUP, {"gas.pressure": "10 mbar"})
    truth = load_model(SETUP, {"gas.pressure": 1200.0, "laser.power": 0.465})
    omega = 1.5 * start.omega_c_closed_form()
    record = synthetic_record(truth, omega)

    t0 = time.perf_counter()
    averaged_periodogram(record, segment_samples=10_000)
    t_periodogram = time.perf_counter() - t0

    t0 = time.perf_counter()
    fit = fit_records(start, [record], omega_rad_s=omega)
    t_fit = time.perf_counter() - t0
    bins = fit.periodograms[0].frequency_hz

    t0 = time.perf_counter()
    rebuilt = load_model(SETUP, {"gas.pressure": 1100.0, "laser.power": 0.47})
    p = fit.periodograms[0]
    windowed_position_csd_m2_per_hz(rebuilt, omega, bins, segment_samples=p.segment_samples,
                                    sample_rate_hz=p.sample_rate_hz)
    t_model = time.perf_counter() - t0

    print(f"record: {record.n_samples} samples x 3 channels; {fit.periodograms[0].n_segments} segments, "
          f"{bins.size} bins per channel in the band")
    print(f"one model spectrum (setup rebuilt + windowed lab cross-spectral matrix): {t_model:.3f} s")
    print(f"periodogram of the record: {t_periodogram:.3f} s")
    for key, est in fit.parameters.items():
        print(f"  {key} = {est.value:.6g} +- {est.stderr:.2g}")
    print(f"status: {fit.status}")
    print(f"fit time: {t_fit:.2f} s ({t_fit / t_model:.0f} model spectra)")


if __name__ == "__main__":
    main()
