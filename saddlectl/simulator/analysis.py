"""Analysis of simulated ensembles and of the linear model they are checked against."""

from __future__ import annotations

import numpy as np

from saddlectl.errors import SolverError


def lab_psd_from_rotating(a: np.ndarray, b: np.ndarray, force_psd, omega_rad_s: float,
                          freqs_hz: np.ndarray) -> dict[str, np.ndarray]:
    """One-sided, time-averaged lab-frame position PSDs [m^2/Hz] of the linear rotating-frame model.

    ``dx'/dt = A x' + B F'`` with a white lab-frame force of two-sided PSD ``force_psd`` [N^2 s]
    per lab axis (uncorrelated axes, anisotropic allowed). The lab system is periodic; its
    time-averaged PSD is the sum over the harmonic transfer functions of
    :func:`saddlectl.quantum.force_sensitivity.lab_harmonic_response`,
    ``S_i(f) = sum_k |T_k,ij(f)|^2 S_j`` (exact also for anisotropic noise such as the recoil of a
    linearly polarised beam). For isotropic transverse noise this is the paper's App. D result
    (replaced): with zeta = x + i y = e^{i Omega t} zeta',
    ``S_xx(w) = [S_zeta'(w - Omega) + S_zeta'(-w - Omega)] / 4 = S_yy(w)``; z is unchanged.
    """
    from saddlectl.quantum.force_sensitivity import lab_harmonic_response

    c = np.hstack([np.eye(3), np.zeros((3, a.shape[0] - 3))])
    response = lab_harmonic_response(a, b, c, omega_rad_s=omega_rad_s, frequency_hz=freqs_hz)
    one_sided = 2.0 * np.broadcast_to(np.asarray(force_psd, float), (3,))
    psd = response.time_averaged_psd(one_sided)
    return {"x": psd[:, 0], "y": psd[:, 1], "z": psd[:, 2]}


def welch_psd(ds, axis: str, nperseg: int, frame_view=None) -> tuple[np.ndarray, np.ndarray]:
    """Ensemble-averaged one-sided Welch PSD [m^2/Hz] of one axis of a simulated dataset.

    Escaped particles (NaN) are left out. ``frame_view`` may transform the dataset first (e.g.
    :func:`saddlectl.simulator.core.to_rotating_frame`). A segment longer than the record
    (``nperseg`` samples) is cut to the record, one segment.
    """
    from scipy import signal

    if frame_view is not None:
        ds = frame_view(ds)
    dt = float(ds["time"].values[1] - ds["time"].values[0])
    data = ds["position"].sel(axis=axis).values  # (time, particle)
    keep = ~np.isnan(data).any(axis=0)
    if not keep.any():
        raise SolverError("no surviving particle to take a PSD of")
    data = data[:, keep] - data[:, keep].mean(axis=0)
    freqs, psd = signal.welch(data, fs=1.0 / dt, nperseg=min(int(nperseg), data.shape[0]), axis=0)
    return freqs, psd.mean(axis=1)


def natural_frequencies(a: np.ndarray, omega_rad_s: float) -> dict[str, np.ndarray]:
    """Natural angular frequencies [rad/s] from the eigenvalues of the rotating-frame matrix.

    Returns the transverse rotating-frame frequencies nu_1 < nu_2 (positive imaginary parts of the
    x'y' eigenvalues) and the lab-frame ones omega_1..omega_4 = sorted |nu_k -+ Omega|.
    """
    values = np.linalg.eigvals(a[np.ix_([0, 1, 3, 4], [0, 1, 3, 4])])
    nu = np.sort(values.imag[values.imag > 0])
    lab = np.sort(np.concatenate([np.abs(nu - omega_rad_s), nu + omega_rad_s]))
    return {"rotating": nu, "lab": lab}
