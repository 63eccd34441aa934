"""Analysis of simulated ensembles and of the linear model they are checked against."""

from __future__ import annotations

import numpy as np

from saddlectl.errors import SolverError


def stationary_covariance(a: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Stationary covariance P of dx = A x dt + dw, <dw dw'> = Q dt: A P + P A' + Q = 0.

    Solved directly as the Kronecker system (I (x) A + A (x) I) vec P = -vec Q (n <= ~20), which
    stays accurate when eigenvalue pairs of A nearly cancel (lightly damped oscillators), where
    Bartels–Stewart solvers warn and perturb the problem.

    Raises
    ------
    SolverError
        If A is not Hurwitz (no stationary state).
    """
    a = np.asarray(a, float)
    n = a.shape[0]
    if np.max(np.linalg.eigvals(a).real) >= 0:
        raise SolverError("no stationary covariance: the state matrix has eigenvalues with "
                          "non-negative real part")
    eye = np.eye(n)
    vec = np.linalg.solve(np.kron(eye, a) + np.kron(a, eye), -np.asarray(q, float).reshape(-1))
    p = vec.reshape(n, n)
    return 0.5 * (p + p.T)


def rotating_position_spectra(a: np.ndarray, b: np.ndarray, force_psd: np.ndarray,
                              omega: np.ndarray) -> np.ndarray:
    """Two-sided cross-spectral matrix S'(w) [m^2 s] of the rotating-frame positions.

    For dx'/dt = A x' + B F with white F of two-sided PSD diag(force_psd) [N^2 s]:
    S'(w) = H(w) S_F H(w)^H with the susceptibility H(w) = C (i w - A)^-1 B, C selecting positions.

    Returns
    -------
    ndarray (n_omega, 3, 3), complex
    """
    n = a.shape[0]
    out = np.empty((omega.size, 3, 3), complex)
    s_f = np.diag(np.broadcast_to(force_psd, (b.shape[1],)))
    for k, w in enumerate(omega):
        h = np.linalg.solve(1j * w * np.eye(n) - a, b)[:3]
        out[k] = h @ s_f @ h.conj().T
    return out


def lab_psd_from_rotating(a: np.ndarray, b: np.ndarray, force_psd, omega_rad_s: float,
                          freqs_hz: np.ndarray) -> dict[str, np.ndarray]:
    """One-sided, time-averaged lab-frame position PSDs [m^2/Hz] of the linear rotating-frame model.

    Derivation (replacing the paper's App. D): with zeta = x + i y = e^{i Omega t} zeta' and
    zeta' = x' + i y', S_zeta(w) = S_zeta'(w - Omega), S_zeta' = S'_x'x' + S'_y'y' + i (S'_y'x' - S'_x'y').
    Since x = (zeta + zeta*)/2 and <zeta zeta> oscillates at 2 Omega (cyclostationary), the
    time-averaged S_xx(w) = [S_zeta'(w - Omega) + S_zeta'(-w - Omega)] / 4 = S_yy(w); z is unchanged.
    The one-sided PSD is 2 S(2 pi f).
    """
    w = 2 * np.pi * np.asarray(freqs_hz, float)
    minus = rotating_position_spectra(a, b, force_psd, w - omega_rad_s)
    plus = rotating_position_spectra(a, b, force_psd, -w - omega_rad_s)

    def zeta(s):
        return (s[:, 0, 0] + s[:, 1, 1] + 1j * (s[:, 1, 0] - s[:, 0, 1])).real

    s_xx = 0.25 * (zeta(minus) + zeta(plus))
    s_zz = rotating_position_spectra(a, b, force_psd, w)[:, 2, 2].real
    return {"x": 2 * s_xx, "y": 2 * s_xx, "z": 2 * s_zz}


def welch_psd(ds, axis: str, nperseg: int, frame_view=None) -> tuple[np.ndarray, np.ndarray]:
    """Ensemble-averaged one-sided Welch PSD [m^2/Hz] of one axis of a simulated dataset.

    Escaped particles (NaN) are left out. ``frame_view`` may transform the dataset first (e.g.
    :func:`saddlectl.simulator.core.to_rotating_frame`).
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
    freqs, psd = signal.welch(data, fs=1.0 / dt, nperseg=nperseg, axis=0)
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
