"""Force sensitivity of the trapped particle along the lab axes: the lab-frame response and the added noise.

Conventions: lab axes x, y, z; rotating axes x', y' turned by theta = Omega t (theta(0) = 0, the
result does not depend on it); every PSD here is one-sided per Hz (force [N^2/Hz], position
[m^2/Hz]), a white noise of one-sided PSD S having the delta-correlation S/2. The setup's strengths
of :class:`~saddlectl.model.TrapModel` are two-sided; the one-sided ones (2x) are its
``*_one_sided`` properties.

Lab-frame response of a rotating system
---------------------------------------
The linearised motion is time invariant in the rotating frame, ``dx'/dt = A x' + B F'`` with
``F' = R(theta)^T F`` the force in rotating components and the lab position ``r = R(theta) C x'``.
Its rotating-frame susceptibility is ``G'(w) = C (i w - A)^-1 B`` (3 x 3, [m/N]). Split the rotation
into circular parts, ``R(theta) = e^{i theta} M_+ + e^{-i theta} M_- + P_0`` with
``M_+- = [[1, +-i, 0], [-+i, 1, 0], [0, 0, 0]] / 2`` (projectors on the lab circular components
``zeta = x + i y`` and ``zeta*``) and ``P_0 = e_z e_z^T``; then ``R^T = e^{i theta} M_- +
e^{-i theta} M_+ + P_0``. A lab force ``F e^{i w t}`` is ``F' = [e^{i(w + Omega)t} M_- +
e^{i(w - Omega)t} M_+ + e^{i w t} P_0] F`` in the rotating frame; each term goes through ``G'`` at
its own frequency and is turned back by ``R(theta)``, so the lab response is periodic:

    r(t) = sum_k H_k(w) F e^{i (w + k Omega) t},    H_k(w) = sum_{s_a + s_b = k} M_a G'(w + s_b Omega) N_b,

with ``(M_a, s_a)`` in ``{(M_+, 1), (M_-, -1), (P_0, 0)}``, ``(N_b, s_b)`` in ``{(M_-, 1), (M_+, -1),
(P_0, 0)}`` and ``k`` in ``-2..2`` (``k = +-1`` only if z couples to x', y'). In circular
components (``zeta = e^{i Omega t} zeta'``, as in
:func:`saddlectl.simulator.analysis.lab_psd_from_rotating`) the response at the drive frequency is::

    H_0(w) = M_+ G'(w - Omega) M_+ + M_- G'(w + Omega) M_- + P_0 G'(w) P_0,
    H_0,xx(w) = H_0,yy(w) = [g_+(w - Omega) + g_+(-w - Omega)^*] / 2,   H_0,zz(w) = G'_zz(w),

``g_+ = [G'_x'x' + G'_y'y' + i (G'_y'x' - G'_x'y')] / 2`` the response of ``zeta'`` to
``F'_x + i F'_y``. ``H_0`` is the *lab-frame response* of this module; the tone also appears at the
sidebands ``w +- 2 Omega`` (``H_+-2 = M_+- G'(w +- Omega) M_-+``). :class:`LabHarmonicResponse`
stores the gains indexed by the *output* frequency, ``T_k(f) = H_k(f - k Omega / 2 pi)``: what a lab
input at ``f - k Omega / 2 pi`` gives at ``f``, for which the rotating-frame frequency is
``f - s_a Omega / 2 pi`` (it depends only on the output-side projector).

Time-averaged PSD
-----------------
A lab-frame stationary white input (the gas and recoil forces, the detector imprecision; they are
stationary in the lab even when anisotropic, e.g. the recoil) drives a cyclostationary output whose
time-averaged one-sided PSD is ``S_out(f) = sum_k T_k(f) diag(S_in) T_k(f)^H`` (inputs at different
frequencies are uncorrelated). For an isotropic transverse input this is
:func:`~saddlectl.simulator.analysis.lab_psd_from_rotating`; for the anisotropic recoil it is exact
where the rotating-frame shortcut with a diagonal rotating-frame PSD is not.

Force-referred noise
--------------------
Along lab axis i, with ``S_y,i`` the time-averaged one-sided PSD of the *measured* position
(noise forces through the trap, plus imprecision, plus with feedback the imprecision fed back):

    S_F,i(f) = S_y,i(f) / |H_0,ii(f)|^2   [N^2/Hz],

split into its sources (each through its own path, summed to the total):

* ``thermal``: the gas, one-sided input ``4 m gamma k_B T`` on every axis. Referred to force along
  x it is *at least* the input (the k = 0, j = x path alone gives it exactly) and in general more:
  x mixes x' and y' through the rotation, so the gas force along y (through ``H_0,xy``) and the
  forces at the sidebands ``f -+ 2 Omega / 2 pi`` (through ``T_+-2``) also land at f along x.
  What is reported is that referred contribution; the input ``4 m gamma k_B T`` is
  :attr:`ForceNoiseSources.thermal_N2_per_hz`.
* ``backaction`` and ``recoil``: the photon-recoil force ``S_rec,i`` (one-sided
  :attr:`~saddlectl.model.TrapModel.recoil_force_psd_one_sided`) split by the detection
  efficiency eta_i: ``backaction = eta_i S_rec,i`` is the recoil of the photons that carry the
  detected information, conjugate to the imprecision ``S_imp,i = hbar^2 / (eta_i S_rec,i)``
  (one-sided) so that ``S_imp S_ba = hbar^2`` (one-sided; ``hbar^2/4`` two-sided): the
  Heisenberg limit of a continuous position measurement; ``recoil = (1 - eta_i) S_rec,i`` is the
  recoil of the photons scattered into undetected modes (an unobserved measurement, i.e. extra
  force noise). Counting all of the recoil as backaction (another common convention) is the sum of
  the two, and the total is the same.
* ``imprecision``: the detector's white position noise ``S_imp,i`` divided by ``|H_0,ii|^2``
  (without feedback); with feedback the imprecision also drives the particle through the
  estimator and controller, which is included.

With feedback (an LTI LQG in the rotating frame, e.g. :func:`saddlectl.control.lqg.design_lti_lqg`)
the loop of plant and Kalman–Bucy estimator is again time invariant in the rotating frame (state
``[x'; x_hat']``, matrix ``design.closed_loop_matrix()``); forces enter through ``[B; 0]``, the
imprecision in rotating components ``R^T m`` through ``[0; L]``, and the measured lab position is
``R C x' + m`` (a unit feed-through of ``m``). ``H_0`` is then the closed-loop response, the one
an applied force would be read through. Feedback on an in-loop measurement changes the response
and the measured PSD alike: along the decoupled axis z the force-referred noise is exactly that of
the free trap (a single loop), while along x, y the loop mixes the axes and the per-axis figure
changes (it is not a gain in information).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import constants as sc
from scipy import optimize

from saddlectl.errors import ConfigError, SolverError

__all__ = [
    "FORCE_NOISE_SOURCES",
    "HARMONICS",
    "ForceNoiseMinimum",
    "ForceNoiseSources",
    "ForceSensitivity",
    "LabHarmonicResponse",
    "force_noise_sources",
    "force_sensitivity",
    "lab_harmonic_response",
    "minimum_force_noise",
    "standard_quantum_limit_N2_per_hz",
    "tone_steady_state",
]

#: Sideband index k of the lab response: a lab input at f - k Omega / 2 pi reaches the output at f.
HARMONICS = (-2, -1, 0, 1, 2)
#: The contributions of a :class:`ForceSensitivity`, in the order of its arrays.
FORCE_NOISE_SOURCES = ("thermal", "recoil", "backaction", "imprecision")
AXES = ("x", "y", "z")

_M_PLUS = 0.5 * np.array([[1.0, 1j, 0.0], [-1j, 1.0, 0.0], [0.0, 0.0, 0.0]])
_M_MINUS = _M_PLUS.conj()
_P_ZERO = np.diag([0.0, 0.0, 1.0]).astype(complex)
#: (output-side projector, its sign s_a), (input-side projector, its sign s_b)
_OUTPUT_PARTS = ((_M_PLUS, 1), (_M_MINUS, -1), (_P_ZERO, 0))
_INPUT_PARTS = ((_M_MINUS, 1), (_M_PLUS, -1), (_P_ZERO, 0))
#: largest condition number of the eigenvector matrix for the resolvent by eigendecomposition
_EIGEN_COND_MAX = 1e4
_SINGULAR = ("the rotating-frame susceptibility is singular at one of the frequencies (an "
             "undamped mode); move the frequency grid")


# ------------------------------------------------------------------------------ lab response
@dataclass(frozen=True)
class LabHarmonicResponse:
    """Harmonic transfer matrices of a rotating-frame LTI system seen from the lab (module docstring).

    Attributes
    ----------
    frequency_hz : ndarray (n,)
        Output (lab) frequencies f [Hz].
    omega_rad_s : float
        Rotation rate Omega [rad/s].
    harmonics : tuple of int
        :data:`HARMONICS`, the index k of :attr:`gain`.
    gain : ndarray (n, 5, 3, 3), complex
        ``T_k(f)``: lab output along i at f per unit lab input along j at ``f - k Omega / 2 pi``
        [output unit per input unit, e.g. m/N].
    """

    frequency_hz: np.ndarray
    omega_rad_s: float
    harmonics: tuple[int, ...]
    gain: np.ndarray

    @property
    def direct(self) -> np.ndarray:
        """``H_0(f)`` (n, 3, 3): the response at the drive frequency [output per input unit]."""
        return self.gain[:, self.harmonics.index(0)]

    def time_averaged_psd(self, input_psd) -> np.ndarray:
        """Time-averaged PSD (n, 3) of the lab outputs for a stationary white lab input.

        Parameters
        ----------
        input_psd : array_like (3,)
            One-sided PSD of the input along lab x, y, z [input unit^2/Hz], uncorrelated axes.

        Returns
        -------
        ndarray (n, 3)
            One-sided PSD along lab x, y, z [output unit^2/Hz], averaged over the rotation.
        """
        s = np.broadcast_to(np.asarray(input_psd, float), (3,))
        return np.einsum("nkij,j->ni", np.abs(self.gain) ** 2, s)


def _scaled(a, b, c, rate):
    """Rescale velocity-like states by ``rate`` (state = [positions, velocities] blocks of 3)."""
    n = a.shape[0]
    d = np.ones(n)
    for start in range(3, n, 6):
        d[start:start + 3] = rate
    return a * (d[None, :] / d[:, None]), b / d[:, None], c * d[None, :]


def _solved_gain(a, b, c, w_rad_s: np.ndarray) -> np.ndarray:
    """G'(w) = C (i w - A)^-1 B by one linear solve per frequency (len(w), p, m)."""
    lhs = 1j * w_rad_s[:, None, None] * np.eye(a.shape[0]) - a
    try:
        x = np.linalg.solve(lhs, np.broadcast_to(b, (w_rad_s.size, *b.shape)))
    except np.linalg.LinAlgError as exc:  # exactly on an undamped resonance
        raise SolverError(_SINGULAR) from exc
    return c @ x


