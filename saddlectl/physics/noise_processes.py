"""Stationary Gaussian processes that realise a one-sided noise PSD: model, fit and step-by-step draws.

A :class:`ProcessModel` is a white part plus real Ornstein–Uhlenbeck (Lorentzian) components, their
high-pass complements and damped-resonance pairs; :func:`process_model` fits one to a target
spectrum over a band, :class:`NoiseGenerator` draws it, piecewise constant over integrator steps.
Used through :mod:`saddlectl.physics.technical_noise`. Convention: white noise of one-sided PSD S
has the delta-correlation S/2; PSDs are one-sided per Hz [unit/Hz].
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linprog, nnls

from saddlectl.errors import ConfigError

__all__ = ["CHANNELS", "NoiseGenerator", "ProcessModel", "check_frequencies", "process_model",
           "relative_psd_error"]

#: columns of :meth:`NoiseGenerator.draw`: the deviation of the rotation angle theta [rad], the relative
#: power deviation dP/P [1], the beam displacement along lab x and along lab y [m]
CHANNELS = ("rotation_phase", "relative_intensity", "pointing_x", "pointing_y")

#: corner frequencies of the Lorentzian components per decade, tried in turn until the fit is within
#: GOOD_ERROR (fewer components first); they extend CORNER_MARGIN_DECADES beyond the band on each side
CORNERS_PER_DECADE = (2, 4, 8)
GOOD_ERROR = 0.005
CORNER_MARGIN_DECADES = 1.0
#: centre frequencies of the resonance components per decade (from a factor 3 below the band to a
#: factor 3 above) and their damping ratios zeta = gamma / omega_0
RESONANCES_PER_DECADE = 8
RESONANCE_DAMPING_RATIOS = (0.15, 0.3, 0.5, 0.7)
#: log-spaced frequencies per decade at which the fit is made, and at which its error is measured
FIT_POINTS_PER_DECADE = 32
CHECK_POINTS_PER_DECADE = 128
#: the error leaves out frequencies within this factor of one where the target vanishes
EDGE_FACTOR = 2.0
#: a Lorentzian-only fit this good (max relative error) is kept; otherwise resonances are added
LORENTZIAN_TOLERANCE = 0.02
#: Lawson reweighting passes of a least-squares fit (towards the smallest maximum relative error)
LAWSON_PASSES = 30
#: reweighted-l1 passes that thin out a linear-programming fit (fewer components, cheaper draws)
SPARSITY_PASSES = 3
#: the thinned fit may exceed the smallest maximum error by this much (or by 20 % of it)
LP_ERROR_SLACK = 0.002
#: HiGHS options of those programs (a time limit [s]: a program that hits it counts as failed)
LP_OPTIONS = {"time_limit": 10.0}
#: each particle's generator is seeded from a child of its SeedSequence with this extra spawn key, so
#: that passing the SeedSequence a trajectory also uses elsewhere does not reuse its numbers
NOISE_SPAWN_KEY = 0x74656368
#: normals materialised at once by :meth:`NoiseGenerator.draw` (bytes; particles are taken in blocks)
BLOCK_BYTES = 32 * 2**20


def check_frequencies(frequency_hz) -> np.ndarray:
    """``frequency_hz`` as a float array, refused (ConfigError) if any is negative or NaN [Hz]."""
    f = np.asarray(frequency_hz, dtype=float)
    if np.any(~(f >= 0)):
        raise ConfigError("frequency_hz: expected frequencies >= 0 Hz (a one-sided PSD), got "
                         f"{f[~(f >= 0)].ravel()[0]:g}")
    return f


def _one_minus_exp(z):
    """1 - exp(-z) for complex z without cancellation at small |z|."""
    z = np.asarray(z, dtype=complex)
    turn = np.exp(-0.5j * z.imag)
    return -np.expm1(-z.real) * turn**2 + 2j * np.sin(0.5 * z.imag) * turn


def _i1(x):
    """(1 - exp(-x)) / x for real or complex x (1 at x = 0)."""
    x = np.asarray(x)
    small = np.abs(x) < 1e-8
    safe = np.where(small, 1.0, x)
    value = (-np.expm1(-safe) if not np.iscomplexobj(x) else _one_minus_exp(safe)) / safe
    return np.where(small, 1.0 - 0.5 * x, value)


def _phi(x):
    """(x - 1 + exp(-x)) / x^2 = (1 - _i1(x)) / x for real or complex x (series below |x| = 0.01)."""
    x = np.asarray(x)
    small = np.abs(x) < 1e-2
    safe = np.where(small, 1.0, x)
    series = 0.5 - x / 6 + x**2 / 24 - x**3 / 120 + x**4 / 720 - x**5 / 5040
    return np.where(small, series, (1.0 - _i1(safe)) / safe)


def _psi(x):
    """_phi(x) (1 + exp(-x)) - _i1(x)^2 for real x >= 0 (series below 0.01)."""
    x = np.asarray(x, dtype=float)
    small = x < 1e-2
    safe = np.where(small, 1.0, x)
    series = x / 6 - x**2 / 12 + x**3 / 40 - x**4 / 180 + x**5 / 1008 - x**6 / 6720
    return np.where(small, series, _phi(safe) * (1.0 + np.exp(-safe)) - _i1(safe) ** 2)


def _empty(dtype=float) -> np.ndarray:
    return np.zeros(0, dtype=dtype)


@dataclass(frozen=True, eq=False)
class ProcessModel:
    """A stationary Gaussian process: a white part plus exponentially correlated components.

    Correlation ``C(tau) = white_psd / 2 delta(tau) + sum_j variances[j] exp(-kappa_j |tau|)
    + sum_r 2 Re(resonance_variances[r] exp(-resonance_rates_per_s[r] |tau|))`` and one-sided PSD
    ``S(f) = white_psd + sum_j 4 variances[j] kappa_j / (kappa_j^2 + w^2) + (the same, summed over
    each resonance and its complex conjugate)``, w = 2 pi f [unit/Hz].

    A negative ``variances[j]`` is the high-pass complement of a white share ``-4 variances[j] /
    kappa_j`` of ``white_psd``: together they have the PSD ``share * w^2 / (kappa_j^2 + w^2)`` >= 0
    and are drawn from one noise, so ``white_psd = independent_white_psd + sum of the shares``; with
    them the model follows rising spectra. A resonance, rate gamma + i Omega (gamma, Omega > 0), is
    a pair of complex-conjugate exponentials, e.g. a damped oscillator's position or velocity;
    resonances follow peaks, band-pass shapes and roll-offs steeper than f^-2.

    Attributes
    ----------
    white_psd : float
        One-sided level of the white part [unit/Hz] (all of it: the delta-correlation is white_psd/2).
    rates_per_s : numpy.ndarray
        Real decay rates kappa_j > 0 [1/s] (corner frequencies kappa_j / 2 pi).
    variances : numpy.ndarray
        variance_j [unit x Hz, e.g. m^2 for a PSD in m^2/Hz]; negative for a high-pass component.
    max_relative_error : float
        max |S_model / S_target - 1| over ``fit_band_hz`` where the target is positive, leaving out
        frequencies within a factor :data:`EDGE_FACTOR` of one where the target vanishes.
    fit_band_hz : tuple of float
        (f_low, f_high) [Hz] of the fit.
    unit : str
        SI unit of the PSD.
    independent_white_psd : float
        The part of ``white_psd`` not tied to a high-pass component [unit/Hz], drawn i.i.d. per
        step; ``white_psd`` minus the shares if not given (give it when they nearly cancel).
    resonance_rates_per_s : numpy.ndarray of complex
        gamma_r + i Omega_r [1/s] of the resonances.
    resonance_variances : numpy.ndarray of complex
        Their complex amplitudes [unit x Hz]; a resonance's variance is 2 Re of it. Realisable (PSD >= 0)
        if gamma Re(v) >= Omega |Im(v)|, which is checked.
    """

    white_psd: float
    rates_per_s: np.ndarray
    variances: np.ndarray
    max_relative_error: float = 0.0
    fit_band_hz: tuple[float, float] = (0.0, math.inf)
    unit: str = ""
    independent_white_psd: float | None = None
    resonance_rates_per_s: np.ndarray = field(default_factory=lambda: _empty(complex))
    resonance_variances: np.ndarray = field(default_factory=lambda: _empty(complex))

    def __post_init__(self):
        rates = np.array(self.rates_per_s, dtype=float).reshape(-1)
        variances = np.array(self.variances, dtype=float).reshape(-1)
        if rates.shape != variances.shape or not np.all((rates > 0) & np.isfinite(rates)) \
                or not np.all(np.isfinite(variances)):
            raise ConfigError("ProcessModel: expected as many rates_per_s (> 0, finite) as variances "
                              "(finite)")
        kappa = np.array(self.resonance_rates_per_s, dtype=complex).reshape(-1)
        amp = np.array(self.resonance_variances, dtype=complex).reshape(-1)
        margin = kappa.real * amp.real - kappa.imag * np.abs(amp.imag)
        if kappa.shape != amp.shape or not np.all((kappa.real > 0) & (kappa.imag > 0)) \
                or not np.all(np.isfinite(kappa) & np.isfinite(amp)) \
                or np.any(margin < -1e-9 * np.abs(kappa * amp)):
            raise ConfigError("ProcessModel: expected resonance rates gamma + i Omega (both > 0) and as many "
                             "amplitudes v with gamma Re(v) >= Omega |Im(v)| (a PSD >= 0)")
        if not (self.white_psd >= 0 and math.isfinite(self.white_psd)):
            raise ConfigError(f"ProcessModel: white_psd must be finite and >= 0, got {self.white_psd}")
        negative = variances < 0
        shares = float(np.sum(-4.0 * variances[negative] / rates[negative]))
        independent = (self.white_psd - shares if self.independent_white_psd is None
                       else float(self.independent_white_psd))
        if independent < -1e-9 * self.white_psd or abs(independent + shares - self.white_psd) > \
                1e-9 * self.white_psd:
            raise ConfigError("ProcessModel: white_psd must be independent_white_psd (>= 0) plus the white "
                             "share -4 variance / rate of each high-pass component (negative variance)")
        for name, value in (("rates_per_s", rates), ("variances", variances),
                            ("resonance_rates_per_s", kappa), ("resonance_variances", amp)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, "independent_white_psd", max(independent, 0.0))

    def psd(self, frequency_hz) -> np.ndarray:
        """One-sided PSD [unit/Hz] of the continuous-time process at ``frequency_hz`` [Hz].

        The high-pass pairs are evaluated as ``share w^2 / (kappa^2 + w^2)``, free of the
        cancellation in the equal sum written in the class docstring.
        """
        omega2 = (2.0 * np.pi * check_frequencies(frequency_hz)[..., None]) ** 2
        k, v = self.rates_per_s, self.variances
        terms = np.where(v >= 0, 4.0 * v * k, -4.0 * v / k * omega2) / (k**2 + omega2)
        kr, vr = self.resonance_rates_per_s, self.resonance_variances
        pairs = 8.0 * (vr * kr / (kr**2 + omega2)).real
        return self.independent_white_psd + np.sum(terms, axis=-1) + np.sum(pairs, axis=-1)

    def correlation(self, lag_s) -> np.ndarray:
        """Correlation C(tau) of the coloured part at lags ``lag_s`` [s], without the white part's delta.

        In the unit of a variance (PSD unit x Hz, e.g. m^2); the white part adds ``white_psd / 2
        delta(tau)``.
        """
        tau = np.abs(np.asarray(lag_s, dtype=float))[..., None]
        pairs = 2.0 * (self.resonance_variances * np.exp(-self.resonance_rates_per_s * tau)).real
        return (np.sum(self.variances * np.exp(-self.rates_per_s * tau), axis=-1)
                + np.sum(pairs, axis=-1))

    def laplace_correlation(self, s) -> np.ndarray:
        """C^(s) = int_0^inf C(tau) exp(s tau) dtau for complex ``s`` [1/s] with Re s < 0.

        ``white_psd / 4 + sum_j variances[j] / (kappa_j - s)`` plus ``v / (kappa - s) + conj(v) /
        (conj(kappa) - s)`` per resonance (the delta at tau = 0 counts half), evaluated without
        cancellation; vectorised over ``s``, complex result [unit/Hz].
        """
        s = np.asarray(s, dtype=complex)[..., None]
        k, v = self.rates_per_s, self.variances
        # a high-pass pair (its white share / 4 = -v/kappa, plus v/(kappa - s)) is v s / (kappa (kappa - s))
        terms = np.where(v >= 0, v, v * s / k) / (k - s)
        kr, vr = self.resonance_rates_per_s, self.resonance_variances
        pairs = vr / (kr - s) + vr.conj() / (kr.conj() - s)
        return self.independent_white_psd / 4.0 + np.sum(terms, axis=-1) + np.sum(pairs, axis=-1)

    def sampled_psd(self, frequency_hz, *, dt_s: float) -> np.ndarray:
        """One-sided PSD [unit/Hz] of the sequence :class:`NoiseGenerator` draws with step ``dt_s`` [s].

        The sequence is the exact step averages of the process, so this is
        ``sum_k S(f + k/dt) sinc^2(pi (f + k/dt) dt)`` (the aliases of the step averages), computed as
        ``2 dt sum_m R_m exp(-2 pi i f m dt)`` of their autocovariance: for each exponential term
        v exp(-kappa |tau|) (x = kappa dt, a = exp(-x)), R_0 = 2 v (x - 1 + a) / x^2 and
        R_m = v (1 - a)^2 a^(m - 1) / x^2; a high-pass pair's step averages are its integral's
        increments. For 0 <= f <= 1/(2 dt); it tends to :meth:`psd` for f << 1/dt when the model
        has little power near and above 1/(2 dt).
        """
        h = float(dt_s)
        cos = np.cos(2.0 * np.pi * check_frequencies(frequency_hz) * h)[..., None]

        def averaged(v, kappa):  # 2 h (R_0 + 2 sum_m R_m cos(m w h)) of one exponential term
            x = kappa * h
            a = np.exp(-x)
            tail = (cos - a) / (1.0 - 2.0 * a * cos + a**2)  # sum_m a^(m-1) cos(m w h)
            return 2.0 * h * v * (2.0 * _phi(x) + 2.0 * _i1(x) ** 2 * tail)

        k, v = self.rates_per_s, self.variances
        a = np.exp(-k * h)
        ar1 = 2.0 * h * (-np.expm1(-2.0 * k * h)) / (1.0 - 2.0 * a * cos + a**2)
        high_pass = (2.0 - 2.0 * cos) / h**2 * ar1 * (-v / k**2)
        terms = np.where(v >= 0, averaged(np.abs(v), k), high_pass)
        pairs = 2.0 * averaged(self.resonance_variances, self.resonance_rates_per_s).real
        return self.independent_white_psd + np.sum(terms, axis=-1) + np.sum(pairs, axis=-1)


def _log_grid(f_low: float, f_high: float, per_decade: int) -> np.ndarray:
    n = max(2, math.ceil(math.log10(f_high / f_low) * per_decade) + 1)
    return np.geomspace(f_low, f_high, n)


def _far_from_zeros(target: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Where target > 0 and no zero of the target lies within a factor EDGE_FACTOR."""
    far = target > 0
    zeros = np.log(f[target <= 0])
    if zeros.size:
        i = np.searchsorted(zeros, np.log(f))
        left = np.abs(np.log(f) - zeros[np.clip(i - 1, 0, zeros.size - 1)])
        right = np.abs(zeros[np.clip(i, 0, zeros.size - 1)] - np.log(f))
        far &= np.minimum(left, right) >= math.log(EDGE_FACTOR) * (1 - 1e-9)
    return far


