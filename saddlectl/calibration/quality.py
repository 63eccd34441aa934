"""What a calibration's numbers are worth: degenerate parameter combinations and per-band goodness of fit.

Degeneracy: the information matrix ``I`` of the fit (in log-parameters) has eigenvectors ``v``; along
``v`` the data fix ``v . log(p)`` to ``1 / sqrt(lambda)``. A direction known worse than
:data:`DEGENERATE_LOG_STDERR` (a factor ``exp(0.3)``, 35 %) is a combination the data cannot
separate; it is reported by the names of the parameters that carry it (components above
:data:`DEGENERATE_COMPONENT`) with the exponents of the combination that *is* determined.

Goodness of fit: in a band around each lab peak the cross-periodogram matrix ``P`` (p channels)
of a correct model ``S = L L^H`` is ``W / K`` with ``W`` complex Wishart of ``K`` degrees of
freedom and scale ``S`` in every bin, so the whitened ``K L^-1 P L^-H = T T^H`` (Cholesky ``T``)
has, by the complex Bartlett decomposition, ``p^2`` independent entries: ``T_ii^2`` Gamma(K - i, 1)
(i = 0 .. p - 1) and ``|T_ij|^2`` (i > j) Gamma(1, 1). Each is mapped exactly to a standard normal
``z = Phi^-1(F_Gamma)`` and ``sum z^2`` is compared with chi-square with ``p^2`` degrees of
freedom per bin (the few fitted parameters make the test slightly conservative): a wrong
auto-spectrum moves the diagonal terms, a wrong coherence between channels (a cross-talk the
model lacks) the off-diagonal ones. A band fails when its p-value is below
``GOF_ALPHA / n_bands`` (Bonferroni over the bands).
"""

from __future__ import annotations

import numpy as np
from scipy import special, stats

__all__ = ["DEGENERATE_COMPONENT", "DEGENERATE_LOG_STDERR", "GOF_ALPHA", "band_goodness",
           "degenerate_combinations", "peak_bands"]

#: a direction of log-parameters known worse than this (1 sigma) is degenerate
DEGENERATE_LOG_STDERR = 0.3
#: the parameters named in a degenerate combination: eigenvector components above this
DEGENERATE_COMPONENT = 0.25
#: family-wise false-alarm probability of the per-band goodness-of-fit tests
GOF_ALPHA = 1e-3


def degenerate_combinations(information: np.ndarray, names: list[str]) -> list[dict]:
    """Combinations of parameters the data do not separate (module docstring).

    Parameters
    ----------
    information : ndarray (n, n)
        Information matrix of the log-parameters.
    names : list of str
        Parameter names.

    Returns
    -------
    list of dict
        One per degenerate direction: ``keys`` (the names involved), ``exponents`` (the direction,
        by name, largest 1), ``log_stderr`` (1 sigma along it, in ``log t``) and ``separate_by``
        (what would separate them).
    """
    lam, vec = np.linalg.eigh(0.5 * (information + information.T))
    out = []
    for k in range(lam.size):
        sigma = 1.0 / np.sqrt(lam[k]) if lam[k] > 0 else np.inf
        if sigma <= DEGENERATE_LOG_STDERR:
            continue
        v = vec[:, k] / np.max(np.abs(vec[:, k]))
        involved = [i for i in range(v.size) if abs(vec[i, k]) > DEGENERATE_COMPONENT]
        keys = [names[i] for i in involved]
        if len(keys) == 1:
            advice = f"the data do not determine {keys[0]}: fix it (drop it from --free)"
        else:
            advice = (f"the spectra do not change when {', '.join(keys)} are scaled together (by "
                      "t^exponent): fix one of them (drop it from --free) or add a record that moves "
                      "them differently (another pressure, power or Omega)")
        out.append({"keys": keys, "exponents": {names[i]: float(v[i]) for i in involved},
                    "log_stderr": float(sigma), "separate_by": advice})
    return out


def peak_bands(peaks_hz: np.ndarray, half_width_hz: float, f_lo: float, f_hi: float) -> list:
    """Bands ``[f - w, f + w]`` around ``peaks_hz`` inside ``[f_lo, f_hi]``, overlapping ones merged [Hz]."""
    bands = []
    for f in np.sort(np.asarray(peaks_hz, float)):
        lo, hi = max(f - half_width_hz, f_lo), min(f + half_width_hz, f_hi)
        if hi <= lo:
            continue
        if bands and lo <= bands[-1][1]:
            bands[-1][1] = max(bands[-1][1], hi)
        else:
            bands.append([lo, hi])
    return bands


def band_goodness(measured: np.ndarray, model: np.ndarray, n_segments: int) -> tuple[float, int, float]:
    """(chi-square, degrees of freedom, p-value) of one band (module docstring).

    Parameters
    ----------
    measured, model : ndarray (n, p, p), complex
        Averaged cross-periodogram and model cross-spectral matrices of the band's bins [V^2/Hz].
    n_segments : int
        Segments K averaged (K >= p).
    """
    k = float(n_segments)
    chol = np.linalg.cholesky(model)
    white = np.linalg.solve(chol, np.linalg.solve(chol, k * measured).conj().transpose(0, 2, 1))
    t = np.linalg.cholesky(0.5 * (white + white.conj().transpose(0, 2, 1)))
    p = model.shape[-1]
    lower = np.tril_indices(p, -1)
    values = np.concatenate([np.abs(np.einsum("nii->ni", t)) ** 2,
                             np.abs(t[:, lower[0], lower[1]]) ** 2], axis=1)
    shapes = np.concatenate([k - np.arange(p), np.ones(lower[0].size)])
    u = special.gammainc(shapes[None, :], values)
    z = special.ndtri(np.clip(u, 1e-300, 1.0 - 1e-16))
    chi2 = float(np.sum(z**2))
    return chi2, int(z.size), float(stats.chi2.sf(chi2, z.size))
