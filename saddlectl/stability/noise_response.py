"""Technical noise on the linearised trap: the white response (exact) and the one dispatch.

The noise model (sources, levels, the result :class:`~saddlectl.stability.noise_model.NoiseResponse`)
is :mod:`saddlectl.stability.noise_model`; coloured spectra are :mod:`saddlectl.stability.coloured_noise`.
:func:`technical_noise_response` sends a set of spectra to the one or the other (white spectra:
exact here; otherwise second order); :func:`setup_noise_response` does so for the setup's own
``noise:`` section.

White noise (exact)
    The second moments ``P = <x x^T>`` about the equilibrium obey the generalised Lyapunov equation

        dP/dt = A P + P A^T + (S_I / 2) M_I P M_I^T + (S_phi / 2) M_phi P M_phi^T
                + sum_a (S_a / 2) G_a G_a^T + Q0,

    Itô and Stratonovich readings agreeing because ``M^2 = 0`` (each ``M`` maps positions to
    accelerations only). It is a linear periodic ODE for ``vec P`` (period of the drive, ``pi / Omega``
    for the ideal trap, any ellipticity and commensurate modulation included): one period of
    Magnus-6 steps (:func:`~saddlectl.linalg.magnus.magnus6_step`) of the affine system gives the
    monodromy ``Phi`` of the second moments and the periodic stationary covariance
    ``vec P(0) = (I - Phi)^-1 q``. The second moments are mean-square stable iff the spectral
    radius of ``Phi`` is below 1; :func:`ms_stability_limit` finds the white level where it reaches 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from saddlectl.errors import ConfigError
from saddlectl.frames import frame_transform, inverse_frame_transform
from saddlectl.linalg.magnus import magnus6_nodes, magnus6_step, transition_product
from saddlectl.physics.technical_noise import technical_noise
from saddlectl.quantum.normal_modes import normal_modes
from saddlectl.stability.coloured_noise import coloured_response
from saddlectl.stability.lab_frame import PeriodicLinearModel
from saddlectl.stability.noise_model import (
    MULTIPLICATIVE,
    SOURCES,
    NoiseLevels,
    NoiseResponse,
    additive_diffusion,
    occupation_rates,
    optical_derivative,
    optical_part,
    require_trapping,
    trapping_system,
    white_levels,
)

__all__ = [
    "ClosedLoopNoiseResponse",
    "closed_loop_response",
    "ms_stability_limit",
    "periodic_stationary_covariance",
    "second_moments",
    "setup_noise_response",
    "technical_noise_response",
    "white_response",
]

#: at least this many Magnus steps per period, and h ||L|| <= _STEP_NORM for the second moments
_MIN_STEPS = 96
_STEP_NORM = 0.05


# ------------------------------------------------------------------------------- the noise terms
def _noise_terms(system: PeriodicLinearModel, t: np.ndarray, phase_variance_rad2: float = 0.0):
    """``A, M_I, M_phi, G`` (lab frame, SI) at times ``t``: see :mod:`saddlectl.stability.noise_model`."""
    d = system.drive
    theta, power = d.theta(t), d.power_scale(t)
    optical = optical_part(system.series, theta, phase_variance_rad2=phase_variance_rad2)
    a = system.series.base + power[..., None, None] * optical
    m_rin = power[..., None, None] * optical
    m_phase = power[..., None, None] * optical_derivative(system.series, theta,
                                                          phase_variance_rad2=phase_variance_rad2)
    g = -m_rin[..., :, :2]
    return a, m_rin, m_phase, g


# ----------------------------------------------------------------------------- white, exact
class _SecondMoments:
    """One period of the affine second-moment ODE of the scaled state, at fixed white levels."""

    def __init__(self, model, system: PeriodicLinearModel, levels: NoiseLevels, recoil: bool | None):
        self.system = system
        self.scale = system.scale
        period = system.period_s
        a_mid, *_ = _noise_terms(system, np.array([0.0]), levels.phase_variance_rad2)
        norm = 2.0 * np.linalg.norm(a_mid[0] * (self.scale[None, :] / self.scale[:, None]), 2)
        self.n_steps = max(_MIN_STEPS, math.ceil(period * norm / _STEP_NORM))
        self.h = period / self.n_steps
        self.times = np.arange(self.n_steps) * self.h
        self.levels = levels
        self.q0 = additive_diffusion(model, recoil)

    def _scaled(self, t):
        s = self.scale
        a, m_rin, m_phase, g = _noise_terms(self.system, t, self.levels.phase_variance_rad2)
        sim = s[None, :] / s[:, None]
        return a * sim, m_rin * sim, m_phase * sim, g / s[:, None]

    def injection(self, t, covariance_scaled, *, source: str) -> np.ndarray:
        """Noise injection ``dP/dt`` of one source at times ``t`` (scaled state), given ``P``."""
        _, m_rin, m_phase, g = self._scaled(t)
        lv = self.levels
        if source == "relative_intensity":
            return 0.5 * lv.relative_intensity * m_rin @ covariance_scaled @ np.swapaxes(m_rin, -1, -2)
        if source == "rotation_phase":
            return 0.5 * lv.rotation_phase * m_phase @ covariance_scaled @ np.swapaxes(m_phase, -1, -2)
        weights = 0.5 * np.asarray(lv.pointing)
        return np.einsum("a,...ia,...ja->...ij", weights, g, g)

    def generator(self, t) -> np.ndarray:
        """(..., 37, 37) generator of ``[vec P, 1]`` at times ``t`` (row-major vec)."""
        a, m_rin, m_phase, g = self._scaled(t)
        eye = np.eye(6)
        lv = self.levels
        op = (np.einsum("...ij,kl->...ikjl", a, eye) + np.einsum("ij,...kl->...ikjl", eye, a)
              + 0.5 * lv.relative_intensity * np.einsum("...ij,...kl->...ikjl", m_rin, m_rin)
              + 0.5 * lv.rotation_phase * np.einsum("...ij,...kl->...ikjl", m_phase, m_phase))
        shape = a.shape[:-2]
        out = np.zeros((*shape, 37, 37))
        out[..., :36, :36] = op.reshape(*shape, 36, 36)
        s = self.scale
        q = self.q0 / (s[:, None] * s[None, :])
        q = q + np.einsum("a,...ia,...ja->...ij", 0.5 * np.asarray(lv.pointing), g, g)
        out[..., :36, 36] = q.reshape(*shape, 36)
        return out

    def steps(self) -> np.ndarray:
        nodes = magnus6_nodes(self.times, self.h)  # (n, 3)
        return magnus6_step(self.generator(nodes), self.h)

    def solve(self):
        """(spectral radius of the monodromy, covariances at the step times (n, 6, 6) scaled or None)."""
        steps = self.steps()
        full = transition_product(steps)
        phi, q = full[:36, :36], full[:36, 36]
        radius = float(np.max(np.abs(np.linalg.eigvals(phi))))
        if radius >= 1.0:
            return radius, None
        p0 = np.linalg.solve(np.eye(36) - phi, q)
        states = np.empty((self.n_steps, 37))
        z = np.append(p0, 1.0)
        for n in range(self.n_steps):
            states[n] = z
            z = steps[n] @ z
        cov = states[:, :36].reshape(-1, 6, 6)
        return radius, 0.5 * (cov + np.swapaxes(cov, -1, -2))


def _to_si(scale, cov_scaled):
    return cov_scaled * (scale[:, None] * scale[None, :])


def _rotating(system, t, cov_si):
    d = system.drive
    tinv = inverse_frame_transform(d.theta(t), d.omega(t))
    return tinv @ cov_si @ np.swapaxes(tinv, -1, -2)


def _stationary(model, omega_rad_s: float, levels: NoiseLevels, recoil):
    """(system, solver, scaled periodic covariance or None, mean-square growth rate [1/s])."""
    system = trapping_system(model, omega_rad_s)
    solver = _SecondMoments(model, system, levels, recoil)
    radius, cov = solver.solve()
    growth = math.log(radius) / system.period_s if radius > 0 else -math.inf
    return system, solver, cov, growth


def white_response(model, omega_rad_s: float, levels: NoiseLevels, *, recoil: bool | None = None,
                   reference_covariance=None) -> NoiseResponse:
    """Stationary covariance, per-mode heating and mean-square stability with white technical noise.

    Exact for the linearised trap (module docstring), for any ellipticity and commensurate
    modulation of the setup.

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Mean rotation rate [rad/s].
    levels : NoiseLevels
        White one-sided PSDs of the sources.
    recoil : bool, optional
        Include photon-recoil force noise (default: the setup's ``forces.photon_recoil``).
    reference_covariance : ndarray (6, 6), optional
        Rotating-frame covariance ``[r', v']`` [SI] at which the heating rates are evaluated
        (default: the stationary state without technical noise).

    Returns
    -------
    NoiseResponse
    """
    require_trapping(model, omega_rad_s)
    modes = normal_modes(model, omega_rad_s)
    system, solver, cov, growth = _stationary(model, omega_rad_s, levels, recoil)
    if reference_covariance is None:
        _, ref_scaled = _SecondMoments(model, system, NoiseLevels(), recoil).solve()
        if ref_scaled is None:
            raise ConfigError(f"omega_rad_s: {omega_rad_s:.6g} rad/s: the second moments grow "
                              "without technical noise; expected a setup that traps")
    else:
        ref_rot = np.asarray(reference_covariance, float)
        if ref_rot.shape != (6, 6):
            raise ConfigError(f"reference_covariance: expected shape (6, 6), got {ref_rot.shape}")
        d = system.drive
        tr = frame_transform(d.theta(solver.times), d.omega(solver.times))
        ref_si = tr @ ref_rot @ np.swapaxes(tr, -1, -2)
        ref_scaled = ref_si / (solver.scale[:, None] * solver.scale[None, :])
    reference_rot = _rotating(system, solver.times, _to_si(solver.scale, ref_scaled))
    rates = {}
    for source in SOURCES:
        inj = _to_si(solver.scale, solver.injection(solver.times, ref_scaled, source=source))
        inj_rot = _rotating(system, solver.times, inj)
        rates[source] = occupation_rates(modes, inj_rot.mean(axis=0))
    if cov is None:
        nan = np.full((6, 6), np.nan)
        cov_lab, cov_rot, cov_t0, occ = nan, nan, nan, np.full(3, np.nan)
    else:
        cov_si = _to_si(solver.scale, cov)
        cov_lab, cov_t0 = cov_si.mean(axis=0), cov_si[0]
        cov_rot = _rotating(system, solver.times, cov_si).mean(axis=0)
        occ = modes.occupations(cov_rot)
    return NoiseResponse(
        method="white noise: periodic generalised Lyapunov equation (exact, linear plant)",
        omega_rad_s=float(omega_rad_s), modes=modes, ms_stable=cov is not None,
        growth_rate_per_s=growth, covariance_lab=cov_lab, covariance_rotating=cov_rot,
        occupations=occ, reference_occupations=modes.occupations(reference_rot.mean(axis=0)),
        covariance_lab_t0=cov_t0, heating_rates_quanta_per_s=rates)


def periodic_stationary_covariance(model, omega_rad_s: float, *, levels: NoiseLevels | None = None,
                                   recoil: bool | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """Lab-frame stationary covariance of the periodic linearisation, for any focus.

    The same periodic generalised Lyapunov solution as :func:`white_response`, without its normal
    modes (which a focus that changes shape as it turns, a linearly polarised vectorial one, does
    not have): only the second moments.

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Rotation rate [rad/s].
    levels : NoiseLevels, optional
        White technical noise (default none: gas and recoil only).
    recoil : bool, optional
        Include photon-recoil force noise (default: the setup's ``forces.photon_recoil``).

    Returns
    -------
    covariance_mean : ndarray (6, 6)
        Lab covariance of [r, v] [SI] averaged over the period (NaN if not mean-square stable).
    covariance_t0 : ndarray (6, 6)
        The periodic covariance at theta = 0 (NaN likewise).
    growth_rate_per_s : float
        log(spectral radius of the second-moment monodromy) / period [1/s] (< 0: stable).
    """
    _, solver, cov, growth = _stationary(model, omega_rad_s,
                                         NoiseLevels() if levels is None else levels, recoil)
    if cov is None:
        nan = np.full((6, 6), np.nan)
        return nan, nan, growth
    cov_si = _to_si(solver.scale, cov)
    return cov_si.mean(axis=0), cov_si[0], growth


def ms_stability_limit(model, omega_rad_s: float, *, source: str = "relative_intensity",
                       recoil: bool | None = None, rtol: float = 1e-6) -> float:
    """White one-sided PSD of one multiplicative source at which mean-square stability is lost.

    Bisection (in log) on the spectral radius of the second-moment monodromy (module docstring).

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Mean rotation rate [rad/s].
    source : {"relative_intensity", "rotation_phase"}
        The noise source; the limit is in 1/Hz or rad^2/Hz.
    recoil : bool, optional
        As for :func:`white_response` (additive noise does not move the limit).
    rtol : float
        Relative accuracy of the limit.

    Returns
    -------
    float
        The limit (``inf`` if none below 1e6 of the source's unit).
    """
    if source not in MULTIPLICATIVE:
        raise ConfigError(f"source: got {source!r}, expected one of {', '.join(MULTIPLICATIVE)} "
                          "(additive pointing noise cannot destabilise the second moments)")
    system = trapping_system(model, omega_rad_s)

    def radius(level: float) -> float:
        solver = _SecondMoments(model, system, NoiseLevels.only(source, level), recoil)
        full = transition_product(solver.steps())
        return float(np.max(np.abs(np.linalg.eigvals(full[:36, :36]))))

    if radius(0.0) >= 1.0:
        require_trapping(model, omega_rad_s)
        raise ConfigError(f"omega_rad_s: {omega_rad_s:.6g} rad/s: the second moments grow "
                          "without technical noise; expected a setup that traps")
    lo, hi = 0.0, 1e-20
    while radius(hi) < 1.0:
        lo, hi = hi, hi * 10.0
        if hi > 1e6:
            return math.inf
    while hi - lo > rtol * hi:
        mid = math.sqrt(lo * hi) if lo > 0 else hi / 10.0
        if radius(mid) < 1.0:
            lo = mid
        else:
            hi = mid
        if hi < 1e-30:
            return 0.0
    return 0.5 * (lo + hi)


def second_moments(model, omega_rad_s: float, levels: NoiseLevels, covariance_lab, times_s, *,
                   recoil: bool | None = None) -> np.ndarray:
    """Lab-frame second moments ``<x x^T>`` about the equilibrium at ``times_s`` from those at 0.

    The white-noise equation of the module docstring integrated exactly (Magnus-6 steps of the
    periodic system; the step times are those of one period, repeated), for transients such as
    the heating of a prepared state.

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Mean rotation rate [rad/s].
    levels : NoiseLevels
        White one-sided PSDs of the sources.
    covariance_lab : ndarray (6, 6)
        Lab-frame second moments at t = 0 [SI].
    times_s : array of floats
        Non-negative output times [s].
    recoil : bool, optional
        As for :func:`white_response`.

    Returns
    -------
    ndarray (n_times, 6, 6)
    """
    system = trapping_system(model, omega_rad_s)
    solver = _SecondMoments(model, system, levels, recoil)
    times = np.asarray(times_s, float)
    if times.ndim != 1 or np.any(times < 0) or not np.all(np.isfinite(times)):
        raise ConfigError("times_s: expected a 1-d array of finite times >= 0 s")
    steps = solver.steps()
    full = transition_product(steps)
    p0 = np.asarray(covariance_lab, float) / (solver.scale[:, None] * solver.scale[None, :])
    out = np.empty((times.size, 6, 6))
    for i, t in enumerate(times):
        periods, rest = divmod(t, system.period_s)
        z = np.linalg.matrix_power(full, int(periods)) @ np.append(p0.ravel(), 1.0)
        n_full, frac = divmod(rest / solver.h, 1.0)
        for n in range(int(n_full)):
            z = steps[n] @ z
        if frac > 1e-12:
            part = magnus6_step(solver.generator(magnus6_nodes(np.array([int(n_full) * solver.h]),
                                                               frac * solver.h)), frac * solver.h)
            z = part[0] @ z
        out[i] = _to_si(solver.scale, z[:36].reshape(6, 6))
    return 0.5 * (out + np.swapaxes(out, -1, -2))


def technical_noise_response(model, omega_rad_s: float, spectra, *, bandwidth_hz: float = 0.0,
                             recoil: bool | None = None, reference_covariance=None) -> NoiseResponse:
    """The stationary response to technical-noise spectra: the one dispatch of white and coloured noise.

    Spectra that are all white (flat, unbanded: :func:`~saddlectl.stability.noise_model.white_levels`)
    go to :func:`white_response` (exact, any setup); otherwise to
    :func:`~saddlectl.stability.coloured_noise.coloured_response` (second order, the ideal trap only).

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Mean rotation rate [rad/s].
    spectra : mapping
        By channel (``relative_intensity``, ``rotation_phase``, ``pointing_x``, ``pointing_y``), each
        a :class:`~saddlectl.physics.technical_noise.Spectrum` (one-sided PSD per Hz).
    bandwidth_hz : float
        Upper edge of white phase noise [Hz]: its variance ``S bandwidth_hz`` averages the saddle over
        angle (default 0: left out).
    recoil : bool, optional
        Include photon-recoil force noise (default: the setup's ``forces.photon_recoil``).
    reference_covariance : ndarray (6, 6), optional
        Rotating-frame covariance [SI] for the heating rates (default: stationary without
        technical noise).

    Returns
    -------
    NoiseResponse

    Raises
    ------
    ConfigError
        Coloured spectra on a setup with ellipticity or modulation.
    """
    levels = white_levels(spectra, bandwidth_hz=bandwidth_hz)
    if levels is not None:
        return white_response(model, omega_rad_s, levels, recoil=recoil,
                              reference_covariance=reference_covariance)
    return coloured_response(model, omega_rad_s, spectra, recoil=recoil,
                             reference_covariance=reference_covariance)


def setup_noise_response(model, omega_rad_s: float, *, reference_covariance=None,
                         recoil: bool | None = None) -> NoiseResponse | None:
    """:func:`technical_noise_response` to the setup's own ``noise:`` section (None if it has none).

    The phase noise's averaging of the saddle, which needs its bandwidth, is left out of white spectra.

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Mean rotation rate [rad/s].
    reference_covariance : ndarray (6, 6), optional
        Rotating-frame covariance [SI] for the heating rates (default: stationary without
        technical noise).
    recoil : bool, optional
        Include photon-recoil force noise (default: the setup's ``forces.photon_recoil``).

    Raises
    ------
    ConfigError
        Coloured spectra on a setup with ellipticity or modulation.
    """
    spectra = technical_noise(model.setup).spectra
    if not spectra:
        return None
    return technical_noise_response(model, omega_rad_s, spectra, recoil=recoil,
                          reference_covariance=reference_covariance)


@dataclass(frozen=True, eq=False)
class ClosedLoopNoiseResponse:
    """Stationary state of a rotating-frame LTI feedback loop with white technical noise.

    Attributes
    ----------
    covariance : ndarray (12, 12)
        Covariance of ``[x'; x_hat']`` (rotating frame, about the equilibrium) [SI]; NaN when
        not mean-square stable.
    plant_covariance : ndarray (6, 6)
        Its plant block ``<x' x'^T>``.
    occupations : ndarray (3,)
        Occupation per normal mode of the plant state.
    ms_stable : bool
        Mean-square stability of the loop with the noise.
    growth_rate_per_s : float
        Largest real part of the second-moment operator [1/s].
    """

    covariance: np.ndarray
    plant_covariance: np.ndarray
    occupations: np.ndarray
    ms_stable: bool
    growth_rate_per_s: float


def closed_loop_response(model, design, levels: NoiseLevels) -> ClosedLoopNoiseResponse:
    """White technical noise on a rotating-frame LTI LQG loop (the design's Lyapunov model, extended).

    The loop ``[x'; x_hat']`` of :meth:`design.closed_loop_matrix` (an
    :class:`~saddlectl.control.lqg.LqgDesign`, whose noise model is rotation-averaged) with the
    noise acting on the plant only: RIN and phase noise multiply the plant's optical part
    (``M' = dJ(0)`` and ``d dJ / d theta`` at theta = 0, the rotating axes), pointing adds
    ``G' delta'`` with the lab-fixed pointing PSD averaged over a turn; the phase noise's variance
    averages the plant's saddle over angle (:func:`optical_part`), not the estimator's model. The
    generalised Lyapunov equation ``(A (x) I + I (x) A + sum (S/2) M (x) M) vec P + vec Q = 0`` is
    exact for white noise (``M^2 = 0``).

    Parameters
    ----------
    model : TrapModel
        The setup the design is for.
    design : LqgDesign
        The loop (``A, B, C, K, L, W, V``, ``omega_rad_s``).
    levels : NoiseLevels
        White one-sided PSDs of the sources.

    Returns
    -------
    ClosedLoopNoiseResponse
    """
    omega = float(design.omega_rad_s)
    series = trapping_system(model, omega).series
    zero = np.array(0.0)
    optical = optical_part(series, zero, phase_variance_rad2=levels.phase_variance_rad2)
    derivative = optical_derivative(series, zero, phase_variance_rad2=levels.phase_variance_rad2)
    a_cl = np.array(design.closed_loop_matrix(), float)
    a_cl[:6, :6] += optical - series.optical(zero)
    n = a_cl.shape[0]
    m_rin, m_phase, g = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, 2))
    m_rin[:6, :6], m_phase[:6, :6], g[:6] = optical, derivative, -optical[:, :2]
    q = np.zeros((n, n))
    q[:6, :6] = design.W
    q[6:, 6:] = design.L @ design.V @ design.L.T
    q += 0.25 * (levels.pointing[0] + levels.pointing[1]) * g @ g.T  # lab axes turn-averaged
    # the scaled state [r, v / omega_s] of both blocks keeps the Kronecker system well conditioned
    scale = np.tile(np.array([1.0, 1.0, 1.0, *([series.rate_scale_rad_s] * 3)]), n // 6)
    sim = scale[None, :] / scale[:, None]
    a_s, mr_s, mp_s = a_cl * sim, m_rin * sim, m_phase * sim
    q_s = q / (scale[:, None] * scale[None, :])
    eye = np.eye(n)
    op = (np.kron(a_s, eye) + np.kron(eye, a_s) + 0.5 * levels.relative_intensity * np.kron(mr_s, mr_s)
          + 0.5 * levels.rotation_phase * np.kron(mp_s, mp_s))
    growth = float(np.max(np.linalg.eigvals(op).real))
    modes = normal_modes(model, omega)
    if growth >= 0:
        nan = np.full((n, n), np.nan)
        return ClosedLoopNoiseResponse(nan, nan[:6, :6], np.full(3, np.nan), False, growth)
    p = np.linalg.solve(op, -q_s.ravel()).reshape(n, n) * (scale[:, None] * scale[None, :])
    p = 0.5 * (p + p.T)
    return ClosedLoopNoiseResponse(p, p[:6, :6], modes.occupations(p[:6, :6]), True, growth)
