"""The saddle trap as a periodic linear system in the lab frame (or in the frame rotating at the mean rate).

The ideal rotating saddle has a rotating-frame shortcut: in the frame turning with the pattern the
linearization is constant. A lab-fixed ellipticity, a rotation modulation or a power modulation
leave none, and their stability needs Floquet theory
(:func:`saddlectl.stability.floquet_analysis.floquet`). The lab-frame Jacobian
``A(t) = J0 + p(t) dJ(theta(t); e)`` is the Fourier series of :mod:`saddlectl.linear.lab`
(:func:`~saddlectl.linear.lab.linearization`, with the ellipticity and power modulation described
there); the drive is :class:`saddlectl.drive.Drive`, e.g. a **rotation modulation**
``Omega(t) = Omega0 (1 + eps cos(nu t))``, ``nu = 2 pi f``:
``theta(t) = Omega0 t + (eps Omega0 / nu) sin(nu t)``.

Frames and periods
------------------
``frame="lab"``: ``A(t)`` above; periodic when every active period -- ``Theta / Omega0`` (``Theta``
the angular period of the pattern, ``pi`` for ``l = 0, +-2``), ``2 pi / nu`` (rotation modulation),
``2 pi / nu_P`` (power modulation) -- is commensurate; the period is their least common multiple.
``frame="rotating"``: the frame turning at the *mean* rate, ``x_lab = T(Omega0 t) x'``
(:func:`saddlectl.frames.frame_transform`), ``A' = T^-1 A T - T^-1 dT/dt``. There the
ideal saddle is constant, a rotation modulation is a wobble ``phi(t)`` of the pattern (period
``2 pi / nu`` whatever ``Omega0``), a lab-fixed ellipse turns backwards (period ``pi / Omega0``).
``frame="auto"`` takes the frame with the shorter common period (the lab frame on a tie), so an
Omega modulation at any frequency is exact, without commensurability with the rotation. Growth
rates (Lyapunov exponents) are the same in both frames because ``T(theta)`` and its inverse are
bounded; multipliers refer to the period used (:attr:`PeriodicLinearModel.period_s`).

Half-turn sign: for the ideal trap the lab monodromy over ``pi / Omega0`` is
``T(pi) expm(A' pi / Omega0) T(0)^-1`` with ``T(pi) = diag(R(pi), R(pi)) T(0)`` and
``R(pi) = diag(-1, -1, 1)``, so the transverse lab multipliers are ``-exp(lambda pi / Omega0)`` and
the axial ones ``+exp(lambda pi / Omega0)``, ``lambda`` the rotating-frame eigenvalues.

Numerics: the Floquet problem is solved for the scaled state ``y = [r, v / omega_s]``
(``omega_s`` the largest trap rate), which leaves multipliers unchanged and makes the Magnus step
rule ``h ||A|| <= step_norm`` meaningful (SI states mix ``1`` and ``1e12``). It is the balancing
:func:`~saddlectl.stability.floquet_analysis.floquet` would otherwise choose itself (its
``balance`` option, switched off here so that results describe ``y`` exactly).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from saddlectl.drive import Drive, common_period
from saddlectl.errors import ConfigError, SolverError, SolverStatus
from saddlectl.frames import FRAMES, ROTATION_GENERATOR, block_rotation
from saddlectl.linalg.expm import expm_batch
from saddlectl.linear.lab import JacobianSeries, linearization
from saddlectl.stability.floquet_analysis import (
    FloquetBatchResult,
    FloquetResult,
    FloquetStatus,
    floquet,
    floquet_batch,
    register_system_batch,
)

__all__ = [
    "Drive",
    "PeriodicLinearModel",
    "common_period",
    "lab_floquet",
    "lab_frame_system",
]

_N_THETA = 16  # angles sampled for the Fourier series of dJ(theta)
_SERIES_RTOL = 1e-10  # relative agreement required between the series and CasADi
STEP_NORM = 0.1  # default h ||A|| of the Magnus steps of a map point
SUBSTEPS = 8  # Magnus steps per periodic-Schur factor
MIN_STEPS = 16  # at least this many steps per period


class Discretization(NamedTuple):
    """Magnus-6 discretisation of one period: ``n_intervals`` periodic-Schur factors of ``substeps`` steps."""

    n_intervals: int
    substeps: int


# ------------------------------------------------------------------------------------------ drive
# The drive (mean rotation rate, rotation and power modulation) is :class:`saddlectl.drive.Drive`,
# the one Omega(t) / p(t) description; ``Drive`` and ``common_period`` are re-exported here.


# --------------------------------------------------------------------------- the periodic system
def _to_mean_frame(lab: np.ndarray, t: np.ndarray, omega) -> np.ndarray:
    """``T^-1 A T - T^-1 dT/dt`` with ``T = T(omega t)`` (:func:`frame_transform`).

    ``T(theta) = diag(R, R) C`` with ``C = [[I, 0], [omega J, I]]`` (``J`` the generator of
    rotations about z), hence ``T^-1 dT/dt = omega diag(J, J)`` and
    ``A' = C^-1 diag(R, R)^T A diag(R, R) C - omega diag(J, J)``. ``lab`` (m, 6, 6) at times
    ``t`` (m,), ``omega`` a scalar or an array (m,) [rad/s].
    """
    w = np.broadcast_to(np.asarray(omega, float), t.shape)
    rot = block_rotation(w * t)
    turned = rot.transpose(0, 2, 1) @ lab @ rot
    wj = w[:, None, None] * ROTATION_GENERATOR
    out = turned.copy()
    # C^-1 X C with C = [[I, 0], [W, I]], W = omega J: blocks [[a, b], [c, d]] ->
    # [[a + b W, b], [c + d W - W a - W b W, d - W b]]
    a, b, c, d = turned[:, :3, :3], turned[:, :3, 3:], turned[:, 3:, :3], turned[:, 3:, 3:]
    bw = b @ wj
    out[:, :3, :3] = a + bw
    out[:, 3:, :3] = c + d @ wj - wj @ a - wj @ bw
    out[:, 3:, 3:] = d - wj @ b
    out[:, :3, :3] -= wj
    out[:, 3:, 3:] -= wj
    return out


@dataclass(frozen=True, eq=False)
class PeriodicLinearModel:
    """``x'(t) = A(t) x(t)``: the saddle linearised at its equilibrium, periodic with ``period_s``.

    Attributes
    ----------
    series : JacobianSeries
        Lab-frame Jacobian of the setup (with its ellipticity).
    drive : Drive
        Mean rotation rate and modulations.
    frame : {"lab", "rotating"}
        ``"lab"``: lab state ``[x, y, z, vx, vy, vz]``; ``"rotating"``: state in the frame turning
        at the mean rate ``Omega0`` (``x_lab = T(Omega0 t) x'``).
    period_s : float
        Period of ``A(t)`` [s].
    rate_scale_rad_s : float
        ``omega_s`` [rad/s] of the scaled state ``y = [r, v / omega_s]`` used by :meth:`floquet`.
    lti : bool
        True when ``A`` is constant (ideal trap in the rotating frame).
    """

    series: JacobianSeries
    drive: Drive
    frame: str
    period_s: float
    rate_scale_rad_s: float
    lti: bool = False

    def A(self, t) -> np.ndarray:
        """State matrix at times ``t`` [s] (SI state), shape ``(*t.shape, 6, 6)`` [1, 1/s, 1/s^2]."""
        t = np.asarray(t, float)
        d = self.drive
        flat = t.ravel()
        lab = self.series(d.theta(flat), d.power_scale(flat))
        if self.frame == "lab":
            return lab.reshape(*t.shape, 6, 6)
        return _to_mean_frame(lab, flat, d.omega_rad_s).reshape(*t.shape, 6, 6)

    @property
    def scale(self) -> np.ndarray:
        """``S = diag(1, 1, 1, omega_s, omega_s, omega_s)`` with ``x = S y``."""
        return np.array([1.0, 1.0, 1.0, *([self.rate_scale_rad_s] * 3)])

    def scaled_A(self, t) -> np.ndarray:
        """``S^-1 A(t) S`` [1/s] for the scaled state ``y = [r, v / omega_s]``."""
        s = self.scale
        return self.A(t) * (s[None, :] / s[:, None])

    def discretization(self, step_norm: float = STEP_NORM, substeps: int = SUBSTEPS,
                       min_steps: int = MIN_STEPS) -> Discretization:
        """``(n_intervals, substeps)`` for :func:`floquet`: Magnus steps with ``h ||A|| <= step_norm``.

        ``||A||`` is the largest ``sqrt(||A||_1 ||A||_inf)`` (an upper bound of the 2-norm) of the
        scaled matrix on 8 sample times; the steps (at least
        ``min_steps``) are grouped ``substeps`` to a factor, which keeps the periodic Schur
        decomposition small without losing accuracy (each factor spans ``h ||A|| <= ~1``).
        """
        T = self.period_s
        ts = (np.arange(8) + 0.5) * (T / 8)
        norm = float(np.max(_norm_bound(self.scaled_A(ts))))
        return Discretization(*_steps(T * norm, step_norm, substeps, min_steps))


    def floquet(self, **options: Any) -> FloquetResult:
        """Floquet multipliers over :attr:`period_s` (``options`` go to :func:`floquet`).

        Defaults: the discretization of :meth:`discretization` (Magnus-6, ``h ||A|| <= 0.1``,
        multipliers to about 1e-9) and ``stability_tol_per_s = 1e-3 gamma / 2``: the multipliers of
        a lightly damped trap sit at ``exp(-gamma T / 2)``, and that margin separates decay from
        neutral stability far above the integration error, down to 1e-6 mbar.

        The result describes the scaled state ``y = S^-1 x`` (:attr:`scale`): multipliers and
        exponents are those of ``x``; the monodromy of ``x`` is ``S M S^-1``
        (:meth:`monodromy_si`).
        """
        if "stability_tol_per_s" not in options:
            options["stability_tol_per_s"] = 1e-3 * 0.5 * self.series_damping()
        if "n_intervals" not in options and "substeps" not in options:
            options["n_intervals"], options["substeps"] = self.discretization()
        # the scaled state y = [r, v / omega_s] is this system's balancing (see the module
        # docstring); :func:`~saddlectl.stability.floquet_batch` of systems integrates exactly the same way
        options.setdefault("balance", False)
        return floquet(self.scaled_A, self.period_s, vectorized=True, **options)

    def series_damping(self) -> float:
        """Amplitude damping rate gamma [1/s] read off the velocity block of ``J0``."""
        return float(-np.mean(np.diag(self.series.base)[3:]))

    def monodromy_si(self, result: FloquetResult) -> np.ndarray:
        """Monodromy of the SI state from a result of :meth:`floquet`."""
        s = self.scale
        return result.monodromy * (s[:, None] / s[None, :])


def _norm_bound(a: np.ndarray) -> np.ndarray:
    """``sqrt(||A||_1 ||A||_inf) >= ||A||_2`` for a stack of matrices (cheaper than an SVD)."""
    return np.sqrt(np.abs(a).sum(axis=-2).max(axis=-1) * np.abs(a).sum(axis=-1).max(axis=-1))


def _steps(period_norm: float, step_norm: float, substeps: int, min_steps: int) -> tuple[int, int]:
    n_steps = max(int(min_steps), math.ceil(period_norm / step_norm))
    return max(1, math.ceil(n_steps / substeps)), int(substeps)


def _periods(series: JacobianSeries, drive: Drive, frame: str) -> list[float]:
    w = drive.omega_rad_s
    periods = []
    turning = math.isfinite(series.theta_period_rad) and w > 0
    if frame == "lab":
        if turning:
            periods.append(series.theta_period_rad / w)
        if drive.rotation_modulated and turning:
            periods.append(1.0 / drive.rotation_frequency_hz)
    else:
        if series.ellipticity != 0 and w > 0:
            periods.append(math.pi / w)
        if drive.rotation_modulated and math.isfinite(series.theta_period_rad):
            periods.append(1.0 / drive.rotation_frequency_hz)
    if drive.power_modulated:
        periods.append(1.0 / drive.power_frequency_hz)
    return periods


def lab_frame_system(model, omega_rad_s: float, *, ellipticity: float | None = None,
                     modulation: Drive | None = None, frame: str = "auto",
                     max_multiple: int = 64) -> PeriodicLinearModel:
    """The periodic linear model of a setup rotating at mean rate ``omega_rad_s``.

    Parameters
    ----------
    model : TrapModel
        The setup; its ``beam.ellipticity`` and ``modulation`` are used unless overridden.
    omega_rad_s : float
        Mean rotation rate Omega0 [rad/s], >= 0.
    ellipticity : float, optional
        Overrides ``beam.ellipticity`` (dimensionless, in (-1, 1)).
    modulation : Drive, optional
        Overrides the setup's modulation (its ``omega_rad_s`` is replaced by ``omega_rad_s``).
    frame : {"auto", "lab", "rotating"}
        See the module docstring.
    max_multiple : int
        Largest accepted common period in units of the longest active period.

    Returns
    -------
    PeriodicLinearModel

    Raises
    ------
    ConfigError
        Bad frame, or the active periods are not commensurate in the requested frame (in any
        frame for ``"auto"``).
    """
    if frame not in ("auto", *FRAMES):
        raise ConfigError(f"frame: got {frame!r}, expected one of auto, {', '.join(FRAMES)}")
    if ellipticity is None:
        ellipticity = float(getattr(model.setup.beam, "ellipticity", 0.0))
    if modulation is None:
        drive = Drive.from_setup(model.setup, omega_rad_s)
    else:
        if not modulation.periodic:
            raise ConfigError(f"modulation: got a {modulation.kind} drive ({modulation.description}); "
                              "the lab-frame periodic model takes a constant or sinusoidally "
                              "modulated drive")
        drive = Drive(float(omega_rad_s), modulation.rotation_depth, modulation.rotation_frequency_hz,
                      modulation.power_depth, modulation.power_frequency_hz)
    series = linearization(model).series(ellipticity)
    omega_s = series.rate_scale_rad_s
    candidates = {}
    for name in ("lab", "rotating"):
        if frame not in ("auto", name):
            continue
        periods = _periods(series, drive, name)
        if not periods:
            candidates[name] = (None, True)  # constant system
            continue
        candidates[name] = (common_period(periods, max_multiple=max_multiple), False)
    if frame == "auto":
        usable = {k: v for k, v in candidates.items() if v[1] or v[0] is not None}
        if not usable:
            raise ConfigError(
                f"no common period: rotation Omega0 = {drive.omega_rad_s:.6g} rad/s, ellipticity "
                f"{ellipticity:g}, modulation frequencies {drive.rotation_frequency_hz:.6g} Hz "
                f"(rotation) and {drive.power_frequency_hz:.6g} Hz (power) are not commensurate "
                f"within {max_multiple} periods; choose frequencies with a simple rational ratio")
        # prefer a constant system, then the shorter period, then the lab frame
        def rank(item):
            name, (period, constant) = item
            return (not constant, period if period is not None else 0.0, name != "lab")
        chosen, (period, constant) = min(usable.items(), key=rank)
    else:
        chosen = frame
        period, constant = candidates[frame]
        if period is None and not constant:
            raise ConfigError(
                f"frame {frame!r}: the active periods {_periods(series, drive, frame)} s are not "
                f"commensurate within {max_multiple} periods; use frame='auto'")
    if constant:
        # any period will do; use the lab half-turn (or the trap's own time scale if not turning)
        w = drive.omega_rad_s
        theta_period = series.theta_period_rad if math.isfinite(series.theta_period_rad) else math.pi
        period = theta_period / w if w > 0 else 2 * math.pi / omega_s
    return PeriodicLinearModel(series=series, drive=drive, frame=chosen, period_s=float(period),
                               rate_scale_rad_s=omega_s, lti=constant)


def _stacked_A(systems: list[PeriodicLinearModel], tau: np.ndarray) -> np.ndarray:
    """``T_i S^-1 A_i(T_i tau) S``: the scaled matrices in the time ``tau = t / T_i`` (N, m, 6, 6).

    All systems share one :class:`JacobianSeries`.
    """
    series = systems[0].series
    periods = np.array([sy.period_s for sy in systems])
    t = periods[:, None] * tau[None, :]
    theta = np.stack([sy.drive.theta(ti) for sy, ti in zip(systems, t, strict=True)])
    power = np.stack([sy.drive.power_scale(ti) for sy, ti in zip(systems, t, strict=True)])
    out = series(theta, power)
    rotating = np.array([sy.frame == "rotating" for sy in systems])
    if rotating.any():
        m = tau.size
        omegas = np.array([sy.drive.omega_rad_s for sy in systems])[rotating]
        flat = out[rotating].reshape(-1, 6, 6)
        turned = _to_mean_frame(flat, t[rotating].ravel(), np.repeat(omegas, m))
        out[rotating] = turned.reshape(-1, m, 6, 6)
    scale = systems[0].scale
    return out * (scale[None, :] / scale[:, None]) * periods[:, None, None, None]


def _column_floquet(systems: list[PeriodicLinearModel]) -> FloquetBatchResult:
    """:func:`~saddlectl.stability.floquet_batch` of many systems (a column of a stability map).

    The same method as :meth:`PeriodicLinearModel.floquet` with its default discretization
    (:meth:`PeriodicLinearModel.discretization`: Magnus-6 steps with ``h ||A|| <= STEP_NORM``) --
    each system integrated over its own period in the time ``tau = t / T``, a constant system (the
    ideal trap in the rotating frame) taken from the eigenvalues of its matrix -- but vectorised
    over the systems: in the time ``tau`` every system has period 1, and those sharing a
    :class:`JacobianSeries` and needing the same number of Magnus steps go through one call of the
    callable form of :func:`~saddlectl.stability.floquet_batch` (``method="direct"``: the largest
    multiplier is the dominant eigenvalue of each monodromy, accurate whatever the spread of the
    others; a monodromy that overflows falls back to the periodic Schur form of its factors).
    Multipliers and exponents are those of the SI state, the monodromy that of the SI state
    (``S M S^-1``, :attr:`PeriodicLinearModel.scale` in ``balancing``), the stability margin that of
    :meth:`PeriodicLinearModel.floquet` (``1e-3 gamma / 2``).

    Raises
    ------
    SolverError
        A system's matrix is not finite or its periodic QR iteration failed (a map then
        analyses its points one by one).
    """
    n = len(systems)
    periods = np.array([sy.period_s for sy in systems])
    mult = np.full((n, 6), np.nan, dtype=complex)
    log_abs, arg = np.full((n, 6), np.nan), np.full((n, 6), np.nan)
    growth, monodromy = np.full(n, np.nan), np.full((n, 6, 6), np.nan)
    n_steps = np.zeros(n, dtype=int)
    constant = [i for i, sy in enumerate(systems) if sy.lti]
    if constant:  # A constant: the multipliers are exp(eig(A) T), no integration needed
        a0 = np.stack([systems[i].scaled_A(np.zeros(1))[0] for i in constant])
        eig = np.linalg.eigvals(a0)
        lam = eig * periods[constant, None]
        order = np.lexsort((-lam.imag, -lam.real), axis=-1)
        lam = np.take_along_axis(lam, order, axis=-1)
        growth[constant] = eig.real.max(axis=1)
        log_abs[constant], arg[constant] = lam.real, np.angle(np.exp(1j * lam.imag))
        with np.errstate(over="ignore", under="ignore"):
            mult[constant] = np.exp(lam)
            monodromy[constant] = expm_batch(a0 * periods[constant, None, None])
    groups: dict[int, list[int]] = {}
    for i, sy in enumerate(systems):
        if not sy.lti:
            groups.setdefault(id(sy.series), []).append(i)
    finest = 0
    for members in groups.values():
        group = [systems[i] for i in members]
        sample = _stacked_A(group, (np.arange(8) + 0.5) / 8)
        norms = _norm_bound(sample).max(axis=1)
        intervals = np.array([_steps(v, STEP_NORM, SUBSTEPS, MIN_STEPS)[0] for v in norms])
        for k in np.unique(intervals):
            subset = [members[j] for j in np.nonzero(intervals == k)[0]]
            chunk = [systems[i] for i in subset]
            # all periods are 1 in the time tau: every row of the times is the same
            result = floquet_batch(lambda ts, chunk=chunk: _stacked_A(chunk, ts[0]),
                                   np.ones(len(chunk)), n_intervals=int(k), substeps=SUBSTEPS,
                                   method="direct", balance=False)
            failed = [(sy, st) for sy, st in zip(chunk, result.status, strict=True)
                      if st is not FloquetStatus.OK]
            if failed:
                system, status = failed[0]
                raise SolverError(f"batch Floquet analysis failed ({status.value}) for the system "
                                  f"with period {system.period_s:.6g} s in the {system.frame} frame",
                                  status=SolverStatus.NONFINITE if status is FloquetStatus.NONFINITE
                                  else SolverStatus.NOT_CONVERGED)
            mult[subset], log_abs[subset] = result.multipliers, result.log_abs_multipliers
            arg[subset] = np.angle(result.multipliers)
            growth[subset] = result.log_abs_multipliers[:, 0] / periods[subset]
            monodromy[subset] = result.monodromy
            n_steps[subset] = int(k) * SUBSTEPS
            finest = max(finest, int(k))
    scale = np.stack([sy.scale for sy in systems])
    monodromy = monodromy * (scale[:, :, None] / scale[:, None, :])
    tol = np.array([1e-3 * 0.5 * sy.series_damping() for sy in systems])
    with np.errstate(over="ignore"):
        max_abs = np.exp(log_abs[:, 0])
    return FloquetBatchResult(
        period_s=periods, multipliers=mult, log_abs_multipliers=log_abs,
        exponents=(log_abs + 1j * arg) / periods[:, None], growth_rate_per_s=growth,
        max_abs_multiplier=max_abs, stable=growth < -tol, stability_tol_per_s=tol,
        monodromy=monodromy, balancing=scale, status=np.full(n, FloquetStatus.OK, dtype=object),
        n_intervals=finest, substeps=SUBSTEPS, method="direct", n_steps=n_steps)


register_system_batch(PeriodicLinearModel, _column_floquet)


def lab_floquet(model, omega_rad_s: float, *, ellipticity: float | None = None,
                modulation: Drive | None = None, frame: str = "auto", **options: Any) -> FloquetResult:
    """Floquet multipliers of the setup at mean rotation ``omega_rad_s`` [rad/s].

    Shorthand for ``lab_frame_system(model, omega_rad_s, ...).floquet(**options)``.
    """
    system = lab_frame_system(model, omega_rad_s, ellipticity=ellipticity, modulation=modulation,
                              frame=frame)
    return system.floquet(**options)