def relative_psd_error(model_psd, target_psd, frequency_hz) -> float:
    """max |model / target - 1| over log-spaced ``frequency_hz`` [Hz] where the target is positive,
    leaving out frequencies within a factor :data:`EDGE_FACTOR` of one where it vanishes (0 if none)."""
    model, target, f = (np.asarray(v, dtype=float) for v in (model_psd, target_psd, frequency_hz))
    far = _far_from_zeros(target, f)
    return float(np.max(np.abs(model[far] / target[far] - 1.0))) if np.any(far) else 0.0


def _basis(f: np.ndarray, corners: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """Columns: white, Lorentzians 1/(1+x), high-pass x/(1+x) (x = (f/fc)^2), then per damping ratio
    the resonance shapes 1/D and u/D (u = (f/f0)^2, D = (1 - u)^2 + 4 zeta^2 u)."""
    x = (f[:, None] / corners) ** 2
    columns = [np.ones((f.size, 1)), 1.0 / (1.0 + x), x / (1.0 + x)]
    u = (f[:, None] / centres) ** 2
    for zeta in RESONANCE_DAMPING_RATIOS if centres.size else ():
        d = (1.0 - u) ** 2 + 4.0 * zeta**2 * u
        columns += [1.0 / d, u / d]
    return np.hstack(columns)


def _lawson_nnls(a_fit: np.ndarray, a_zero: np.ndarray) -> np.ndarray:
    """Non-negative c with a_fit c ~ 1 (minimax by Lawson reweighting) and a_zero c ~ 0 (fixed weight)."""
    m = a_fit.shape[0]
    rows = np.vstack([a_fit, a_zero / math.sqrt(m)])
    rhs = np.concatenate([np.ones(m), np.zeros(a_zero.shape[0])])
    weights = np.full(m, 1.0 / m)
    best = None
    for _ in range(LAWSON_PASSES):
        w = np.concatenate([np.sqrt(weights), np.ones(a_zero.shape[0])])
        coef, _ = nnls(rows * w[:, None], rhs * w, maxiter=50 * rows.shape[1])
        residual = np.abs(a_fit @ coef - 1.0)
        error = float(np.max(residual))
        if best is None or error < best[0]:
            best = (error, coef)
        weights = weights * (residual + 1e-3 * error)
        weights /= weights.sum()
    return best[1]


def _lp_fit(a_fit: np.ndarray, a_zero: np.ndarray, costs: np.ndarray) -> np.ndarray | None:
    """Non-negative weights c by linear programs (HiGHS); None if HiGHS fails.

    First the smallest maximum error t = max |a_fit c - 1|; where the target vanishes, then the
    least summed leakage a_zero c within t + max(0.2 t, LP_ERROR_SLACK); then, within that error and 1.2 times
    that leakage, few components: reweighted l1 minimisation of sum costs_j c_j (the normals per
    step each component costs), SPARSITY_PASSES times.
    """
    m, k = a_fit.shape
    ones = np.ones((m, 1))
    cost = np.zeros(k + 1)
    cost[-1] = 1.0
    first = linprog(cost, A_ub=np.block([[a_fit, -ones], [-a_fit, -ones]]),
                    b_ub=np.concatenate([np.ones(m), -np.ones(m)]), bounds=(0, None), method="highs",
                    options=LP_OPTIONS)
    if first.status != 0:
        return None
    coef, tol = first.x[:k], first.x[-1] + max(0.2 * first.x[-1], LP_ERROR_SLACK)
    rows, bounds = np.vstack([a_fit, -a_fit]), np.concatenate([np.full(m, 1.0 + tol), np.full(m, tol - 1.0)])
    if a_zero.shape[0]:
        leakage = a_zero.sum(axis=0)
        leakage /= max(leakage.max(), 1e-300)
        second = linprog(leakage, A_ub=rows, b_ub=bounds, bounds=(0, None), method="highs",
                         options=LP_OPTIONS)
        if second.status == 0:
            coef = second.x
            rows = np.vstack([rows, leakage])
            bounds = np.append(bounds, 1.2 * second.fun + 1e-12)
    weights = costs.astype(float)
    for _ in range(SPARSITY_PASSES):
        sparse = linprog(weights, A_ub=rows, b_ub=bounds, bounds=(0, None), method="highs",
                         options=LP_OPTIONS)
        if sparse.status != 0:
            break
        coef = np.where(sparse.x > 1e-9 * sparse.x.max(), sparse.x, 0.0)
        weights = costs / (coef + 1e-3 * coef.max())
    return coef


def _model_from(coef, corners, centres, band, unit) -> ProcessModel:
    n = corners.size
    kappa = 2.0 * np.pi * corners
    c_white, c_low, c_high = coef[0], coef[1:n + 1], coef[n + 1:2 * n + 1]
    rates = np.concatenate([kappa[c_low > 0], kappa[c_high > 0]])
    variances = np.concatenate([c_low[c_low > 0] * kappa[c_low > 0] / 4.0,
                                -c_high[c_high > 0] * kappa[c_high > 0] / 4.0])
    res_rates, res_amps = [], []
    m = centres.size
    omega0 = 2.0 * np.pi * centres
    for i, zeta in enumerate(RESONANCE_DAMPING_RATIOS if m else ()):
        c_pos, c_vel = coef[2 * n + 1 + 2 * i * m:][:m], coef[2 * n + 1 + (2 * i + 1) * m:][:m]
        used = (c_pos > 0) | (c_vel > 0)
        w0 = omega0[used]
        kr = w0 * (zeta + 1j * math.sqrt(1.0 - zeta**2))
        # 1/D and u/D are w0^4 / P(w^2) and w0^2 w^2 / P(w^2), P = (w^2 + kr^2)(w^2 + conj(kr)^2):
        # partial fractions A / (w^2 + kr^2) + c.c. with A = N(-kr^2) / (conj(kr)^2 - kr^2) = 4 v kr
        numerator = c_pos[used] * w0**4 - c_vel[used] * w0**2 * kr**2
        res_rates.append(kr)
        res_amps.append(numerator / ((kr.conj() ** 2 - kr**2) * 4.0 * kr))
    res_rates = np.concatenate(res_rates) if res_rates else _empty(complex)
    res_amps = np.concatenate(res_amps) if res_amps else _empty(complex)
    return ProcessModel(float(c_white + c_high.sum()), rates, variances, 0.0, band, unit, float(c_white),
                        res_rates, res_amps)


def process_model(spectrum, *, f_low_hz: float, f_high_hz: float) -> ProcessModel:
    """The :class:`ProcessModel` that represents ``spectrum`` over [f_low_hz, f_high_hz] [Hz].

    A spectrum flat over the whole range is the white part alone (exact). Otherwise non-negative
    weights of a white part, Lorentzians ``1/(1 + (f/fc)^2)`` and their high-pass complements
    ``(f/fc)^2 / (1 + (f/fc)^2)`` are fitted in relative error (``scipy.optimize.nnls`` with Lawson
    reweighting towards the smallest maximum error), with :data:`CORNERS_PER_DECADE` corners fc per
    decade tried in turn (from :data:`CORNER_MARGIN_DECADES` below f_low to as far above f_high)
    until the error is below :data:`GOOD_ERROR`. Power laws with -2 < exponent < 2 come out within
    1e-3 with 2 corners per decade, exponent +-2 within 0.5 % (the lowest corner lies a decade below
    f_low, which bounds the variance). If no such fit is within :data:`LORENTZIAN_TOLERANCE`, or the
    target vanishes somewhere in the range, damped-resonance components are added
    (:data:`RESONANCES_PER_DECADE` centres per decade, damping ratios
    :data:`RESONANCE_DAMPING_RATIOS`: peaks, band-pass shapes, f^-4 roll-offs) and the weights
    minimise the maximum relative error exactly (linear program, HiGHS). Where the target vanishes
    (a band or table edge inside the range) no such sum follows the step: the error is measured,
    and the fit made, only farther than a factor :data:`EDGE_FACTOR` from such frequencies, and
    among near-minimax weights (within 5 %) those with the least leakage into the zero region are
    taken; the model's skirts there fall as f^-2 to f^-4. Sharp peaks (quality factor above ~3)
    are beyond the resonance grid: ``max_relative_error`` then says so.

    Parameters
    ----------
    spectrum : saddlectl.physics.technical_noise.Spectrum
        Target one-sided PSD [unit/Hz] (anything with ``psd``, ``support_hz``, ``unit``).
    f_low_hz, f_high_hz : float
        Band to represent [Hz]; the simulator uses 1/duration and the Nyquist frequency 1/(2 dt).

    Returns
    -------
    ProcessModel
        With the measured ``max_relative_error``.
    """
    f_low_hz, f_high_hz = float(f_low_hz), float(f_high_hz)
    if not (0 < f_low_hz < f_high_hz < math.inf):
        raise ConfigError(f"process_model: expected 0 < f_low_hz < f_high_hz < inf, got [{f_low_hz:g}, "
                         f"{f_high_hz:g}] Hz")
    band, unit = (f_low_hz, f_high_hz), spectrum.unit
    check = _log_grid(f_low_hz, f_high_hz, CHECK_POINTS_PER_DECADE)
    target_check = spectrum.psd(check)
    if not np.any(target_check > 0):
        return ProcessModel(0.0, _empty(), _empty(), 0.0, band, unit, 0.0)
    low, high = spectrum.support_hz
    flat = np.ptp(target_check) <= 1e-12 * np.max(target_check) and low <= f_low_hz and high >= f_high_hz
    rows = getattr(spectrum, "table_frequency_hz", None)
    if flat and rows is not None:  # interior rows of a table could differ from the grid's values
        inside = spectrum.table_psd[(rows >= f_low_hz) & (rows <= f_high_hz)]
        flat = inside.size == 0 or np.ptp(inside) <= 1e-12 * np.max(target_check)
    if flat:
        level = float(target_check[0])
        return ProcessModel(level, _empty(), _empty(), 0.0, band, unit, level)

    f = _log_grid(f_low_hz, f_high_hz, FIT_POINTS_PER_DECADE)
    target = spectrum.psd(f)
    fit = _far_from_zeros(target, f)
    if not np.any(fit):
        fit = target > 0
    zero = target <= 0
    positive = np.flatnonzero(target > 0)
    nearest = positive[np.argmin(np.abs(np.log(f)[:, None] - np.log(f[positive])[None, :]), axis=1)]
    margin = 10.0**CORNER_MARGIN_DECADES
    centres = _log_grid(f_low_hz / 3.0, f_high_hz * 3.0, RESONANCES_PER_DECADE)

    def scaled(columns):
        a_fit = columns[fit] / target[fit, None]
        a_zero = columns[zero] / target[nearest[zero], None]
        norms = np.linalg.norm(a_fit, axis=0)
        # a column living where the target vanishes only leaks (and spoils the LP's scaling): drop it
        norms[(norms == 0) | (np.linalg.norm(a_zero, axis=0) > 1e4 * norms)] = np.inf
        return a_fit / norms, a_zero / norms, norms

    def measured(coef, corners, centres):
        model = _model_from(coef, corners, centres, band, unit)
        error = relative_psd_error(model.psd(check), target_check, check)
        return ProcessModel(model.white_psd, model.rates_per_s, model.variances, error, band, unit,
                            model.independent_white_psd, model.resonance_rates_per_s,
                            model.resonance_variances)

    candidates = []
    if not np.any(zero):
        for density in CORNERS_PER_DECADE:
            corners = _log_grid(f_low_hz / margin, f_high_hz * margin, density)
            a_fit, a_zero, norms = scaled(_basis(f, corners, _empty()))
            candidates.append(measured(_lawson_nnls(a_fit, a_zero) / norms, corners, _empty()))
            if candidates[-1].max_relative_error <= GOOD_ERROR:
                return candidates[-1]
        best = min(candidates, key=lambda m: m.max_relative_error)
        if best.max_relative_error <= LORENTZIAN_TOLERANCE:
            return best
    corners = _log_grid(f_low_hz / margin, f_high_hz * margin, CORNERS_PER_DECADE[0])
    columns = _basis(f, corners, centres)
    a_fit, a_zero, norms = scaled(columns)
    costs = np.ones(columns.shape[1])
    costs[2 * corners.size + 1:] = 3.5  # a resonance draws three or four normals per step
    coef = _lp_fit(a_fit, a_zero, costs)
    coef = _lawson_nnls(a_fit, a_zero) if coef is None else coef
    candidates.append(measured(coef / norms, corners, centres))
    return min(candidates, key=lambda m: m.max_relative_error)


def _noise_seed(seed) -> np.random.SeedSequence:
    if not isinstance(seed, np.random.SeedSequence):
        seed = np.random.SeedSequence(seed)
    return np.random.SeedSequence(seed.entropy, spawn_key=(*seed.spawn_key, NOISE_SPAWN_KEY),
                                  pool_size=seed.pool_size)


def _ou_step_average(x: float) -> tuple[float, float]:
    """(p, q) with p u_n + q e_n the step averages of a unit-variance OU process, x = kappa dt.

    u is the unit AR(1) u_{n+1} = a u_n + sqrt(1 - a^2) e_n; the pair matches the step averages'
    autocovariance R_0 = 2 phi(x), R_m = i1(x)^2 a^(m-1) (spectral factorisation of an ARMA(1,1)).
    """
    a, one_minus_a = math.exp(-x), -math.expm1(-x)
    r0, r1 = 2.0 * float(_phi(x)), float(_i1(x)) ** 2
    low = one_minus_a * 2.0 * float(_psi(x))  # beta - 2 R_1 without cancellation
    high = 2.0 * r1 * (1.0 + a) + r0 * one_minus_a * (1.0 + a)
    variance = 0.5 * (2.0 * r1 + low + math.sqrt(low * high))  # of the AR(1) part
    gain = math.sqrt(variance * one_minus_a * (1.0 + a))
    return math.sqrt(variance), (r1 - a * variance) / gain


#: Gauss–Legendre nodes per panel for the step moments of a resonance (a panel spans |kappa| u <= 2)
_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(16)


def _resonance_step(kappa: complex, amp: complex, h: float):
    """Square roots (2 x 2 and 3 x k) of the stationary state and of the per-step noise of a resonance.

    The complex OU w, dw = -kappa w dt + dW, has E|w|^2 = r, E w^2 = 4 amp - r (Re w then has the
    correlation 2 Re(amp e^{-kappa tau})); per step it needs eta = w_{n+1} - rho w_n and
    D = step average of w minus (1 - rho) w_n / (kappa h), both integrals of dW, whose moments
    follow from E dW dW* = q dt, E dW dW = q' dt by Gauss–Legendre quadrature of stable integrands.
    """
    r = 4.0 * amp.real + 4.0 * abs(amp.imag) * kappa.real / kappa.imag
    pseudo = 4.0 * amp - r
    q, q_pseudo = 2.0 * kappa.real * r, 2.0 * kappa * pseudo
    # u: time before the step's end; beyond u = 40/gamma, exp(-kappa u) < 1e-17 and D's kernel is 1/(kappa h)
    reach = min(h, 40.0 / kappa.real)
    panels = int(min(max(math.ceil(abs(kappa) * reach / 2.0), 1), 4096))
    edges = np.linspace(0.0, reach, panels + 1)
    half = 0.5 * np.diff(edges)[:, None]
    u = (edges[:-1, None] + half * (_NODES + 1.0)).ravel()
    w = (half * _WEIGHTS).ravel()
    if reach < h:
        u, w = np.append(u, h), np.append(w, h - reach)  # the constant tail, one node
    eta_kernel = np.where(u <= reach, np.exp(-kappa * u), 0.0)
    kernels = [eta_kernel, _one_minus_exp(kappa * u) / (kappa * h)]  # eta, D

    def real_cov(moments_conj, moments):  # (Re, Im) covariance from E X Y* and E X Y
        m, pm = moments_conj, moments
        return np.array([[0.5 * (pm + m).real, 0.5 * (pm.imag - m.imag)],
                         [0.5 * (pm.imag + m.imag), 0.5 * (m - pm).real]])

    blocks = [[real_cov(q * np.sum(w * f * g.conj()), q_pseudo * np.sum(w * f * g)) for g in kernels]
              for f in kernels]
    cov = np.block(blocks)[:3, :3]  # Re eta, Im eta, Re D (Im D is never needed)
    values, vectors = np.linalg.eigh(0.5 * (cov + cov.T))
    keep = values > 1e-12 * values.max()
    noise = vectors[:, keep] * np.sqrt(values[keep])
    values, vectors = np.linalg.eigh(real_cov(np.array(r), np.array(pseudo)))
    start = vectors * np.sqrt(np.maximum(values, 0.0))  # (Re w, Im w) = start @ two normals
    return start, noise


def _advance(xi, out, p0, white_col, white_scale, ou_col, ou_a, ou_c, ou_p, ou_q, ou_state,
             res_col, res_rho, res_i1, res_noise, res_k, res_state):  # pragma: no cover - compiled
    # one pass over the normals of particles p0.. (xi: particle, step, normal), step by step
    nw, nou, nres = white_col.size, ou_col.size, res_col.size
    for n in range(xi.shape[1]):  # particles inner: out[n, p0:, :] is contiguous
        for i in range(xi.shape[0]):
            p = p0 + i
            row = xi[i, n]
            for j in range(nw):
                out[n, p, white_col[j]] += white_scale[j] * row[j]
            for j in range(nou):
                e = row[nw + j]
                u = ou_state[p, j]
                out[n, p, ou_col[j]] += ou_p[j] * u + ou_q[j] * e
                ou_state[p, j] = ou_a[j] * u + ou_c[j] * e
            offset = nw + nou
            for r in range(nres):
                eta_re = 0.0
                eta_im = 0.0
                d_re = 0.0
                for m in range(res_k[r]):
                    x = row[offset + m]
                    eta_re += res_noise[r, 0, m] * x
                    eta_im += res_noise[r, 1, m] * x
                    d_re += res_noise[r, 2, m] * x
                offset += res_k[r]
                w = res_state[p, r]
                out[n, p, res_col[r]] += d_re + (res_i1[r] * w).real
                res_state[p, r] = res_rho[r] * w + complex(eta_re, eta_im)


@functools.cache
def _compiled_advance():
    """:func:`_advance` compiled by numba (imported at the first draw, not with this module)."""
    import numba

    return numba.njit(cache=True, nogil=True)(_advance)


class NoiseGenerator:
    """Draws the technical-noise channels step by step, one independent stream per particle.

    Step n's value holds for t in [n dt, (n + 1) dt) and is the exact average over that step of the
    continuous-time process of each channel's :class:`ProcessModel` (so that the integral of the
    noise over a step is right, as for the white part): the independent white part is i.i.d.
    N(0, S / (2 dt)) per step (white noise of one-sided PSD S has the delta-correlation S/2); an
    Ornstein–Uhlenbeck component's step averages p u_n + q xi_n come from the exact AR(1) recursion
    u_{n+1} = a u_n + sqrt(1 - a^2) xi_n, a = exp(-kappa dt), started in its stationary
    distribution (one normal per step: the ARMA(1,1) factor of the averages' autocovariance); a
    high-pass component is the increment (z_{n+1} - z_n) / dt of the exactly sampled OU integral
    z; a resonance is the real part of the complex OU w, w_{n+1} = exp(-kappa dt) w_n + eta_n, and
    of its step average (two or three normals per step). The sequence's one-sided PSD is
    :meth:`ProcessModel.sampled_psd`; it follows :meth:`ProcessModel.psd` for f << 1/dt.

    Each particle's ``numpy.random.Generator`` is seeded from a child of its SeedSequence (spawn key
    extended by :data:`NOISE_SPAWN_KEY`) and draws the stationary start, then per step a fixed
    number of standard normals; the numbers are thus the same however the particles are split into
    chunks, and successive calls of :meth:`draw` continue the streams (``draw(3)`` then ``draw(5)``
    equals ``draw(8)``).

    Parameters
    ----------
    models : dict of str to ProcessModel
        By channel name (:data:`CHANNELS`); absent channels are zero.
    dt_s : float
        Step [s].
    seed_sequences : sequence of numpy.random.SeedSequence
        One per particle (an int is taken as ``SeedSequence(int)``).
    """

    def __init__(self, models: dict[str, ProcessModel], *, dt_s: float, seed_sequences):
        unknown = sorted(set(models) - set(CHANNELS))
        if unknown:
            raise ConfigError(f"NoiseGenerator: unknown channels {unknown}; expected some of {CHANNELS}")
        self.dt_s = dt = float(dt_s)
        if not (dt > 0 and math.isfinite(dt)):
            raise ConfigError(f"dt_s: got {dt:g} s, expected a finite step > 0 s")
        self.models = dict(models)
        white, ou, res = [], [], []
        for name, model in self.models.items():
            column = CHANNELS.index(name)
            if model.independent_white_psd > 0:
                white.append((column, math.sqrt(model.independent_white_psd / (2.0 * dt))))
            for kappa, variance in zip(model.rates_per_s, model.variances, strict=True):
                a, c = math.exp(-kappa * dt), math.sqrt(-math.expm1(-2.0 * kappa * dt))
                if variance < 0:  # the increment of the unit OU u scaled to the high-pass integral
                    scale = math.sqrt(-variance / kappa**2) / dt
                    p, q = scale * (a - 1.0), scale * c
                else:
                    p, q = (math.sqrt(variance) * x for x in _ou_step_average(kappa * dt))
                ou.append((column, a, c, p, q))
            for kappa, amp in zip(model.resonance_rates_per_s, model.resonance_variances, strict=True):
                start, noise = _resonance_step(complex(kappa), complex(amp), dt)
                res.append((column, complex(np.exp(-kappa * dt)), complex(_i1(kappa * dt)), start, noise))
        self._white = (np.array([c for c, _ in white], dtype=np.int64), np.array([v for _, v in white]))
        self._ou = tuple(np.array([item[i] for item in ou], dtype=np.int64 if i == 0 else float)
                         for i in range(5))
        k = np.array([item[4].shape[1] for item in res], dtype=np.int64)
        noise = np.zeros((len(res), 3, max(k, default=0)))
        for j, item in enumerate(res):
            noise[j, :, :k[j]] = item[4]
        self._res = (np.array([item[0] for item in res], dtype=np.int64),
                     np.array([item[1] for item in res], dtype=complex),
                     np.array([item[2] for item in res], dtype=complex), noise, k)
        self._n_normals = len(white) + len(ou) + int(k.sum())
        self._rngs = [np.random.default_rng(_noise_seed(s)) for s in seed_sequences]
        n_start = len(ou) + 2 * len(res)
        start = np.array([rng.standard_normal(n_start) for rng in self._rngs])
        start = start.reshape(len(self._rngs), n_start)
        self._ou_state = start[:, :len(ou)].copy()  # the unit AR(1) of each component
        self._res_state = np.zeros((len(self._rngs), len(res)), dtype=complex)
        for j, (_, _, _, root, _) in enumerate(res):
            re_im = start[:, len(ou) + 2 * j:len(ou) + 2 * j + 2] @ root.T
            self._res_state[:, j] = re_im[:, 0] + 1j * re_im[:, 1]
        self.steps_drawn = 0

    @property
    def n_particles(self) -> int:
        """Number of particles (streams)."""
        return len(self._rngs)

    def draw(self, n_steps: int) -> np.ndarray:
        """The next ``n_steps`` values of every channel: shape (n_steps, n_particles, 4), float64.

        Columns in :data:`CHANNELS` order (rad, 1, m, m); absent channels are 0.
        """
        n_steps = int(n_steps)
        if n_steps < 0:
            raise ConfigError(f"n_steps: got {n_steps}, expected >= 0")
        out = np.zeros((n_steps, self.n_particles, len(CHANNELS)))
        if n_steps == 0 or self._n_normals == 0 or self.n_particles == 0:
            return out
        block = max(1, BLOCK_BYTES // (8 * n_steps * self._n_normals))
        for p0 in range(0, self.n_particles, block):
            p1 = min(p0 + block, self.n_particles)
            xi = np.empty((p1 - p0, n_steps, self._n_normals))
            for i in range(p1 - p0):  # each particle's stream, step by step: chunking does not matter
                self._rngs[p0 + i].standard_normal(out=xi[i])
            _compiled_advance()(xi, out, p0, *self._white, *self._ou, self._ou_state, *self._res,
                                self._res_state)
        self.steps_drawn += n_steps
        return out