def _resolvent_diagonal(eigenvalues, w_rad_s: np.ndarray) -> np.ndarray:
    """``1 / (i w - lambda_k)`` (len(w), n)."""
    den = 1j * w_rad_s[:, None] - eigenvalues[None, :]
    if not np.all(den):  # exactly on an undamped resonance
        raise SolverError(_SINGULAR)
    return 1.0 / den


def lab_harmonic_response(a, b, c, *, omega_rad_s: float, frequency_hz,
                          feedthrough=None) -> LabHarmonicResponse:
    """Lab-frame harmonic gains of a rotating-frame LTI system with lab inputs and outputs.

    Parameters
    ----------
    a : array_like (n, n)
        Rotating-frame state matrix [SI]; the state is made of blocks [3 positions, 3 velocities]
        (6 for the plant, 12 for plant + estimator), rescaled internally for conditioning.
    b : array_like (n, 3)
        Input matrix for an input in rotating components (force [N]: [1/kg]; imprecision: [1/s,
        1/s^2]).
    c : array_like (3, n)
        Rotating-frame output (positions [m]).
    omega_rad_s : float
        Rotation rate Omega [rad/s].
    frequency_hz : array_like (n_f,)
        Lab output frequencies [Hz].
    feedthrough : array_like (3, 3), optional
        Direct term D of the rotating-frame output ``C x' + D u'`` (the imprecision in the
        measured position: the identity).

    Returns
    -------
    LabHarmonicResponse
    """
    a, b, c = (np.asarray(v, float) for v in (a, b, c))
    if a.ndim != 2 or a.shape[0] != a.shape[1] or b.shape != (a.shape[0], 3) \
            or c.shape != (3, a.shape[0]):
        raise ConfigError(f"lab_harmonic_response: expected A (n, n), B (n, 3), C (3, n), got "
                          f"{a.shape}, {b.shape}, {c.shape}")
    freqs = np.atleast_1d(np.asarray(frequency_hz, float))
    rate = float(np.sqrt(np.max(np.abs(a[3:6, 0:3])))) or 1.0
    a_s, b_s, c_s = _scaled(a, b, c, rate)
    d = np.zeros((3, 3)) if feedthrough is None else np.asarray(feedthrough, float)
    w = 2 * np.pi * freqs
    # C (i w - A)^-1 B = (C V) diag(1 / (i w - lambda)) (V^-1 B) when V is well conditioned
    # (relative error ~ cond(V) eps <= 1e-12): a scaling per frequency instead of a solve
    lam, v = np.linalg.eig(a_s)
    eigen = np.linalg.cond(v) <= _EIGEN_COND_MAX
    inputs = np.hstack([n_in for n_in, _ in _INPUT_PARTS])  # (3, 9): the input projectors
    parts: dict[int, list] = {k: [] for k in HARMONICS}
    for m_out, s_a in _OUTPUT_PARTS:
        shifted = w - s_a * omega_rad_s
        if eigen:  # rows (f, i) of M C (i w - A)^-1, columns the modes
            rows = _resolvent_diagonal(lam, shifted)[:, None, :] * (m_out @ c_s @ v)
            block = rows.reshape(-1, lam.size) @ (np.linalg.solve(v, b_s) @ inputs)
        else:
            block = (m_out @ _solved_gain(a_s, b_s, c_s, shifted)).reshape(-1, 3) @ inputs
        block = (block.reshape(freqs.size, 3, 9) + m_out @ d @ inputs).reshape(-1, 3, 3, 3)
        for k, (_, s_b) in enumerate(_INPUT_PARTS):
            parts[s_a + s_b].append(block[:, :, k])
    gain = np.stack([sum(parts[k]) for k in HARMONICS], axis=1)
    return LabHarmonicResponse(frequency_hz=freqs, omega_rad_s=float(omega_rad_s),
                               harmonics=HARMONICS, gain=gain)


