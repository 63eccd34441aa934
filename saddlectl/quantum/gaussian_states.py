"""Gaussian quantum states of the motion about the equilibrium and their figures of merit.

Conventions
-----------
A Gaussian state is given by its symmetrised covariance ``V_ij = <{dz_i, dz_j}> / 2`` (the
covariance of its Wigner function, zero point included; a classical Monte Carlo ensemble of the
linear dynamics is read the same way) about its mean. :class:`GaussianState` holds the covariance
of the *state* ``(r, v)`` [m, m/s] in one frame:

* ``frame="rotating"``: ``x' = (r', v')``, rotating-frame components, ``v'`` the velocity seen in
  the rotating frame (what the LTI LQG closed loop gives);
* ``frame="lab"``: ``x = (r, v)``, lab components (what the linear-Gaussian propagation of a
  protocol gives), ``x = T(theta) x'`` (:func:`saddlectl.frames.frame_transform`),

with the saddle angle ``theta_rad`` and rate ``omega_rad_s`` at that instant, so it converts
between the two. The canonical coordinates are ``z = (q, p)``: lab ``(r, m v)``, or rotating
``(r', p')`` with ``p' = m (v' + Omega J r') = R(theta)' m v`` (the lab momentum in rotating
components, :func:`~saddlectl.quantum.normal_modes.canonical_from_state`); the two differ by the
rotation ``diag(R, R)``, a symplectic map, so every figure of merit below is the same in both.
The normal coordinates ``zeta = (X_1, X_2, X_3, P_1, P_2, P_3) = S^-1 z`` are those of
:class:`~saddlectl.quantum.normal_modes.NormalModes` (rotating frame), modes in the order of
:data:`~saddlectl.quantum.normal_modes.MODE_NAMES`.

Physicality. A symmetric ``V`` is the covariance of a quantum state if and only if
``V + i (hbar/2) Omega_s >= 0`` (``Omega_s = [[0, I], [-I, 0]]``), equivalently all its symplectic
eigenvalues (the moduli of the eigenvalues of ``i Omega_s V``) are ``>= hbar/2``. Every state is
checked when it is built; an unphysical covariance is refused with :class:`ConfigError` unless
``allow_unphysical=True``, in which case :attr:`GaussianState.uncertainty` says so.

Figures of merit (units of hbar/2 = 1 wherever "nu" appears)

* purity ``mu = Tr rho^2 = (hbar/2)^3 / sqrt(det V) = prod_k 1 / nu_k`` (``V`` canonical);
* occupations ``<b_k^dagger b_k>`` (:meth:`NormalModes.occupations`);
* squeezing of mode k ``-10 log10(lambda_min / (hbar/2))`` [dB], ``lambda_min`` the smallest
  eigenvalue of the 2 x 2 covariance of ``(X_k, P_k)`` (positive: below the zero point);
* logarithmic negativity of modes j, k ``E_N = max(0, -ln nu_-)`` (natural logarithm), ``nu_-`` the
  smallest symplectic eigenvalue of their 4 x 4 covariance after the partial transpose
  ``P_k -> -P_k``;
* coherence length along an axis ``xi = sqrt(2) hbar sigma_x / sqrt(det)`` (see
  :meth:`GaussianState.coherence_length_m`).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np
from scipy import constants as sc

from saddlectl.errors import ConfigError
from saddlectl.frames import FRAMES, frame_transform, inverse_frame_transform
from saddlectl.linalg.gaussian_samples import gaussian_samples
from saddlectl.quantum.normal_modes import MODE_NAMES, NormalModes, canonical_from_state

__all__ = [
    "LAB_AXES",
    "MODE_PAIRS",
    "GaussianFigures",
    "GaussianState",
    "UncertaintyCheck",
    "UncertaintyStatus",
    "figures_of_merit",
    "ground_state",
    "logarithmic_negativity",
    "sample_wigner",
    "symplectic_eigenvalues",
    "thermal_state",
]

#: the axes of :meth:`GaussianState.coherence_length_m` (lab x, y, z or rotating x', y', z)
LAB_AXES = ("x", "y", "z")
#: the mode pairs of :attr:`GaussianFigures.log_negativity`, indices into ``MODE_NAMES``
MODE_PAIRS = ((0, 1), (0, 2), (1, 2))
#: relative tolerance of the uncertainty check (a covariance from a Lyapunov solver or from
#: ``S S'`` carries relative errors ~1e-12 of its largest balanced eigenvalue)
UNCERTAINTY_RTOL = 1e-9
#: relative asymmetry of a covariance (in correlation units) accepted and symmetrised
SYMMETRY_RTOL = 1e-8
_HALF_HBAR = 0.5 * sc.hbar


def _omega_form(n: int) -> np.ndarray:
    """The symplectic form ``[[0, I_n], [-I_n, 0]]`` of ``(q_1..q_n, p_1..p_n)``."""
    return np.block([[np.zeros((n, n)), np.eye(n)], [-np.eye(n), np.zeros((n, n))]])


def _balanced(covariance: np.ndarray) -> np.ndarray:
    """``D V D / (hbar/2)`` with the symplectic ``D = diag(d, 1/d)`` that equalises var(q_i), var(p_i).

    The canonical coordinates of a levitated particle differ by ~1e11 in scale (m vs kg m/s);
    a diagonal symplectic scaling changes neither the symplectic eigenvalues nor the sign of
    ``V + i (hbar/2) Omega_s``, and makes the eigenvalue problems below well scaled.
    """
    n = covariance.shape[-1] // 2
    diag = np.abs(np.diagonal(covariance))
    q, p = diag[:n], diag[n:]
    good = (q > 0) & (p > 0) & np.isfinite(q) & np.isfinite(p)
    d = np.ones(n)
    d[good] = (p[good] / q[good]) ** 0.25
    scale = np.concatenate([d, 1.0 / d])
    return scale[:, None] * covariance * scale[None, :] / _HALF_HBAR


def symplectic_eigenvalues(covariance) -> np.ndarray:
    """Symplectic eigenvalues (n,) of a canonical covariance, in units of hbar/2, ascending.

    Parameters
    ----------
    covariance : ndarray (2n, 2n)
        Symmetrised covariance of ``(q_1..q_n, p_1..p_n)`` [m^2, kg m^2/s, kg^2 m^2/s^2] (any
        canonical pairs whose products have units of action).

    Returns
    -------
    ndarray (n,)
        ``nu_k``, the moduli of the eigenvalues ``+-i nu_k`` of ``Omega_s V / (hbar/2)``, computed
        from the antisymmetric ``L' Omega_s L`` (``V = L L'``, balanced coordinates); NaN when
        ``V`` is not positive definite. A physical state has every ``nu_k >= 1``; a pure one has
        all ``nu_k = 1``.
    """
    v = np.asarray(covariance, float)
    if v.ndim != 2 or v.shape[0] != v.shape[1] or v.shape[0] % 2:
        raise ConfigError(f"covariance: expected a (2n, 2n) canonical covariance, got {v.shape}")
    n = v.shape[0] // 2
    vb = _balanced(0.5 * (v + v.T))
    try:
        chol = np.linalg.cholesky(vb)
    except np.linalg.LinAlgError:
        return np.full(n, np.nan)
    antisym = chol.T @ _omega_form(n) @ chol
    values = np.linalg.eigvalsh(1j * antisym)  # +-nu_k, ascending
    return np.sort(values[n:])


def logarithmic_negativity(covariance) -> float:
    """``E_N = max(0, -ln nu_-)`` (natural log) of a two-mode canonical covariance.

    Parameters
    ----------
    covariance : ndarray (4, 4)
        Symmetrised covariance of ``(q_1, q_2, p_1, p_2)`` [action units] of modes 1 and 2.

    Notes
    -----
    The partial transpose of mode 2 reverses its momentum, ``p_2 -> -p_2`` (``V -> P V P``,
    ``P = diag(1, 1, 1, -1)``); ``nu_-`` is the smallest symplectic eigenvalue of ``P V P`` in units
    of hbar/2. The state is entangled iff ``nu_- < 1`` (Simon's criterion, exact for two Gaussian
    modes). For a two-mode squeezed vacuum of squeezing r, ``nu_- = exp(-2 r)`` and ``E_N = 2 r``.
    """
    v = np.asarray(covariance, float)
    if v.shape != (4, 4):
        raise ConfigError(f"covariance: expected the (4, 4) covariance of (q1, q2, p1, p2), got "
                          f"{v.shape}")
    flip = np.array([1.0, 1.0, 1.0, -1.0])
    nu = symplectic_eigenvalues(flip[:, None] * v * flip[None, :])
    return float(max(0.0, -math.log(nu[0])))


class UncertaintyStatus(enum.Enum):
    """Whether a covariance satisfies ``V + i (hbar/2) Omega_s >= 0``."""

    PHYSICAL = "physical"
    #: ``V`` is positive definite but a symplectic eigenvalue is below hbar/2
    BELOW_ZERO_POINT = "below_zero_point"
    #: ``V`` is not positive definite (not even a classical covariance)
    NOT_POSITIVE = "not_positive"


@dataclass(frozen=True, eq=False)
class UncertaintyCheck:
    """The uncertainty relation ``V + i (hbar/2) Omega_s >= 0`` of one covariance.

    Attributes
    ----------
    status : UncertaintyStatus
    symplectic_eigenvalues : ndarray (3,)
        ``nu_k`` in units of hbar/2, ascending (NaN if ``V`` is not positive definite).
    min_eigenvalue : float
        Smallest eigenvalue of ``(V + i (hbar/2) Omega_s) / (hbar/2)`` in balanced coordinates
        (dimensionless; ``>= 0`` up to the tolerance for a physical state).
    tolerance : float
        The tolerance the check used: ``UNCERTAINTY_RTOL`` times the largest balanced eigenvalue.
    """

    status: UncertaintyStatus
    symplectic_eigenvalues: np.ndarray
    min_eigenvalue: float
    tolerance: float

    @property
    def is_physical(self) -> bool:
        """True when the covariance is that of a quantum state (within the tolerance)."""
        return self.status is UncertaintyStatus.PHYSICAL


def _uncertainty_check(canonical: np.ndarray) -> UncertaintyCheck:
    vb = _balanced(canonical)
    n = vb.shape[0] // 2
    values = np.linalg.eigvalsh(vb + 1j * _omega_form(n))
    tol = UNCERTAINTY_RTOL * max(1.0, float(np.max(np.abs(np.linalg.eigvalsh(vb)))))
    nu = symplectic_eigenvalues(canonical)
    if np.any(np.isnan(nu)):
        status = UncertaintyStatus.NOT_POSITIVE
    elif values[0] < -tol:
        status = UncertaintyStatus.BELOW_ZERO_POINT
    else:
        status = UncertaintyStatus.PHYSICAL
    return UncertaintyCheck(status=status, symplectic_eigenvalues=nu, min_eigenvalue=float(values[0]),
                            tolerance=tol)


def _frame(frame: str) -> str:
    if frame not in FRAMES:
        raise ConfigError(f"frame: got {frame!r}, expected one of {', '.join(FRAMES)}")
    return frame


def _mode_index(mode) -> int:
    if isinstance(mode, str):
        if mode not in MODE_NAMES:
            raise ConfigError(f"mode: got {mode!r}, expected one of {', '.join(MODE_NAMES)} or 0-2")
        return MODE_NAMES.index(mode)
    if isinstance(mode, bool) or not isinstance(mode, int | np.integer) or not 0 <= mode < 3:
        raise ConfigError(f"mode: got {mode!r}, expected one of {', '.join(MODE_NAMES)} or 0-2")
    return int(mode)


@dataclass(frozen=True, eq=False)
class GaussianState:
    """A Gaussian state of the motion: symmetrised covariance of the state in one frame.

    Build it with :meth:`from_rotating`, :meth:`from_lab`, :meth:`from_mode_covariance`,
    :func:`ground_state` or :func:`thermal_state`; see the module docstring for the conventions.

    Attributes
    ----------
    covariance : ndarray (6, 6)
        Symmetrised covariance of the state ``(r, v)`` in ``frame`` [m^2, m^2/s, m^2/s^2], zero
        point included.
    frame : {"lab", "rotating"}
        The frame of ``covariance``.
    theta_rad : float
        Saddle angle theta [rad] at the instant of the state.
    omega_rad_s : float
        Rotation rate Omega = d theta / dt [rad/s] at that instant.
    mass_kg : float
        Particle mass [kg].
    allow_unphysical : bool
        Keep a covariance that violates the uncertainty relation (default: refuse it).
    uncertainty : UncertaintyCheck
        The uncertainty check of the covariance (computed, not passed).

    Raises
    ------
    ConfigError
        Bad shapes, an asymmetric covariance, an unknown frame, or (unless ``allow_unphysical``) a
        covariance that violates ``V + i (hbar/2) Omega_s >= 0``.
    """

    covariance: np.ndarray
    frame: str
    theta_rad: float
    omega_rad_s: float
    mass_kg: float
    allow_unphysical: bool = field(default=False, kw_only=True)
    uncertainty: UncertaintyCheck = field(init=False, repr=False)

    def __post_init__(self):
        _frame(self.frame)
        c = np.array(self.covariance, float)
        if c.shape != (6, 6) or not np.all(np.isfinite(c)):
            raise ConfigError(f"covariance: expected a finite (6, 6) state covariance, got shape "
                              f"{c.shape}")
        sd = np.sqrt(np.abs(np.diag(c)))
        sd[sd == 0] = 1.0
        asym = np.max(np.abs(c - c.T) / np.outer(sd, sd))
        if asym > SYMMETRY_RTOL:
            raise ConfigError(f"covariance: not symmetric (relative asymmetry {float(asym):.3g} > "
                              f"{SYMMETRY_RTOL:g}); expected a symmetrised covariance")
        c = 0.5 * (c + c.T)
        c.setflags(write=False)
        object.__setattr__(self, "covariance", c)
        for name, unit in (("theta_rad", "rad"), ("omega_rad_s", "rad/s"), ("mass_kg", "kg")):
            value = getattr(self, name)
            try:
                number = float(value)
            except (TypeError, ValueError):
                number = math.nan
            if not math.isfinite(number) or (name == "mass_kg" and number <= 0):
                raise ConfigError(f"{name}: got {value!r}, expected a finite number in {unit}"
                                  + (" > 0" if name == "mass_kg" else ""))
            object.__setattr__(self, name, number)
        check = _uncertainty_check(self.canonical_covariance(frame="rotating"))
        object.__setattr__(self, "uncertainty", check)
        if not (check.is_physical or self.allow_unphysical):
            raise ConfigError(
                "covariance: violates the uncertainty relation V + i hbar/2 Omega_s >= 0 "
                f"({check.status.value}: symplectic eigenvalues "
                f"{np.round(check.symplectic_eigenvalues, 6).tolist()} in units of hbar/2, expected "
                ">= 1); expected the symmetrised covariance of a quantum state, zero point included "
                "(pass allow_unphysical=True to keep it)")

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_rotating(cls, covariance, *, omega_rad_s: float, mass_kg: float, theta_rad: float = 0.0,
                      allow_unphysical: bool = False) -> GaussianState:
        """A state from the covariance of the rotating-frame state ``x' = (r', v')``.

        Parameters
        ----------
        covariance : ndarray (6, 6)
            Symmetrised covariance of ``x'`` [m^2, m^2/s, m^2/s^2], e.g. the LTI LQG
            ``design.closed_loop_covariance()[:6, :6]``.
        omega_rad_s : float
            Rotation rate Omega [rad/s].
        mass_kg : float
            Particle mass [kg].
        theta_rad : float
            Saddle angle [rad] at the instant of the state (for the lab-frame view).
        allow_unphysical : bool
            Keep a covariance that violates the uncertainty relation.
        """
        return cls(covariance, "rotating", theta_rad, omega_rad_s, mass_kg,
                   allow_unphysical=allow_unphysical)

    @classmethod
    def from_lab(cls, covariance, *, theta_rad: float, omega_rad_s: float, mass_kg: float,
                 allow_unphysical: bool = False) -> GaussianState:
        """A state from the covariance of the lab-frame state ``x = (r, v)`` at angle theta.

        Parameters
        ----------
        covariance : ndarray (6, 6)
            Symmetrised covariance of ``x`` [m^2, m^2/s, m^2/s^2], e.g. one of
            ``LinearGaussianModel.propagate(...).covariances``.
        theta_rad : float
            Saddle angle theta [rad] at that instant.
        omega_rad_s : float
            Rotation rate Omega [rad/s] at that instant (for the rotating-frame view,
            ``x' = T(theta)^-1 x``).
        mass_kg : float
            Particle mass [kg].
        allow_unphysical : bool
            Keep a covariance that violates the uncertainty relation.
        """
        return cls(covariance, "lab", theta_rad, omega_rad_s, mass_kg,
                   allow_unphysical=allow_unphysical)

    @classmethod
    def from_mode_covariance(cls, modes: NormalModes, covariance, *, theta_rad: float = 0.0,
                             allow_unphysical: bool = False) -> GaussianState:
        """A state from the covariance of the normal coordinates ``zeta`` of ``modes``.

        Parameters
        ----------
        modes : NormalModes
            The modes (rotation rate and mass are taken from them).
        covariance : ndarray (6, 6)
            Symmetrised covariance of ``zeta = (X_1, X_2, X_3, P_1, P_2, P_3)`` [J s]; ``z = S zeta``.
        theta_rad : float
            Saddle angle [rad] at the instant of the state.
        allow_unphysical : bool
            Keep a covariance that violates the uncertainty relation.
        """
        cz = np.asarray(covariance, float)
        if cz.shape != (6, 6):
            raise ConfigError(f"covariance: expected the (6, 6) covariance of the normal "
                              f"coordinates, got {cz.shape}")
        z = modes.symplectic @ cz @ modes.symplectic.T
        tc_inv = np.linalg.inv(canonical_from_state(modes.omega_rad_s, modes.mass_kg))
        return cls(tc_inv @ z @ tc_inv.T, "rotating", theta_rad, modes.omega_rad_s, modes.mass_kg,
                   allow_unphysical=allow_unphysical)

    # ------------------------------------------------------------------ views
    def state_covariance(self, *, frame: str) -> np.ndarray:
        """Covariance (6, 6) of the state ``(r, v)`` in ``frame`` [m^2, m^2/s, m^2/s^2]."""
        if _frame(frame) == self.frame:
            return self.covariance.copy()
        if frame == "lab":
            t = frame_transform(self.theta_rad, self.omega_rad_s)
        else:
            t = inverse_frame_transform(self.theta_rad, self.omega_rad_s)
        out = t @ self.covariance @ t.T
        return 0.5 * (out + out.T)

    def canonical_covariance(self, *, frame: str) -> np.ndarray:
        """Covariance (6, 6) of the canonical ``z = (q, p)`` in ``frame`` [m^2, kg m^2/s, kg^2 m^2/s^2].

        Lab: ``(r, m v)``; rotating: ``(r', m (v' + Omega J r'))``.
        """
        if _frame(frame) == "rotating":
            tc = canonical_from_state(self.omega_rad_s, self.mass_kg)
            c = self.state_covariance(frame="rotating")
        else:
            tc = np.diag([1.0] * 3 + [self.mass_kg] * 3)
            c = self.state_covariance(frame="lab")
        out = tc @ c @ tc.T
        return 0.5 * (out + out.T)

    def in_frame(self, frame: str) -> GaussianState:
        """The same state with its covariance held in ``frame``."""
        return GaussianState(self.state_covariance(frame=frame), frame, self.theta_rad,
                             self.omega_rad_s, self.mass_kg, allow_unphysical=self.allow_unphysical)

    def _check_modes(self, modes: NormalModes) -> None:
        if not (math.isclose(modes.omega_rad_s, self.omega_rad_s, rel_tol=1e-9, abs_tol=1e-9)
                and math.isclose(modes.mass_kg, self.mass_kg, rel_tol=1e-12)):
            raise ConfigError(
                f"modes: built at Omega = {modes.omega_rad_s:.9g} rad/s, m = {modes.mass_kg:.6g} kg, "
                f"but the state has Omega = {self.omega_rad_s:.9g} rad/s, m = {self.mass_kg:.6g} kg; "
                "expected the normal modes at the state's rotation rate")

    def mode_covariance(self, modes: NormalModes) -> np.ndarray:
        """Covariance (6, 6) of the normal coordinates ``zeta = S^-1 z`` of ``modes`` [J s]."""
        self._check_modes(modes)
        return modes.mode_covariance(self.canonical_covariance(frame="rotating"),
                                     coordinates="canonical")

    # ------------------------------------------------------------------ figures of merit
    def purity(self) -> float:
        """Purity ``mu = Tr rho^2 = (hbar/2)^3 / sqrt(det V) = prod_k 1 / nu_k`` (dimensionless).

        ``V`` is the canonical covariance (either frame: they differ by a rotation, det 1) and
        ``nu_k`` its symplectic eigenvalues in units of hbar/2 (``det V = prod_k nu_k^2 (hbar/2)^6``).
        1 for a pure state; ``prod_k 1 / (2 n_k + 1)`` for thermal modes.
        """
        return float(np.prod(1.0 / self.uncertainty.symplectic_eigenvalues))

    def occupations(self, modes: NormalModes) -> np.ndarray:
        """Mean occupations ``<b_k^dagger b_k>`` (3,) of the modes (:meth:`NormalModes.occupations`)."""
        self._check_modes(modes)
        return modes.occupations(self.canonical_covariance(frame="rotating"), coordinates="canonical")

    def squeezing_db(self, modes: NormalModes) -> np.ndarray:
        """Quadrature squeezing (3,) of each normal mode relative to the zero point [dB].

        ``-10 log10(lambda_min / (hbar/2))``, ``lambda_min`` the smallest eigenvalue of the 2 x 2
        covariance of ``(X_k, P_k)``: the smallest variance of any quadrature
        ``X_k cos phi + P_k sin phi``. Positive: squeezed below the zero point (0 dB for the vacuum,
        ``20 r / ln 10`` for a squeezed vacuum of squeezing r); negative: above it (thermal).
        """
        cz = self.mode_covariance(modes)
        out = np.empty(3)
        for k in range(3):
            block = cz[np.ix_([k, 3 + k], [k, 3 + k])]
            out[k] = -10.0 * math.log10(np.linalg.eigvalsh(block)[0] / _HALF_HBAR)
        return out

    def log_negativity(self, modes: NormalModes, mode_a, mode_b) -> float:
        """Logarithmic negativity ``E_N = max(0, -ln nu_-)`` between two normal modes (natural log).

        The reduced 4 x 4 covariance of ``(X_a, X_b, P_a, P_b)``, partially transposed
        (``P_b -> -P_b``); ``nu_-`` is its smallest symplectic eigenvalue in units of hbar/2 (see
        :func:`logarithmic_negativity`). Modes are indices 0-2 or names of ``MODE_NAMES``.
        """
        a, b = _mode_index(mode_a), _mode_index(mode_b)
        if a == b:
            raise ConfigError(f"mode_b: got the same mode as mode_a ({MODE_NAMES[a]}); expected two "
                              "different modes")
        idx = [a, b, 3 + a, 3 + b]
        return logarithmic_negativity(self.mode_covariance(modes)[np.ix_(idx, idx)])

    def coherence_length_m(self, axis, *, frame: str = "lab") -> float:
        """Coherence length xi [m] along an axis: the 1/e width of ``|rho(x, x')|`` in ``x - x'``.

        Parameters
        ----------
        axis : {"x", "y", "z"} or int
            The axis (lab x, y, z; or rotating x', y', z for ``frame="rotating"``).
        frame : {"lab", "rotating"}
            Frame of the axis; the momentum is the canonical one (lab ``m v``; rotating
            ``p' = m (v' + Omega J r')``, not ``m v'``).

        Notes
        -----
        The reduced state of the axis has the Wigner function of the 2 x 2 covariance
        ``[[s_x^2, c], [c, s_p^2]]`` of ``(x, p)``. With ``rho(X + y/2, X - y/2) =
        int dp W(X, p) exp(i p y / hbar)`` and ``W(X, p) = N(X; 0, s_x^2) N(p; c X / s_x^2,
        det / s_x^2)``, ``det = s_x^2 s_p^2 - c^2``,

            |rho(x, x')| ∝ exp(-(x + x')^2 / (8 s_x^2)) exp(-(x - x')^2 det / (2 hbar^2 s_x^2)).

        At fixed ``x + x'`` it falls to 1/e of its value on the diagonal at
        ``|x - x'| = xi = sqrt(2) hbar s_x / sqrt(det)``; for a pure minimum-uncertainty state
        (``det = hbar^2 / 4``) ``xi = 2 sqrt(2) s_x``, and xi shrinks as ``1 / sqrt(2 n + 1)`` when
        the state is mixed. ``inf`` if ``det <= 0`` (an unphysical, perfectly coherent covariance).
        """
        if isinstance(axis, str):
            if axis not in LAB_AXES:
                raise ConfigError(f"axis: got {axis!r}, expected one of {', '.join(LAB_AXES)} or 0-2")
            axis = LAB_AXES.index(axis)
        if isinstance(axis, bool) or not isinstance(axis, int | np.integer) or not 0 <= axis < 3:
            raise ConfigError(f"axis: got {axis!r}, expected one of {', '.join(LAB_AXES)} or 0-2")
        v = self.canonical_covariance(frame=frame)
        sx2, sp2, c = v[axis, axis], v[3 + axis, 3 + axis], v[axis, 3 + axis]
        return float(coherence_length_from_moments(sx2, sx2 * sp2 - c * c))


def coherence_length_from_moments(position_variance_m2, determinant):
    """xi = sqrt(2) hbar s_x / sqrt(det) [m] (see :meth:`GaussianState.coherence_length_m`).

    Parameters
    ----------
    position_variance_m2 : float or ndarray
        s_x^2 [m^2] of the axis.
    determinant : float or ndarray
        det of the axis's (x, p) covariance, p the canonical momentum [m^2 kg^2 m^2/s^2]; inf
        where it is <= 0 (an unphysical, perfectly coherent covariance).
    """
    det = np.asarray(determinant, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        xi = math.sqrt(2.0) * sc.hbar * np.sqrt(position_variance_m2) / np.sqrt(det)
    return np.where(det > 0, xi, np.inf)


# ---------------------------------------------------------------------- states of the modes
def thermal_state(modes: NormalModes, *, occupations=None, temperature_K: float | None = None,
                  theta_rad: float = 0.0) -> GaussianState:
    """Each normal mode in a thermal state: ``C_zeta = hbar (n_k + 1/2)`` on ``X_k`` and ``P_k``.

    Parameters
    ----------
    modes : NormalModes
    occupations : array_like (3,), optional
        ``n_k >= 0`` in the order of ``MODE_NAMES``.
    temperature_K : float, optional
        Instead of ``occupations``: ``n_k = 1 / (exp(hbar nu_k / k_B T) - 1)`` at each mode's own
        frequency ``nu_k > 0`` [K]. This is not a Gibbs state of ``H'`` (which is indefinite when a
        mode has negative energy and has none), but each mode at temperature T.
    theta_rad : float
        Saddle angle [rad] at the instant of the state.
    """
    if (occupations is None) == (temperature_K is None):
        raise ConfigError("thermal_state: give exactly one of occupations or temperature_K")
    if temperature_K is not None:
        if not (math.isfinite(temperature_K) and temperature_K > 0):
            raise ConfigError(f"temperature_K: got {temperature_K!r}, expected a temperature > 0 K")
        n = 1.0 / np.expm1(sc.hbar * modes.frequencies_rad_s / (sc.k * temperature_K))
    else:
        n = np.asarray(occupations, float)
        if n.shape != (3,) or not np.all(np.isfinite(n)) or np.any(n < 0):
            raise ConfigError(f"occupations: got {np.asarray(occupations).tolist()!r}, expected "
                              "3 finite occupations >= 0")
    cz = np.diag(np.tile(sc.hbar * (n + 0.5), 2))
    return GaussianState.from_mode_covariance(modes, cz, theta_rad=theta_rad)


def ground_state(modes: NormalModes, *, theta_rad: float = 0.0) -> GaussianState:
    """Every normal mode in its vacuum: ``C_zeta = (hbar/2) I``, ``z = S zeta`` (rotating frame).

    The ground state of ``|H'|`` mode by mode: for a negative-energy mode it is the state of zero
    quanta (the highest-energy state of that mode), the same Gaussian either way. It is a
    stationary state of the conservative rotating-frame motion; damping and force noise heat it.

    Parameters
    ----------
    modes : NormalModes
    theta_rad : float
        Saddle angle [rad] at the instant of the state.
    """
    return thermal_state(modes, occupations=np.zeros(3), theta_rad=theta_rad)


# ---------------------------------------------------------------------- summary
@dataclass(frozen=True, eq=False)
class GaussianFigures:
    """The figures of merit of one Gaussian state (see the module docstring for the formulas).

    Attributes
    ----------
    purity : float
        ``Tr rho^2`` (dimensionless).
    occupations : ndarray (3,)
        ``<b_k^dagger b_k>`` per normal mode (``MODE_NAMES`` order).
    krein_signs : ndarray of int (3,)
        The modes' Krein signs (a negative-energy mode still has ``n_k >= 0``).
    squeezing_db : ndarray (3,)
        Quadrature squeezing per mode relative to the zero point [dB] (positive: squeezed).
    log_negativity : ndarray (3,)
        ``E_N`` (natural log) of the mode pairs ``MODE_PAIRS``.
    coherence_lengths_m : ndarray (3,)
        Coherence length along the lab axes x, y, z [m].
    symplectic_eigenvalues : ndarray (3,)
        In units of hbar/2.
    is_physical : bool
        Whether the covariance satisfies the uncertainty relation.
    """

    purity: float
    occupations: np.ndarray
    krein_signs: np.ndarray
    squeezing_db: np.ndarray
    log_negativity: np.ndarray
    coherence_lengths_m: np.ndarray
    symplectic_eigenvalues: np.ndarray
    is_physical: bool


def figures_of_merit(state: GaussianState, modes: NormalModes) -> GaussianFigures:
    """Every figure of merit of ``state`` with respect to the normal modes ``modes``.

    Parameters
    ----------
    state : GaussianState
    modes : NormalModes
        The normal modes at the state's rotation rate.
    """
    return GaussianFigures(
        purity=state.purity(), occupations=state.occupations(modes),
        krein_signs=np.asarray(modes.krein_signs).copy(), squeezing_db=state.squeezing_db(modes),
        log_negativity=np.array([state.log_negativity(modes, a, b) for a, b in MODE_PAIRS]),
        coherence_lengths_m=np.array([state.coherence_length_m(a) for a in LAB_AXES]),
        symplectic_eigenvalues=state.uncertainty.symplectic_eigenvalues.copy(),
        is_physical=state.uncertainty.is_physical)


# ---------------------------------------------------------------------- Wigner sampling
def sample_wigner(state: GaussianState, n: int, *, seed, equilibrium_state=None) -> np.ndarray:
    """Lab-frame states (n, 6) [m, m/s] drawn from the Wigner function of ``state`` (zero mean).

    A classical ensemble of the linear dynamics started from these samples reproduces the
    symmetrised (Wigner) moments of the quantum state at every later time, because the Wigner
    function of a Gaussian state evolves like a classical density under linear dynamics with
    white force noise. The samples are lab states at the state's angle ``theta_rad``: start the
    simulator where its drive has that angle (``theta(0) = 0`` for a constant rate).

    Parameters
    ----------
    state : GaussianState
    n : int
        Number of samples.
    seed : int or numpy.random.SeedSequence
        Root of a :class:`numpy.random.SeedSequence`; the same seed gives the same samples.
    equilibrium_state : array_like (6,), optional
        Lab state [m, m/s] added to every sample: pass ``model.equilibrium_state`` to get the
        absolute states ``saddlectl.simulate(..., initial=...)`` takes. Default: deviations from
        the equilibrium.
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ConfigError(f"n: got {n!r}, expected an integer >= 1")
    cov = state.state_covariance(frame="lab")
    sd = np.sqrt(np.diag(cov))
    if np.any(sd <= 0):
        raise ConfigError("state: a lab-frame variance is not positive; cannot sample it")
    seq = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    samples = gaussian_samples(cov, int(n), seed=seq)
    if equilibrium_state is not None:
        eq = np.asarray(equilibrium_state, float)
        if eq.shape != (6,):
            raise ConfigError(f"equilibrium_state: expected a lab state (6,) [m, m/s], got {eq.shape}")
        samples = samples + eq
    return samples

