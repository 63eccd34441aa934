"""Heating and measurement rates of the normal modes, and the occupation floors of feedback cooling.

Conventions are those of :mod:`saddlectl.quantum.normal_modes`: canonical coordinates
``z = (q, p)`` (``q = r'`` [m], ``p`` the lab momentum in rotating components [kg m/s]), normal
coordinates ``zeta = S^-1 z = (X_1..X_3, P_1..P_3)`` [sqrt(J s)], occupations
``n_k = (C_zeta[X_k, X_k] + C_zeta[P_k, P_k]) / (2 hbar) - 1/2``. Noise strengths are the
two-sided white intensities of :class:`~saddlectl.model.TrapModel` (``force_psd_two_sided``, ...)
(``<F_i(t) F_j(t')> = S_i delta_ij delta(t - t')`` [N^2 s], imprecision [m^2 s]).

Heating
    A white force of two-sided PSD ``S_i`` per lab axis enters ``dp/dt``: the diffusion of ``z`` is
    ``D = diag(0, 0, 0, S')`` with ``S'`` the lab PSD seen along the rotating axes, ``R^T diag(S) R``,
    averaged over a turn (``((S_x + S_y)/2, (S_x + S_y)/2, S_z)``; the average is what a mode
    accumulates over many turns, as in :func:`saddlectl.control.lqg.rotation_averaged`). In normal
    coordinates ``D_zeta = S^-1 D S^-T`` and, from ``d C_zeta/dt = ... + D_zeta`` (the conservative
    flow only rotates each ``(X_k, P_k)`` pair),

        dn_k/dt = (D_zeta[X_k, X_k] + D_zeta[P_k, P_k]) / (2 hbar)          [quanta/s],

    ``S_i / (2 m hbar omega)`` for a 1-D oscillator of mass m and frequency omega along i.

Measurement
    A position record ``y' = q + noise`` with imprecision ``V_i`` per lab axis carries the
    information ``I_z = C' V'^-1 C`` (``C = [I 0]``); the detectors are fixed in the lab, so along the
    rotating axes the turn-averaged information is ``R^T V^-1 R`` averaged,
    ``((1/V_x + 1/V_y)/2, (1/V_x + 1/V_y)/2, 1/V_z)``. The measurement rate of mode k is
    ``Gamma_meas,k = hbar (I_zeta[X_k, X_k] + I_zeta[P_k, P_k]) / 8``, normalised so that a
    quantum-limited detector (``S_imp S_ba = hbar^2/4``) has ``Gamma_meas = Gamma_ba``, the heating
    rate of its own backaction; ``eta_eff,k = Gamma_meas,k / Gamma_tot,k`` (total heating: backaction
    plus gas) is the mode's effective measurement efficiency.

Occupation floors
    Feedback acts on the estimate: the state covariance of any (linear or not) feedback loop is
    the conditional (Kalman–Bucy) error covariance ``P`` plus the covariance of the estimate, so
    ``n_k >= n_k(P)``, the *conditional occupation* (:func:`conditional_occupations`; a strong enough
    feedback approaches it when the measurement is weak). ``P`` solves the filter Riccati
    equation ``A P + P A' + D - P C' V^-1 C P = 0``. When the rates are small against the mode
    frequencies (weak measurement, ``Gamma_tot,k << nu_k``) the rotating-wave limit of this equation
    gives, mode by mode,

        n_k >= (1 / sqrt(eta_eff,k) - 1) / 2,

    the standard result for a continuously measured oscillator under optimal feedback (Doherty et
    al., PRA 60, 2380 (1999); Wiseman & Milburn, *Quantum Measurement and Control* (2010), Ch. 6;
    used for levitated particles by Magrini et al., Nature 595, 373 (2021)); here it is the
    rotating-wave limit of the Riccati equation (``d sigma/dt = D_k - k_k sigma^2`` per mode),
    checked against the exact 1-D solution in ``tests/test_ground_state.py``. With photon
    recoil as the only force noise and all detectors of efficiency eta it reduces to
    ``(1/sqrt(eta) - 1)/2`` (:func:`backaction_limited_occupation`). When ``Gamma_tot,k`` is
    comparable with ``nu_k`` the conditional state is squeezed and the exact floor is higher (a pure
    squeezed state has ``n = sinh^2 r > 0`` even for eta = 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import constants as sc
from scipy import linalg

from saddlectl.errors import ConfigError, SolverError
from saddlectl.quantum.normal_modes import MODE_NAMES, NormalModes, canonical_from_state

__all__ = [
    "ConditionalOccupations",
    "RecoilComparison",
    "backaction_limited_occupation",
    "conditional_occupations",
    "measurement_rates",
    "mode_diffusion",
    "mode_heating_rates",
    "occupation_weight",
    "oscillator_heating_rate",
    "recoil_comparison",
]

_SYMPLECTIC = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.eye(3), np.zeros((3, 3))]])


def _lab_diagonal(values, name: str) -> np.ndarray:
    """A per-lab-axis diagonal (3,) from a scalar or a sequence of 3 non-negative numbers."""
    v = np.asarray(values, float)
    v = np.full(3, float(v)) if v.ndim == 0 else v
    if v.shape != (3,) or not np.all(np.isfinite(v)) or np.any(v < 0):
        raise ConfigError(f"{name}: expected a non-negative scalar or 3 values (lab x, y, z), "
                          f"got {np.asarray(values).tolist()}")
    return v


def _rotating_diagonal(lab: np.ndarray, rotating: bool) -> np.ndarray:
    if not rotating:
        return lab
    mean = 0.5 * (lab[0] + lab[1])
    return np.array([mean, mean, lab[2]])


def mode_diffusion(modes: NormalModes, force_psd_N2_s, *, rotating: bool = True) -> np.ndarray:
    """Diffusion matrix ``D_zeta = S^-1 D S^-T`` (6 x 6) [J s/s] of the normal coordinates.

    Parameters
    ----------
    modes : NormalModes
    force_psd_N2_s : float or sequence of 3 floats
        Two-sided white force PSD [N^2 s] per lab axis (x, y, z); a scalar is isotropic.
    rotating : bool
        True (default): the force noise is fixed in the lab and the modes turn with the saddle, so
        the transverse PSDs are averaged over a turn; False: the PSD is along the modes' own axes
        (a static trap, or noise that turns with the saddle).
    """
    s = _rotating_diagonal(_lab_diagonal(force_psd_N2_s, "force_psd_N2_s"), rotating)
    d = np.zeros((6, 6))
    d[3:, 3:] = np.diag(s)
    s_inv = np.linalg.inv(modes.symplectic)
    return s_inv @ d @ s_inv.T


def mode_heating_rates(modes: NormalModes, force_psd_N2_s, *, rotating: bool = True) -> np.ndarray:
    """Heating rates ``dn_k/dt`` [quanta/s] (3,) of the modes, in the order of :data:`MODE_NAMES`.

    ``dn_k/dt = (D_zeta[X_k, X_k] + D_zeta[P_k, P_k]) / (2 hbar)`` (module docstring), positive for
    a negative-energy mode too.

    Parameters
    ----------
    modes : NormalModes
    force_psd_N2_s : float or sequence of 3 floats
        Two-sided white force PSD [N^2 s] per lab axis.
    rotating : bool
        See :func:`mode_diffusion`.
    """
    d = np.diag(mode_diffusion(modes, force_psd_N2_s, rotating=rotating))
    return (d[:3] + d[3:]) / (2 * sc.hbar)


def oscillator_heating_rate(force_psd_N2_s, *, mass_kg: float, omega_rad_s) -> np.ndarray:
    """``S / (2 m hbar omega)`` [quanta/s]: heating of 1-D oscillators by white force noise.

    Parameters
    ----------
    force_psd_N2_s : float or ndarray
        Two-sided force PSD [N^2 s] along each oscillator.
    mass_kg : float
        Mass [kg].
    omega_rad_s : float or ndarray
        Oscillator frequencies [rad/s] (> 0).
    """
    omega = np.asarray(omega_rad_s, float)
    if np.any(~(omega > 0)):
        raise ConfigError(f"omega_rad_s: expected frequencies > 0 rad/s, got {omega.tolist()}")
    return np.asarray(force_psd_N2_s, float) / (2 * mass_kg * sc.hbar * omega)


def _information_zeta(modes: NormalModes, imprecision_psd_m2_s, rotating: bool) -> np.ndarray:
    v = _lab_diagonal(imprecision_psd_m2_s, "imprecision_psd_m2_s")
    if np.any(v <= 0):
        raise ConfigError(f"imprecision_psd_m2_s: expected values > 0 m^2 s, got {v.tolist()}")
    info = _rotating_diagonal(1.0 / v, rotating)  # the turn average of R^T V^-1 R
    s_q = modes.symplectic[:3, :]
    return s_q.T @ np.diag(info) @ s_q


def measurement_rates(modes: NormalModes, imprecision_psd_m2_s, *, rotating: bool = True
                      ) -> np.ndarray:
    """Measurement rates ``Gamma_meas,k`` [1/s] (3,) of the modes from lab position detection.

    ``Gamma_meas,k = hbar (I_zeta[X_k, X_k] + I_zeta[P_k, P_k]) / 8`` with the information
    ``I_zeta = S_q' <R^T V^-1 R> S_q`` (module docstring); for a 1-D oscillator ``x_zpf^2 / (4 S_imp)``
    with ``x_zpf^2 = hbar / (2 m omega)``, i.e. equal to the backaction heating rate of a
    quantum-limited detector.

    Parameters
    ----------
    modes : NormalModes
    imprecision_psd_m2_s : float or sequence of 3 floats
        Two-sided position imprecision PSD [m^2 s] per lab axis (> 0).
    rotating : bool
        True (default): the detectors are fixed in the lab (turn-averaged information).
    """
    d = np.diag(_information_zeta(modes, imprecision_psd_m2_s, rotating))
    return sc.hbar * (d[:3] + d[3:]) / 8


def backaction_limited_occupation(efficiency) -> np.ndarray:
    """``(1/sqrt(eta) - 1) / 2``: weak-measurement floor of feedback cooling at efficiency eta.

    Valid for a mode whose only force noise is the backaction of its measurement and whose
    measurement rate is small against its frequency (see the module docstring).

    Parameters
    ----------
    efficiency : float or ndarray
        Measurement efficiency eta in (0, 1].
    """
    eta = np.asarray(efficiency, float)
    if np.any(~((eta > 0) & (eta <= 1))):
        raise ConfigError(f"efficiency: expected values in (0, 1], got {eta.tolist()}")
    return (1.0 / np.sqrt(eta) - 1.0) / 2.0


def occupation_weight(modes: NormalModes, *, mode_weights=(1.0, 1.0, 1.0),
                      coordinates: str = "state") -> np.ndarray:
    """Symmetric ``W`` (6 x 6) with ``tr(W C) = sum_k w_k (n_k + 1/2)`` for a covariance ``C``.

    A positive-definite quadratic form (``x' W x`` counts the quanta of each mode with weight
    ``w_k``, whatever the mode's Krein sign): the state weight of an LQG design that minimises
    occupations rather than an energy (multiply by an energy per quantum such as ``hbar Omega`` to
    get joules).

    Parameters
    ----------
    modes : NormalModes
    mode_weights : sequence of 3 floats
        ``w_k >= 0`` in the order of :data:`MODE_NAMES`.
    coordinates : {"state", "canonical"}
        ``C`` of the rotating-frame state ``x' = (r' [m], v' [m/s])`` (W in 1/m^2, s^2/m^2 per J s)
        or of ``z = (q, p)``.
    """
    w = np.asarray(mode_weights, float)
    if w.shape != (3,) or np.any(~(w >= 0)):
        raise ConfigError(f"mode_weights: expected 3 values >= 0, got {np.asarray(mode_weights).tolist()}")
    g = np.linalg.inv(modes.symplectic)
    if coordinates == "state":
        g = g @ canonical_from_state(modes.omega_rad_s, modes.mass_kg)
    elif coordinates != "canonical":
        raise ConfigError(f"coordinates: got {coordinates!r}, expected 'state' or 'canonical'")
    out = g.T @ np.diag(np.tile(w, 2)) @ g / (2 * sc.hbar)
    return 0.5 * (out + out.T)


@dataclass(frozen=True)
class ConditionalOccupations:
    """Result of :func:`conditional_occupations`: the occupation floor of feedback, per mode.

    Attributes
    ----------
    mode_names : tuple of str
        :data:`MODE_NAMES`.
    occupations : ndarray (3,)
        ``n_k(P)`` of the stationary Kalman–Bucy error covariance (exact, any measurement strength).
    weak_measurement_occupations : ndarray (3,)
        ``(1/sqrt(eta_eff,k) - 1)/2``, the rotating-wave limit (valid for
        ``weak_measurement_parameter << 1``).
    heating_rates_quanta_per_s : ndarray (3,)
        Total ``Gamma_tot,k`` [quanta/s] of the force noise.
    measurement_rates_per_s : ndarray (3,)
        ``Gamma_meas,k`` [1/s].
    effective_efficiencies : ndarray (3,)
        ``eta_eff,k = Gamma_meas,k / Gamma_tot,k``.
    weak_measurement_parameter : ndarray (3,)
        ``sqrt(Gamma_meas,k Gamma_tot,k) / nu_k``: the filter's rate against the mode frequency.
    covariance : ndarray (6, 6)
        ``P`` in the normal coordinates ``zeta`` [J s].
    residual : float
        Relative residual of the Riccati equation.
    """

    mode_names: tuple[str, ...]
    occupations: np.ndarray
    weak_measurement_occupations: np.ndarray
    heating_rates_quanta_per_s: np.ndarray
    measurement_rates_per_s: np.ndarray
    effective_efficiencies: np.ndarray
    weak_measurement_parameter: np.ndarray
    covariance: np.ndarray
    residual: float


def conditional_occupations(modes: NormalModes, *, force_psd_N2_s, imprecision_psd_m2_s,
                            state_matrix=None, damping_rate_per_s: float = 0.0,
                            rotating: bool = True) -> ConditionalOccupations:
    """Occupations of the conditional state of continuous position detection: the feedback floor.

    Solves the stationary filter Riccati equation ``A P + P A' + D - P C' <V^-1> C P = 0`` in the
    normal coordinates, with the turn-averaged force diffusion ``D`` (:func:`mode_diffusion`) and
    the turn-averaged information ``C' <R^T V^-1 R> C`` (:func:`measurement_rates`): the error
    covariance of the best estimate of the motion from the position record. No feedback force
    brings the state covariance below it, ``n_k >= occupations[k]`` (module docstring). The
    turn-averaged information is exact for the periodic problem when the filter's rates are small
    against 2 Omega (the lab-fixed anisotropy of the noise turns at 2 Omega in the rotating frame).

    Parameters
    ----------
    modes : NormalModes
    force_psd_N2_s : float or sequence of 3 floats
        Two-sided white force PSD [N^2 s] per lab axis (gas + recoil).
    imprecision_psd_m2_s : float or sequence of 3 floats
        Two-sided position imprecision PSD [m^2 s] per lab axis.
    state_matrix : ndarray (6, 6), optional
        Rotating-frame state matrix ``A'`` of ``x' = (r', v')`` (e.g. from
        ``model.rotating_frame_matrices(omega)``, with damping and any non-conservative force);
        default the conservative flow of ``H'`` with the lab-frame drag ``dp/dt = -gamma p``.
    damping_rate_per_s : float
        gamma [1/s] of the default state matrix (ignored with ``state_matrix``).
    rotating : bool
        See :func:`mode_diffusion`.

    Returns
    -------
    ConditionalOccupations

    Raises
    ------
    SolverError
        The Riccati equation has no stabilising solution or its residual is large.
    """
    s_mat = modes.symplectic
    s_inv = np.linalg.inv(s_mat)
    if state_matrix is None:
        a_z = _SYMPLECTIC @ modes.hamiltonian
        a_z[3:, 3:] -= float(damping_rate_per_s) * np.eye(3)
    else:
        a_x = np.asarray(state_matrix, float)
        if a_x.shape != (6, 6):
            raise ConfigError(f"state_matrix: expected shape (6, 6), got {a_x.shape}")
        tc = canonical_from_state(modes.omega_rad_s, modes.mass_kg)
        a_z = tc @ a_x @ np.linalg.inv(tc)
    a = s_inv @ a_z @ s_mat
    d = mode_diffusion(modes, force_psd_N2_s, rotating=rotating)
    info = _information_zeta(modes, imprecision_psd_m2_s, rotating)
    # units: time 1/nu_0, covariance hbar: every matrix is O(rates / nu_0)
    nu0 = float(np.max(modes.frequencies_rad_s))
    a_s, d_s, i_s = a / nu0, d / (sc.hbar * nu0), info * (sc.hbar / nu0)
    # the information as C' V^-1 C with C its symmetric square root (rank 3)
    w, v = np.linalg.eigh(0.5 * (i_s + i_s.T))
    keep = w > 1e-14 * max(float(np.max(w)), 1e-300)
    c_s = (v[:, keep] * np.sqrt(w[keep])).T
    try:
        p_s = linalg.solve_continuous_are(a_s.T, c_s.T, 0.5 * (d_s + d_s.T), np.eye(c_s.shape[0]))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SolverError(f"conditional occupations: the filter Riccati equation has no "
                          f"stabilising solution ({exc})") from None
    p_s = 0.5 * (p_s + p_s.T)
    # Newton (Kleinman) refinement: the filter's rates can be ~1e-6 nu_0 (weak measurement), where
    # the Schur solution keeps an error ~ eps / rate^2; each step solves the Lyapunov equation of
    # the closed loop A - P I directly (Kronecker form, 36 unknowns)
    eye = np.eye(6)
    for _ in range(3):
        res = a_s @ p_s + p_s @ a_s.T + d_s - p_s @ i_s @ p_s
        a_cl = a_s - p_s @ i_s
        step = np.linalg.solve(np.kron(eye, a_cl) + np.kron(a_cl, eye), -res.reshape(-1))
        p_s = p_s + 0.5 * (step.reshape(6, 6) + step.reshape(6, 6).T)
    res = a_s @ p_s + p_s @ a_s.T + d_s - p_s @ i_s @ p_s
    # relative to the largest term (A P is O(|P|) where D and P I P are O(rates / nu_0) |P|)
    scale = max(np.linalg.norm(a_s @ p_s), np.linalg.norm(d_s), 1e-300)
    residual = float(np.linalg.norm(res) / scale)
    if not residual < 1e-6:
        raise SolverError(f"conditional occupations: Riccati residual {residual:.2e}")
    diag = np.diag(p_s)
    occ = (diag[:3] + diag[3:]) / 2 - 0.5
    heating = np.diag(d)[:3] / (2 * sc.hbar) + np.diag(d)[3:] / (2 * sc.hbar)
    meas = sc.hbar * (np.diag(info)[:3] + np.diag(info)[3:]) / 8
    with np.errstate(divide="ignore", invalid="ignore"):
        eta_eff = np.where(heating > 0, meas / heating, np.inf)
        weak = np.where(eta_eff > 0, (1 / np.sqrt(eta_eff) - 1) / 2, np.inf)
    return ConditionalOccupations(
        mode_names=MODE_NAMES, occupations=occ, weak_measurement_occupations=weak,
        heating_rates_quanta_per_s=heating, measurement_rates_per_s=meas,
        effective_efficiencies=eta_eff,
        weak_measurement_parameter=np.sqrt(meas * heating) / modes.frequencies_rad_s,
        covariance=sc.hbar * p_s, residual=residual)


@dataclass(frozen=True)
class RecoilComparison:
    """Result of :func:`recoil_comparison`: photon-recoil heating of the saddle and of tweezers.

    Attributes
    ----------
    mode_names : tuple of str
        :data:`MODE_NAMES`.
    mode_frequencies_rad_s : ndarray (3,)
        Saddle mode frequencies ``nu_k`` [rad/s].
    saddle_quanta_per_s : ndarray (3,)
        Recoil heating of the saddle's modes [quanta/s] (turn-averaged recoil).
    tweezer_frequencies_rad_s : ndarray (3,)
        Frequencies of the Gaussian tweezer of the same power along lab x, y, z [rad/s].
    tweezer_axis_quanta_per_s : ndarray (3,)
        Its recoil heating along x, y, z [quanta/s] (``S_i / (2 m hbar omega_i)``).
    tweezer_same_power_quanta_per_s : ndarray (3,)
        The tweezer mode matched to each saddle mode [quanta/s]: the mean of its x and y rates for
        the two transverse modes (the turn average the rotating saddle sees), z for the axial mode.
    tweezer_same_frequency_quanta_per_s : ndarray (3,)
        A Gaussian tweezer whose power is scaled so that its matched frequency equals ``nu_k``
        [quanta/s]: ``omega^2`` and the recoil PSD are both proportional to the power, so its rate
        is the same-power rate times ``nu_k / omega_i`` (mean over x, y for transverse modes).
    same_frequency_power_factors : ndarray (3,)
        ``P_k / P = (nu_k / omega_i)^2`` of those tweezers (mean over x, y for transverse modes).
    """

    mode_names: tuple[str, ...]
    mode_frequencies_rad_s: np.ndarray
    saddle_quanta_per_s: np.ndarray
    tweezer_frequencies_rad_s: np.ndarray
    tweezer_axis_quanta_per_s: np.ndarray
    tweezer_same_power_quanta_per_s: np.ndarray
    tweezer_same_frequency_quanta_per_s: np.ndarray
    same_frequency_power_factors: np.ndarray

    @property
    def same_power_ratio(self) -> np.ndarray:
        """Tweezer (same power) over saddle heating rate, per mode (> 1: the saddle heats less)."""
        return self.tweezer_same_power_quanta_per_s / self.saddle_quanta_per_s

    @property
    def same_frequency_ratio(self) -> np.ndarray:
        """Tweezer (same frequency) over saddle heating rate, per mode."""
        return self.tweezer_same_frequency_quanta_per_s / self.saddle_quanta_per_s


def recoil_comparison(modes: NormalModes, *, saddle_recoil_psd_N2_s, tweezer_frequencies_rad_s,
                      tweezer_recoil_psd_N2_s) -> RecoilComparison:
    """Photon-recoil heating of the saddle's modes next to Gaussian tweezers (same power, same frequency).

    Parameters
    ----------
    modes : NormalModes
        The saddle's modes at its rotation rate.
    saddle_recoil_psd_N2_s : sequence of 3 floats
        Two-sided recoil force PSD [N^2 s] along lab x, y, z at the saddle's equilibrium.
    tweezer_frequencies_rad_s : sequence of 3 floats
        Frequencies [rad/s] of the Gaussian (LG00) tweezer of the same power, x, y, z.
    tweezer_recoil_psd_N2_s : sequence of 3 floats
        Its recoil force PSD [N^2 s] along x, y, z at its equilibrium.

    Returns
    -------
    RecoilComparison
    """
    w_tw = _lab_diagonal(tweezer_frequencies_rad_s, "tweezer_frequencies_rad_s")
    s_tw = _lab_diagonal(tweezer_recoil_psd_N2_s, "tweezer_recoil_psd_N2_s")
    saddle = mode_heating_rates(modes, saddle_recoil_psd_N2_s, rotating=True)
    axis = oscillator_heating_rate(s_tw, mass_kg=modes.mass_kg, omega_rad_s=w_tw)
    nu = modes.frequencies_rad_s
    same_power = np.array([axis[:2].mean(), axis[:2].mean(), axis[2]])
    same_freq = np.array([np.mean(axis[:2] * nu[0] / w_tw[:2]), np.mean(axis[:2] * nu[1] / w_tw[:2]),
                          axis[2] * nu[2] / w_tw[2]])
    factors = np.array([np.mean((nu[0] / w_tw[:2]) ** 2), np.mean((nu[1] / w_tw[:2]) ** 2),
                        (nu[2] / w_tw[2]) ** 2])
    return RecoilComparison(
        mode_names=MODE_NAMES, mode_frequencies_rad_s=nu.copy(), saddle_quanta_per_s=saddle,
        tweezer_frequencies_rad_s=w_tw, tweezer_axis_quanta_per_s=axis,
        tweezer_same_power_quanta_per_s=same_power, tweezer_same_frequency_quanta_per_s=same_freq,
        same_frequency_power_factors=factors)