def tone_steady_state(a, b, *, omega_rad_s: float, frequency_hz: float, force_N,
                      time_s: float = 0.0) -> np.ndarray:
    """Rotating-frame state of the periodic steady response to a lab force tone ``F0 cos(2 pi f t)``.

    The rotating-frame force is ``R(Omega t)^T F0 cos(2 pi f t)`` (theta(0) = 0), a sum of tones
    at ``w = 2 pi f`` and ``w +- Omega``, each answered by ``(i w - A)^-1 B``. Starting a linear
    simulation there leaves no transient of the tone.

    Parameters
    ----------
    a, b : array_like (n, n), (n, 3)
        Rotating-frame state and force-input matrices [SI, 1/kg].
    omega_rad_s : float
        Rotation rate [rad/s].
    frequency_hz : float
        Tone frequency f [Hz].
    force_N : array_like (3,)
        Lab-frame amplitude F0 [N] (complex values give the phase).
    time_s : float
        Time t [s] of the state.

    Returns
    -------
    ndarray (n,)
        Rotating-frame state [m, m/s] at ``time_s``.
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    f0 = np.asarray(force_N, complex)
    n = a.shape[0]
    state = np.zeros(n, complex)
    for n_in, s_b in _INPUT_PARTS:
        w = 2 * np.pi * frequency_hz + s_b * omega_rad_s
        state += np.linalg.solve(1j * w * np.eye(n) - a, b @ (n_in @ f0)) * np.exp(1j * w * time_s)
    return state.real


# ------------------------------------------------------------------------------ noise sources
@dataclass(frozen=True)
class ForceNoiseSources:
    """White lab-frame noise inputs of a setup, one-sided per Hz, per lab axis (x, y, z).

    Attributes
    ----------
    thermal_N2_per_hz : ndarray (3,)
        Gas: ``4 m gamma k_B T`` [N^2/Hz].
    recoil_N2_per_hz : ndarray (3,)
        Photon recoil of the undetected light, ``(1 - eta_i) S_rec,i`` [N^2/Hz].
    backaction_N2_per_hz : ndarray (3,)
        Measurement backaction, the recoil of the detected light ``eta_i S_rec,i`` [N^2/Hz].
    imprecision_m2_per_hz : ndarray (3,)
        Detector imprecision ``hbar^2 / (eta_i S_rec,i)`` [m^2/Hz] (zero without detection).
    detection_efficiency : ndarray (3,)
        eta_i (dimensionless; zero without detection).
    """

    thermal_N2_per_hz: np.ndarray
    recoil_N2_per_hz: np.ndarray
    backaction_N2_per_hz: np.ndarray
    imprecision_m2_per_hz: np.ndarray
    detection_efficiency: np.ndarray

    @property
    def force_N2_per_hz(self) -> np.ndarray:
        """Total white force PSD (3,) [N^2/Hz]: thermal + recoil + backaction."""
        return self.thermal_N2_per_hz + self.recoil_N2_per_hz + self.backaction_N2_per_hz


def force_noise_sources(model) -> ForceNoiseSources:
    """The one-sided noise inputs of a setup at its equilibrium (gas, recoil split by eta, imprecision).

    Parameters
    ----------
    model : TrapModel
        The setup; recoil follows ``forces.photon_recoil``, the imprecision its ``detection``.

    Returns
    -------
    ForceNoiseSources
    """
    thermal = model.gas_force_psd_one_sided
    recoil_on = model.setup.forces.photon_recoil
    recoil = model.recoil_force_psd_one_sided if recoil_on else np.zeros(3)
    detection = model.setup.detection
    if detection is None:
        eta = np.zeros(3)
        imprecision = np.zeros(3)
    else:
        eta = np.array(detection.efficiency.as_tuple(), float)
        imprecision = model.imprecision_psd_one_sided
    return ForceNoiseSources(thermal_N2_per_hz=thermal, recoil_N2_per_hz=(1.0 - eta) * recoil,
                             backaction_N2_per_hz=eta * recoil,
                             imprecision_m2_per_hz=imprecision, detection_efficiency=eta)


# ------------------------------------------------------------------------------ sensitivity
@dataclass(frozen=True)
class ForceSensitivity:
    """Force-referred noise along the lab axes, one-sided, by source (module docstring).

    Attributes
    ----------
    frequency_hz : ndarray (n,)
        Lab frequencies [Hz].
    omega_rad_s : float
        Rotation rate [rad/s].
    feedback : bool
        True for the closed loop of an LQG design.
    response_m_per_N : ndarray (n, 3), complex
        ``H_0,ii(f)``: lab response along i to a lab force along i at the same frequency [m/N].
    sources : ForceNoiseSources
        The white inputs.
    measured_psd_m2_per_hz : ndarray (4, n, 3)
        Time-averaged one-sided PSD of the measured lab position by source
        (:data:`FORCE_NOISE_SOURCES` order) [m^2/Hz].
    """

    frequency_hz: np.ndarray
    omega_rad_s: float
    feedback: bool
    response_m_per_N: np.ndarray
    sources: ForceNoiseSources
    measured_psd_m2_per_hz: np.ndarray

    @property
    def contributions_N2_per_hz(self) -> np.ndarray:
        """(4, n, 3) force-referred PSDs ``S_y / |H_0|^2`` by source [N^2/Hz]."""
        return self.measured_psd_m2_per_hz / np.abs(self.response_m_per_N)[None] ** 2

    @property
    def total_N2_per_hz(self) -> np.ndarray:
        """(n, 3) total force-referred PSD [N^2/Hz]."""
        return self.contributions_N2_per_hz.sum(axis=0)

    @property
    def total_asd_N_per_sqrt_hz(self) -> np.ndarray:
        """(n, 3) total force-noise ASD [N/sqrt(Hz)]."""
        return np.sqrt(self.total_N2_per_hz)

    @property
    def measured_total_psd_m2_per_hz(self) -> np.ndarray:
        """(n, 3) time-averaged one-sided PSD of the measured lab position [m^2/Hz]."""
        return self.measured_psd_m2_per_hz.sum(axis=0)


def _loop(model, omega_rad_s: float, design):
    """(A, force input, imprecision input, position output) of the free trap or the LQG loop."""
    if design is None:
        a, b = (np.asarray(v, float) for v in model.rotating_frame_matrices(omega_rad_s))
        _require_stable(a, omega_rad_s, "free")
        return a, b, None, np.hstack([np.eye(3), np.zeros((3, 3))])
    if not np.isclose(design.omega_rad_s, omega_rad_s, rtol=1e-9, atol=0.0):
        raise ConfigError(f"design: made for Omega = {design.omega_rad_s:.6g} rad/s, expected "
                          f"the analysed Omega = {omega_rad_s:.6g} rad/s")
    n = design.A.shape[0]
    a = np.asarray(design.closed_loop_matrix(), float)
    b_force = np.vstack([design.B, np.zeros((n, 3))])
    b_imp = np.vstack([np.zeros((n, 3)), design.L])
    c = np.hstack([np.eye(3), np.zeros((3, 2 * n - 3))])
    _require_stable(a, omega_rad_s, "closed-loop")
    return a, b_force, b_imp, c


def _require_stable(a: np.ndarray, omega_rad_s: float, what: str) -> None:
    growth = float(np.max(np.linalg.eigvals(a).real))
    if growth >= 0:
        raise SolverError(f"no stationary noise: the {what} rotating-frame dynamics grows at "
                          f"{growth:.3g} /s at Omega = {omega_rad_s:.6g} rad/s (below Omega_c, "
                          "or an unstable loop)")


def force_sensitivity(model, omega_rad_s: float, frequency_hz, *,
                      design=None) -> ForceSensitivity:
    """Force-referred noise of the trapped particle along lab x, y, z (module docstring).

    Parameters
    ----------
    model : TrapModel
        The setup (noise sources at its equilibrium; a ``detection`` section gives the
        imprecision, without it the imprecision is zero).
    omega_rad_s : float
        Rotation rate [rad/s] (above Omega_c for the free trap).
    frequency_hz : array_like (n,)
        Lab frequencies [Hz] (positive).
    design : LqgDesign, optional
        Rotating-frame LTI LQG (:func:`saddlectl.control.lqg.design_lti_lqg`) at ``omega_rad_s``;
        used through its ``A, B, L`` and ``closed_loop_matrix()``. None: the free trap.

    Returns
    -------
    ForceSensitivity

    Raises
    ------
    SolverError
        The free (or closed-loop) rotating-frame dynamics is not stable.
    ConfigError
        Non-positive frequencies, or a design made for another Omega.
    """
    freqs = np.atleast_1d(np.asarray(frequency_hz, float))
    if freqs.size == 0 or not np.all(np.isfinite(freqs)) or np.any(freqs <= 0):
        raise ConfigError("frequency_hz: expected finite frequencies > 0 Hz")
    return _sensitivity(_loop(model, omega_rad_s, design), force_noise_sources(model),
                        float(omega_rad_s), freqs)


def _sensitivity(loop, sources: ForceNoiseSources, omega_rad_s: float,
                 freqs: np.ndarray) -> ForceSensitivity:
    a, b_force, b_imp, c = loop
    force = lab_harmonic_response(a, b_force, c, omega_rad_s=omega_rad_s, frequency_hz=freqs)
    measured = [force.time_averaged_psd(s) for s in (
        sources.thermal_N2_per_hz, sources.recoil_N2_per_hz, sources.backaction_N2_per_hz)]
    if b_imp is None:
        imprecision = np.broadcast_to(sources.imprecision_m2_per_hz, (freqs.size, 3)).copy()
    else:
        imp = lab_harmonic_response(a, b_imp, c, omega_rad_s=omega_rad_s, frequency_hz=freqs,
                                    feedthrough=np.eye(3))
        imprecision = imp.time_averaged_psd(sources.imprecision_m2_per_hz)
    measured.append(imprecision)
    return ForceSensitivity(frequency_hz=freqs, omega_rad_s=omega_rad_s,
                            feedback=b_imp is not None,
                            response_m_per_N=np.diagonal(force.direct, axis1=1, axis2=2).copy(),
                            sources=sources, measured_psd_m2_per_hz=np.stack(measured))


@dataclass(frozen=True)
class ForceNoiseMinimum:
    """Minimum over frequency of the total force-noise ASD, per lab axis.

    Attributes
    ----------
    frequency_hz : ndarray (3,)
        Frequency of the minimum along x, y, z [Hz].
    total_asd_N_per_sqrt_hz : ndarray (3,)
        Minimum total ASD [N/sqrt(Hz)].
    contributions_N2_per_hz : ndarray (4, 3)
        Force-referred PSDs by source at the minimum [N^2/Hz] (:data:`FORCE_NOISE_SOURCES`).
    """

    frequency_hz: np.ndarray
    total_asd_N_per_sqrt_hz: np.ndarray
    contributions_N2_per_hz: np.ndarray


def _candidates(a: np.ndarray, omega_rad_s: float) -> np.ndarray:
    """Lab frequencies [Hz] where the response peaks: |Im lambda| and |Im lambda -+ Omega|."""
    nu = np.abs(np.linalg.eigvals(a).imag)
    nu = nu[nu > 0]
    return np.unique(np.abs(np.concatenate([nu, nu - omega_rad_s, nu + omega_rad_s]))) / (2 * np.pi)


def minimum_force_noise(model, omega_rad_s: float, *, design=None,
                        frequency_range_hz=(1e3, 2e6), n_grid: int = 2000,
                        xtol_hz: float = 1e-3) -> ForceNoiseMinimum:
    """Frequency and value of the smallest total force-noise ASD along each lab axis.

    A logarithmic grid plus the lab images of the loop's natural frequencies (where a lightly
    damped resonance makes the imprecision term vanish over a band much narrower than any grid)
    gives candidates; the best few are refined by bounded minimization of log S_F.

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Rotation rate [rad/s].
    design : LqgDesign, optional
        As in :func:`force_sensitivity` (None: free trap).
    frequency_range_hz : (float, float)
        Search range [Hz].
    n_grid : int
        Points of the logarithmic grid.
    xtol_hz : float
        Absolute frequency tolerance of the refinement [Hz].

    Returns
    -------
    ForceNoiseMinimum
    """
    lo, hi = (float(v) for v in frequency_range_hz)
    if not (0 < lo < hi and np.isfinite(hi)):
        raise ConfigError(f"frequency_range_hz: got {frequency_range_hz!r}, expected 0 < lo < hi")
    loop = _loop(model, omega_rad_s, design)
    sources = force_noise_sources(model)
    omega_rad_s = float(omega_rad_s)

    def evaluate(f):
        return _sensitivity(loop, sources, omega_rad_s, np.atleast_1d(np.asarray(f, float)))

    peaks = _candidates(loop[0], omega_rad_s)
    grid = np.unique(np.concatenate([np.geomspace(lo, hi, int(n_grid)),
                                     peaks[(peaks > lo) & (peaks < hi)]]))
    total = evaluate(grid).total_N2_per_hz
    freqs, values, parts = np.empty(3), np.empty(3), np.empty((len(FORCE_NOISE_SOURCES), 3))
    for i in range(3):
        log_s = np.log(total[:, i])
        local = np.nonzero(np.r_[True, log_s[1:] <= log_s[:-1]]
                           & np.r_[log_s[:-1] <= log_s[1:], True])[0]
        best = (np.inf, lo)
        for k in local[np.argsort(log_s[local])][:4]:
            left, right = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]

            def objective(f, i=i):
                return float(np.log(evaluate(f).total_N2_per_hz[0, i]))

            if right > left:
                found = optimize.minimize_scalar(objective, bounds=(left, right), method="bounded",
                                                 options={"xatol": xtol_hz})
                f_k, v_k = float(found.x), float(found.fun)
                if v_k > log_s[k]:
                    f_k, v_k = float(grid[k]), float(log_s[k])
            else:
                f_k, v_k = float(grid[k]), float(log_s[k])
            best = min(best, (v_k, f_k))
        freqs[i] = best[1]
        at = evaluate(freqs[i])
        parts[:, i] = at.contributions_N2_per_hz[:, 0, i]
        values[i] = float(np.sqrt(at.total_N2_per_hz[0, i]))
    return ForceNoiseMinimum(frequency_hz=freqs, total_asd_N_per_sqrt_hz=values,
                             contributions_N2_per_hz=parts)


def standard_quantum_limit_N2_per_hz(response_m_per_N) -> np.ndarray:
    """Force-referred standard quantum limit ``2 hbar / |H_0|`` [N^2/Hz], one-sided.

    ``S_imp / |H|^2 + S_ba`` with ``S_imp S_ba = hbar^2`` (one-sided) is at least
    ``2 hbar / |H|`` (``hbar / |H|`` two-sided): the bound of a continuous linear measurement
    without imprecision-backaction correlations.

    Parameters
    ----------
    response_m_per_N : array_like
        ``H_0`` [m/N] (complex or its magnitude).
    """
    return 2.0 * sc.hbar / np.abs(np.asarray(response_m_per_N))
