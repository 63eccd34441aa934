"""Calibrate a setup from measured detector records: maximum likelihood on averaged periodograms.

The data: each record's channels ``V = G r + noise`` [V] (``r`` the lab position, ``G`` the
detector's gains [V/m]: one per channel, ``G = diag(g_c)`` with ``g_c > 0``, or with
``cross_talk`` a full matrix, channels x lab axes; a white imprecision floor ``n_c`` [V^2/Hz]
one-sided per channel, independent between channels), reduced to averaged cross-periodogram
matrices ``P`` (:func:`~saddlectl.calibration.spectra.averaged_periodogram`, ``K`` segments). The
model: ``S(f) = G S_x(f; p) G^T + diag(n)`` with ``S_x`` the lab-frame cross-spectral matrix of
the position of the setup at the free values ``p``
(:func:`~saddlectl.calibration.spectra.position_csd_m2_per_hz`). Gains and floors are shared by
the records (one detector); every record sees the same setup values.

The Whittle likelihood of the vector periodogram (``K P`` complex Wishart with ``K`` degrees of
freedom and scale ``S``), ``-log L = sum K (log det S + tr(S^-1 P))`` over the bins of the band
that holds the peaks, is minimised within bounds (free setup values within a factor 10 of their
start, in log-ratios; log gains and floors) by Fisher scoring with Levenberg damping, first on
bins averaged in groups (a wider capture range for start values whose peaks sit off the data's,
after a coarse scan of each free value), then on every bin. The channels are fitted jointly, not
as independent auto-spectra: the lab x and y motions of a rotating trap are coherent, and treating
their periodograms as independent counted that information twice (errors ~10 % optimistic: the
coverage of the 95 % intervals was 90 %). The standard errors and correlations come from the
information matrix ``I_ab = sum K tr(S^-1 dS_a S^-1 dS_b)`` at the estimate (the expected
information), the derivatives in the setup values by central differences of the model.
:mod:`saddlectl.calibration.quality` reads degenerate combinations off ``I`` and tests the fit
band by band. A parametric bootstrap (``n_bootstrap``) redraws the cross-periodograms from the
fitted spectra (complex Wishart) and refits.

The cross-talk matrix: averaged over the rotation, ``S_x`` is invariant under lab rotations about
z and z is incoherent with x and y, so ``G`` and ``G diag(R(alpha), +-1)`` give the same spectra:
the xy columns of ``G`` are determined up to a rotation about the beam axis and the z column up to
its sign. The fit fixes that gauge by convention: the first channel's lab-y entry is 0 (stated
with error 0), its lab-x entry and the largest entry of the z column are positive. Every other
entry, the leaks between z and the transverse axes included, is determined by the cross-spectra
(and reported with its error); the diagonal fit of a record with cross-talk fails the
goodness-of-fit test (a coherence the model lacks).

Signs: the x-y cross-spectrum is imaginary, its sign the sense of rotation, so the spectra fix the
sign of the y gain against x (an inverted y channel gives a negative gain: the fit, once its peaks
are in place, is compared with its y-flipped twin); the common sign of x and y and the sign of z
are not determined and are taken positive.

The resolution is chosen from the start values: a quarter of the gas linewidth ``gamma / 2 pi``
and an eighth of the closest pair of peaks of a channel; the model is the cross-spectral matrix
convolved with the segment's window
(:func:`~saddlectl.calibration.spectra.windowed_position_csd_m2_per_hz`), so the leakage of the
rectangular window biases nothing.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from saddlectl.calibration.parameters import DEFAULT_FREE_KEYS, FreeKeys
from saddlectl.calibration.quality import (
    GOF_ALPHA,
    band_goodness,
    degenerate_combinations,
    peak_bands,
)
from saddlectl.calibration.spectra import (
    AXES,
    Periodogram,
    averaged_periodogram,
    lab_peak_frequencies_hz,
    rotating_mode_frequencies_rad_s,
    windowed_position_csd_m2_per_hz,
)
from saddlectl.errors import ConfigError, ConfigWarning, SolverError

__all__ = ["MIN_SEGMENTS", "CalibrationFit", "Estimate", "GainMatrix", "fit_records"]

#: the least number of segments a record must give at the chosen resolution
MIN_SEGMENTS = 4
_SETUP_BOUND = math.log(10.0)  # free values within a factor 10 of their start
_BOUND_TOL = 1e-3  # a log-parameter this close to its bound has hit it
_FD_STEP = 1e-4  # central-difference step of the log setup values
_STAGES = (16, 4, 1)  # bins averaged per group, coarse to fine
_SCAN = np.linspace(-0.6, 0.6, 13)  # coarse scan of each free value's log ratio
_CROSS_TALK_BOUND = 1e3  # cross-talk entries within 1000 times their row's diagonal start gain


@dataclass(frozen=True)
class Estimate:
    """A fitted value and its standard error (SI, scalars or arrays)."""

    value: float | np.ndarray
    stderr: float | np.ndarray

    def to_json(self) -> dict:
        """``{"value": ..., "stderr": ...}`` with plain numbers (None for an unknown error)."""
        def plain(v):
            a = np.asarray(v, float)
            if a.ndim:
                return [plain(x) for x in a]
            return float(a) if np.isfinite(a) else None
        return {"value": plain(self.value), "stderr": plain(self.stderr)}


@dataclass(frozen=True)
class GainMatrix:
    """The detector's gain matrix ``G`` [V/m] of a cross-talk fit: ``V_c = sum_a G_ca r_a``.

    Attributes
    ----------
    value, stderr : ndarray (p, 3)
        ``G`` and its standard errors [V/m]; rows the channels, columns the lab axes x, y, z.
    rows : tuple of str
        The channels of the rows.
    """

    value: np.ndarray
    stderr: np.ndarray
    rows: tuple

    def to_json(self) -> dict:
        """``{"value": [[...]], "stderr": [[...]], "rows": [...], "columns": ["x", "y", "z"]}``."""
        return {**Estimate(self.value, self.stderr).to_json(), "rows": list(self.rows),
                "columns": list(AXES)}


@dataclass(frozen=True, eq=False)
class CalibrationFit:
    """Result of :func:`fit_records` (the keys of ``fit.json``: :meth:`to_json`).

    Attributes
    ----------
    status : str
        ``"converged"``, or why not (no convergence, a bound hit, a band that fits badly).
    omega_rad_s : float
        Rotation rate of the records [rad/s].
    parameters : dict of str to Estimate
        Each free setup key (SI).
    detector_gain_V_per_m : dict of str to Estimate, or GainMatrix
        Per channel: gain [V/m]; with ``cross_talk`` the matrix ``G`` [V/m].
    imprecision_V2_per_hz : dict of str to Estimate
        Per channel: white floor [V^2/Hz, one-sided].
    derived : dict of str to Estimate
        ``damping_rate_per_s`` [1/s], ``omega_c_rad_s`` [rad/s],
        ``rotating_mode_frequencies_rad_s`` [rad/s] (3) at the estimate.
    correlations : dict
        ``names`` and ``matrix`` of the correlation of the log-parameters.
    degenerate : list of dict
        :func:`~saddlectl.calibration.quality.degenerate_combinations`.
    goodness_of_fit : list of dict
        Per record, channel and band: ``band_hz``, ``chi2``, ``dof``, ``p_value``, ``ok``.
    setup : dict
        The calibrated setup (a validated setup mapping, SI).
    periodograms : tuple of Periodogram
        The data fitted, restricted to the band.
    model_psd_V2_per_hz : tuple of dict
        Fitted spectra per record and channel [V^2/Hz] on the periodograms' bins.
    bootstrap : dict or None
        ``n`` and the bootstrap standard errors of the parameters, gains and floors.
    cross_talk : bool
        True when the gains are a full matrix.
    """

    status: str
    omega_rad_s: float
    parameters: dict
    detector_gain_V_per_m: dict
    imprecision_V2_per_hz: dict
    derived: dict
    correlations: dict
    degenerate: list
    goodness_of_fit: list
    setup: dict = field(repr=False)
    periodograms: tuple = field(repr=False)
    model_psd_V2_per_hz: tuple = field(repr=False)
    bootstrap: dict | None = None
    cross_talk: bool = False

    @property
    def converged(self) -> bool:
        """True when :attr:`status` is ``"converged"``."""
        return self.status == "converged"

    def to_json(self) -> dict:
        """The contents of ``fit.json`` (plain JSON values, SI)."""
        def block(d):
            return {k: v.to_json() for k, v in d.items()}
        return {"status": self.status, "omega_rad_s": self.omega_rad_s,
                "parameters": block(self.parameters),
                "detector_gain_V_per_m": self.detector_gain_V_per_m.to_json() if self.cross_talk
                else block(self.detector_gain_V_per_m),
                "imprecision_V2_per_hz": block(self.imprecision_V2_per_hz),
                "derived": block(self.derived), "correlations": self.correlations,
                "degenerate": self.degenerate, "goodness_of_fit": self.goodness_of_fit,
                "bootstrap": self.bootstrap,
                "data": [{"source": p.source, "n_segments": p.n_segments, "segment_s": p.segment_s,
                          "band_hz": [float(p.frequency_hz[0]), float(p.frequency_hz[-1])]}
                         for p in self.periodograms]}


# ------------------------------------------------------------------------------ checks
def check_fit_inputs(model, records: Sequence, *, omega_rad_s: float) -> None:
    """What :func:`fit_records` refuses before any computing: a drive at which the setup has no
    stable trap, a measured angle that turns at another rate, a record sampled too slowly or too
    short to resolve the peaks (``ConfigError``, one line). ``saddlectl validate`` calls it too."""
    omega = _check_omega(model, omega_rad_s, records)
    _segment_samples(model, omega, records, None)


def _check_omega(model, omega_rad_s: float, records) -> float:
    omega = float(omega_rad_s)
    if not (math.isfinite(omega) and omega > 0):
        raise ConfigError(f"--omega-hz: got {omega / (2 * math.pi):g} Hz, expected a rotation rate > 0 Hz")
    growth = model.max_real_eigenvalue(omega)
    if growth >= 0:
        raise ConfigError(f"--omega-hz: got {omega / (2 * math.pi):g} Hz, where the setup has no stable "
                          f"trap (growth {growth:.3g} /s); expected a rate above Omega_c")
    for record in records:
        if record.theta_rad is not None:
            rate = (np.unwrap(record.theta_rad)[-1] - np.unwrap(record.theta_rad)[0]) \
                / ((record.n_samples - 1) / record.sample_rate_hz)
            if abs(abs(rate) - omega) > 1e-3 * omega:
                raise ConfigError(f"{record.source}: theta_rad turns at {abs(rate) / (2 * math.pi):g} Hz, "
                                  f"expected the --omega-hz {omega / (2 * math.pi):g} Hz within 0.1 %")
    return omega


def _segment_samples(model, omega: float, records, resolution_hz) -> list[int]:
    peaks = lab_peak_frequencies_hz(model, omega)
    if resolution_hz is None:
        df = model.damping_rate_per_s / (2 * math.pi) / 4
        for record in records:
            for c in record.channels:
                gaps = np.diff(np.sort(peaks[c]))
                if gaps.size:
                    df = min(df, gaps.min() / 8)
    else:
        df = float(resolution_hz)
        if not (math.isfinite(df) and df > 0):
            raise ConfigError(f"resolution_hz: got {df!r}, expected a resolution > 0 Hz")
    out = []
    for record in records:
        top = max(peaks[c].max() for c in record.channels)
        if 1.5 * top > 0.5 * record.sample_rate_hz:
            raise ConfigError(f"{record.source}: sample rate {record.sample_rate_hz:g} Hz, expected at "
                              f"least {3 * top:g} Hz (3 times the highest peak, {top:g} Hz)")
        n = math.ceil(record.sample_rate_hz / df)
        if record.n_samples < MIN_SEGMENTS * n:
            need_s = MIN_SEGMENTS * n / record.sample_rate_hz
            raise ConfigError(f"{record.source}: record too short to resolve the peaks: "
                              f"{record.duration_s:.3g} s, expected at least {need_s:.3g} s "
                              f"({MIN_SEGMENTS} segments at the resolution {df:.3g} Hz that the "
                              "linewidth and the peak spacing need)")
        out.append(n)
    return out


# ------------------------------------------------------------------------------ the likelihood
class _Problem:
    """The Whittle likelihood of the records' cross-periodogram matrices in the parameters
    [log setup ratios, gains, log floors] (module docstring)."""

    def __init__(self, free: FreeKeys, omega: float, periodograms: list[Periodogram], *,
                 cross_talk: bool = False):
        self.free, self.omega, self.data, self.cross_talk = free, omega, periodograms, cross_talk
        self.channels = [c for c in AXES if any(c in p.channels for p in periodograms)]
        self.rows = [[self.channels.index(c) for c in p.channels] for p in periodograms]
        nc = len(self.channels)
        self.n_theta = len(free.keys)
        # gain entries (row, column) of G (channels x lab axes): the diagonal, or every entry but
        # the gauge entry (first channel, lab y) with the cross-talk matrix
        if cross_talk:
            self.entries = [(i, j) for i in range(nc) for j in range(3) if (i, j) != (0, 1)]
        else:
            self.entries = [(i, AXES.index(c)) for i, c in enumerate(self.channels)]
        self.n_gain = len(self.entries)
        self.n = self.n_theta + self.n_gain + nc
        self.gain_scale = np.ones(nc)  # [V/m] per row: cross-talk entries are q * scale
        self.gain_sign = np.ones(nc)  # diagonal gains: sign * exp(q) (y against x: _solve_with_sign)
        self._sx: dict[bytes, list] = {}

    def gain_names(self) -> list[str]:
        if self.cross_talk:
            return [f"detector_gain.{self.channels[i]}{AXES[j]}" for i, j in self.entries]
        return [f"detector_gain.{c}" for c in self.channels]

    def split(self, q):
        """(log setup ratios, G (channels, 3) [V/m], floors (channels,) [V^2/Hz])."""
        q = np.asarray(q, float)
        nt, ng = self.n_theta, self.n_gain
        g = np.zeros((len(self.channels), 3))
        for (i, j), v in zip(self.entries, q[nt:nt + ng], strict=True):
            g[i, j] = v * self.gain_scale[i] if self.cross_talk else self.gain_sign[i] * math.exp(v)
        return q[:nt], g, np.exp(q[nt + ng:])

    def gain_derivative(self, q, index: int) -> np.ndarray:
        """d G / d q of the gain parameter ``index`` (channels, 3) [V/m]."""
        i, j = self.entries[index]
        d = np.zeros((len(self.channels), 3))
        d[i, j] = self.gain_scale[i] if self.cross_talk else \
            self.gain_sign[i] * math.exp(q[self.n_theta + index])
        return d

    def position_csd(self, theta) -> list:
        """Windowed position cross-spectral matrices per record (n, 3, 3) [m^2/Hz] (memoised)."""
        tag = np.asarray(theta, float).tobytes()
        if tag not in self._sx:
            model = self.free.model(theta)
            self._sx[tag] = [windowed_position_csd_m2_per_hz(
                model, self.omega, p.frequency_hz, segment_samples=p.segment_samples,
                sample_rate_hz=p.sample_rate_hz) for p in self.data]
            if len(self._sx) > 256:
                self._sx.pop(next(iter(self._sx)))
        return self._sx[tag]

    def spectra(self, q) -> list:
        """Model cross-spectral matrices per record (n, p, p) [V^2/Hz]: ``G S_x G^T + diag(floor)``."""
        theta, gain, floor = self.split(q)
        out = []
        for rows, sx in zip(self.rows, self.position_csd(theta), strict=True):
            g = gain[rows]
            out.append(g @ sx @ g.T + np.diag(floor[rows]))
        return out

    def derivatives(self, q, *, setup: bool = True) -> list:
        """d S / d q per record: (n_params, n, p, p) [V^2/Hz] (zero in the setup values unless
        ``setup``)."""
        theta, gain, floor = self.split(q)
        nt, ng = self.n_theta, self.n_gain
        base = self.position_csd(theta)
        d_theta = []
        for i in range(nt if setup else 0):
            step = np.zeros(nt)
            step[i] = _FD_STEP
            up, down = self.position_csd(theta + step), self.position_csd(theta - step)
            d_theta.append([(u - d) / (2 * _FD_STEP) for u, d in zip(up, down, strict=True)])
        d_gain = [self.gain_derivative(q, k) for k in range(ng)]
        out = []
        for r, rows in enumerate(self.rows):
            g, sx = gain[rows], base[r]
            d = np.zeros((self.n, sx.shape[0], len(rows), len(rows)), complex)
            for j, dj in enumerate(d_theta):
                d[j] = g @ dj[r] @ g.T
            for k, dg in enumerate(d_gain):
                half = dg[rows] @ sx @ g.T
                d[nt + k] = half + half.conj().transpose(0, 2, 1)
            for i, row in enumerate(rows):
                d[nt + ng + row, :, i, i] = floor[row]
            out.append(d)
        return out

    def objective(self, q, group: int, data=None, setup: bool = True, information: bool = False):
        """(-log L, gradient[, information]) with bins averaged in groups of ``group`` (derivatives
        in the setup values only if ``setup``); ``data``: other periodograms on the same bins."""
        data = self.data if data is None else data
        value, grad, info = 0.0, np.zeros(self.n), np.zeros((self.n, self.n))
        for p, model, deriv in zip(data, self.spectra(q), self.derivatives(q, setup=setup),
                                   strict=True):
            k = p.n_segments * group
            obs, s_g = _grouped(p.csd_V2_per_hz, group), _grouped(model, group)
            d_g = _grouped(deriv, group, axis=1)
            inv = np.linalg.inv(s_g)
            sign, logdet = np.linalg.slogdet(s_g)
            if np.any(sign.real <= 0):
                raise SolverError("calibration: a model cross-spectral matrix is not positive definite")
            value += k * float(np.sum(logdet) + np.sum(inv * obs.transpose(0, 2, 1)).real)
            resid = inv - inv @ obs @ inv  # S^-1 (S - P) S^-1
            grad += k * (d_g.reshape(self.n, -1) @ resid.transpose(0, 2, 1).reshape(-1)).real
            if information:
                rel = (inv[None] @ d_g).reshape(self.n, -1)
                rel_t = (inv[None] @ d_g).transpose(0, 1, 3, 2).reshape(self.n, -1)
                info += k * (rel @ rel_t.T).real
        return (value, grad, info) if information else (value, grad)

    def information(self, q) -> np.ndarray:
        """Expected information of the parameters at ``q`` (every bin)."""
        return self.objective(q, 1, information=True)[2]


def _grouped(v: np.ndarray, group: int, axis: int = 0) -> np.ndarray:
    """Average the bin axis in groups of ``group`` bins (the tail that does not fill one dropped)."""
    if group == 1:
        return v
    v = np.moveaxis(v, axis, 0)
    n = v.shape[0] // group * group
    out = v[:n].reshape(-1, group, *v.shape[1:]).mean(axis=1)
    return np.moveaxis(out, 0, axis)


def _start(problem: _Problem) -> tuple[np.ndarray, list]:
    """Start vector (setup at its values; floors and diagonal gains from the data) and the bounds."""
    sx = problem.position_csd(np.zeros(problem.n_theta))
    gains, floors = [], []
    for c in problem.channels:
        a = AXES.index(c)
        obs = np.concatenate([p.psd_V2_per_hz[c] for p in problem.data if c in p.channels])
        mod = np.concatenate([s[:, a, a].real for s, p in zip(sx, problem.data, strict=True)
                              if c in p.channels])
        floor = max(float(np.percentile(obs, 10)), 1e-300)
        excess = max(float(np.sum(obs - floor)), 1e-3 * float(np.sum(obs)))
        gains.append(math.sqrt(excess / float(np.sum(mod))))
        floors.append(floor)
    if problem.cross_talk:
        problem.gain_scale = np.array(gains)
        q_gain = [1.0 if problem.channels[i] == AXES[j] else 0.0 for i, j in problem.entries]
        gain_bounds = [(-_CROSS_TALK_BOUND, _CROSS_TALK_BOUND)] * problem.n_gain
    else:
        q_gain = np.log(gains)
        gain_bounds = [(v - 7.0, v + 7.0) for v in q_gain]
    q0 = np.concatenate([np.zeros(problem.n_theta), q_gain, np.log(floors)])
    bounds = ([(-_SETUP_BOUND, _SETUP_BOUND)] * problem.n_theta + gain_bounds
              + [(v - 25.0, v + 5.0) for v in np.log(floors)])
    return q0, bounds


def _y_flipped(problem: _Problem, q) -> np.ndarray | None:
    """``q`` with the y channel's sign reversed (its gain, or its row of G), or None without x and y."""
    if not {"x", "y"} <= set(problem.channels):
        return None
    row = problem.channels.index("y")
    q = np.array(q, float)
    if problem.cross_talk:
        for k, (i, _) in enumerate(problem.entries):
            if i == row:
                q[problem.n_theta + k] *= -1.0
    else:
        problem.gain_sign[row] *= -1.0
    return q


def _solve_with_sign(problem: _Problem, q0, bounds) -> _Solution:
    """:func:`_solve`, then the sign of y against x: the x-y cross-spectrum's sign is the sense of
    rotation, so a y channel of inverted polarity fits worse; with the peaks in place the fit is
    compared with its y-flipped twin and, if that is better, refitted from it (the common sign of
    x and y and the sign of z are not determined and taken positive)."""
    res = _solve(problem, q0, bounds, scan=True)
    flipped = _y_flipped(problem, res.x)
    if flipped is None:
        return res
    try:
        better = problem.objective(flipped, 1)[0] < res.fun
    except SolverError:
        better = False
    if not better:
        _y_flipped(problem, res.x)  # back (diagonal gains: the sign is the problem's)
        return res
    return _scoring(problem, flipped, bounds, 1)


def _scan(problem: _Problem, q, bounds) -> np.ndarray:
    """Coordinate scan of each free value on the coarsest grouping (nuisance parameters refitted)."""
    q = np.array(q, float)
    for i in range(problem.n_theta):
        best = None
        for step in _SCAN:
            trial = q.copy()
            trial[i] = np.clip(q[i] + step, *bounds[i])
            try:
                res = _scoring(problem, trial, bounds, _STAGES[0], fixed_theta=True)
            except (ConfigError, SolverError):  # no trap at this point of the scan
                continue
            if best is None or res.fun < best.fun:
                best = res
        q = best.x
    return q


@dataclass(frozen=True)
class _Solution:
    x: np.ndarray
    fun: float
    success: bool
    message: str


def _scoring(problem: _Problem, q, bounds, group: int, *, data=None, fixed_theta: bool = False,
             max_iter: int = 40) -> _Solution:
    """Fisher scoring with Levenberg damping within the bounds (the setup values held if
    ``fixed_theta``): a few model evaluations per step."""
    lo, hi = (np.array(b, float) for b in zip(*bounds, strict=True))
    q = np.clip(np.asarray(q, float), lo, hi)
    act = np.arange(problem.n_theta if fixed_theta else 0, q.size)
    setup = not fixed_theta
    f, g, info = problem.objective(q, group, data, setup, information=True)
    damping = 1e-3
    for _ in range(max_iter):
        sub = info[np.ix_(act, act)]
        scale = np.sqrt(np.maximum(np.diag(sub), 1e-300))
        norm = sub / np.outer(scale, scale)
        step = np.zeros(q.size)
        step[act] = -np.linalg.solve(norm + damping * np.eye(act.size), g[act] / scale) / scale
        trial = np.clip(q + step, lo, hi)
        try:
            f_new, g_new, info_new = problem.objective(trial, group, data, setup, information=True)
        except (ConfigError, SolverError):  # no trap at the trial values: a step too far
            f_new = np.inf
        if f_new <= f:
            decrease = f - f_new
            q, f, g, info = trial, f_new, g_new, info_new
            damping = max(damping / 10, 1e-9)
            if decrease < 1e-7 * max(1.0, abs(f) * 1e-6):
                return _Solution(q, f, True, "converged")
        else:
            damping *= 10
            if damping > 1e8:
                moved = np.max(np.abs(trial - q))
                ok = moved < 1e-8
                return _Solution(q, f, ok, "converged" if ok else "no step decreases -log L")
    return _Solution(q, f, False, f"no convergence in {max_iter} scoring steps")


def _solve(problem: _Problem, q0, bounds, *, scan: bool, data=None):
    q = _scoring(problem, q0, bounds, _STAGES[0], fixed_theta=True, data=data).x
    if scan:
        q = _scan(problem, q, bounds)
    res = None
    for group in _STAGES:
        res = _scoring(problem, q, bounds, group, data=data)
        q = res.x
    return res


# ------------------------------------------------------------------------------ results
def _derived(free: FreeKeys, omega: float, theta) -> np.ndarray:
    model = free.model(theta)
    try:
        omega_c = model.omega_c_closed_form()
    except (ConfigError, ValueError, NotImplementedError):
        omega_c = model.omega_c_numerical()
    return np.concatenate([[model.damping_rate_per_s, omega_c],
                           rotating_mode_frequencies_rad_s(model, omega)])


def _derived_estimates(free: FreeKeys, omega: float, theta, cov_theta) -> dict:
    value = _derived(free, omega, theta)
    jac = np.zeros((value.size, theta.size))
    for i in range(theta.size):
        step = np.zeros(theta.size)
        step[i] = 1e-3
        jac[:, i] = (_derived(free, omega, theta + step) - _derived(free, omega, theta - step)) / 2e-3
    err = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", jac, cov_theta, jac), 0.0))
    return {"damping_rate_per_s": Estimate(float(value[0]), float(err[0])),
            "omega_c_rad_s": Estimate(float(value[1]), float(err[1])),
            "rotating_mode_frequencies_rad_s": Estimate(value[2:], err[2:])}


def _goodness(problem: _Problem, q, model) -> list:
    spectra = problem.spectra(q)
    peaks = lab_peak_frequencies_hz(model, problem.omega)
    half = 3.0 * model.damping_rate_per_s / (2 * math.pi)
    tests = []
    for p, s in zip(problem.data, spectra, strict=True):
        f = p.frequency_hz
        present = np.concatenate([peaks[c] for c in p.channels])
        for lo, hi in peak_bands(present, max(half, 8.0 / p.segment_s), f[0], f[-1]):
            keep = (f >= lo) & (f <= hi)
            if np.count_nonzero(keep) < 4:
                continue
            chi2, dof, pv = band_goodness(p.csd_V2_per_hz[keep], s[keep], p.n_segments)
            tests.append({"record": p.source, "channel": "".join(p.channels),
                          "band_hz": [float(lo), float(hi)], "chi2": chi2, "dof": dof,
                          "p_value": pv})
    for t in tests:
        t["ok"] = bool(t["p_value"] >= GOF_ALPHA / max(len(tests), 1))
    return tests


def _status(res, q, bounds, names, goodness) -> str:
    problems = []
    if not res.success:
        problems.append(f"not converged ({res.message})")
    hit = [names[i] for i, (lo, hi) in enumerate(bounds)
           if lo != hi and (q[i] - lo < _BOUND_TOL or hi - q[i] < _BOUND_TOL)]
    if hit:
        problems.append(f"hit a bound: {', '.join(hit)}")
    bad = [f"{t['channel']} {t['band_hz'][0] / 1e3:.1f}-{t['band_hz'][1] / 1e3:.1f} kHz "
           f"(p = {t['p_value']:.2g})" for t in goodness if not t["ok"]]
    if bad:
        problems.append("fits badly in " + "; ".join(bad))
    return "converged" if not problems else "; ".join(problems)


def fit_records(model, records: Sequence, *, omega_rad_s: float,
                free: Sequence[str] = DEFAULT_FREE_KEYS, n_bootstrap: int = 0, seed: int = 0,
                resolution_hz: float | None = None, cross_talk: bool = False) -> CalibrationFit:
    """Fit the setup's free values, the detector gains and the imprecision floors to measured records.

    Parameters
    ----------
    model : TrapModel
        The setup at the start values (a rigidly rotating focus; paraxial or vectorial).
    records : sequence of DetectorRecord
        Measured records (:func:`saddlectl.io.detector_data.read_detector_record`), fitted jointly.
    omega_rad_s : float
        Rotation rate Omega of the drive [rad/s].
    free : sequence of str
        Numeric setup keys to fit (SI), default ``laser.power, gas.pressure``.
    n_bootstrap : int
        Parametric bootstrap refits (0: none).
    seed : int
        Seed of the bootstrap.
    resolution_hz : float, optional
        Periodogram resolution [Hz] (default from the linewidth and the peak spacing, module
        docstring).
    cross_talk : bool
        Fit a full gain matrix ``G`` [V/m] (channels x lab axes, ``V = G r``) instead of one gain
        per channel; its gauge and signs are fixed by convention (module docstring).

    Returns
    -------
    CalibrationFit
        Its ``status`` says whether the fit converged, hit a bound or fits badly (also warned with
        :class:`~saddlectl.errors.ConfigWarning`).

    Raises
    ------
    ConfigError
        Bad input, checked before anything is fitted: no record, an Omega without a stable trap, a
        free key that is not numeric, a record too short for the peaks or sampled too slowly.
    """
    records = list(records)
    if not records:
        raise ConfigError("--data: got no record, expected at least one detector file")
    if int(n_bootstrap) != n_bootstrap or n_bootstrap < 0:
        raise ConfigError(f"n_bootstrap: got {n_bootstrap!r}, expected an integer >= 0")
    if not isinstance(cross_talk, bool):
        raise ConfigError(f"cross_talk: got {cross_talk!r}, expected true or false")
    omega = _check_omega(model, omega_rad_s, records)
    free_keys = FreeKeys(model, free)
    segments = _segment_samples(model, omega, records, resolution_hz)
    peaks = lab_peak_frequencies_hz(model, omega)
    data = []
    for record, n in zip(records, segments, strict=True):
        full = averaged_periodogram(record, segment_samples=n)
        f = full.frequency_hz
        present = np.concatenate([peaks[c] for c in record.channels])
        keep = (f >= max(0.5 * present.min(), 2.0 / full.segment_s)) \
            & (f <= min(1.5 * present.max(), 0.45 * record.sample_rate_hz))
        data.append(full.restricted(keep))
    problem = _Problem(free_keys, omega, data, cross_talk=cross_talk)
    names = (list(free_keys.keys) + problem.gain_names()
             + [f"imprecision.{c}" for c in problem.channels])
    q0, bounds = _start(problem)
    res = _solve_with_sign(problem, q0, bounds)
    q = _fixed_signs(problem, res.x)
    info = problem.information(q)
    lam, vec = np.linalg.eigh(0.5 * (info + info.T))
    cov = (vec / np.where(lam > 0, lam, np.nan)) @ vec.T if np.all(lam > 0) else \
        np.full_like(info, np.nan)
    sig = np.sqrt(np.abs(np.diag(cov)))
    theta, gain, floor = problem.split(q)
    nt, ng = problem.n_theta, problem.n_gain
    values = np.concatenate([free_keys.values(theta), _gain_values(problem, gain), floor])
    # log-parameters: stderr = |value| sigma; the cross-talk entries are linear in q
    rel = np.ones(values.size, bool)
    rel[nt:nt + ng] = not cross_talk
    err = np.where(rel, np.abs(values) * sig, sig * _gain_row_scale(problem))
    est = [Estimate(float(v), float(e)) for v, e in zip(values, err, strict=True)]
    fitted_model = free_keys.model(theta)
    goodness = _goodness(problem, q, fitted_model)
    status = _status(res, q, bounds, names, goodness)
    corr = cov / np.outer(sig, sig)
    bootstrap = None
    if n_bootstrap:
        bootstrap = _bootstrap(problem, q, bounds, names, values, int(n_bootstrap), seed)
    if status != "converged":
        warnings.warn(f"calibration: {status}", ConfigWarning, stacklevel=2)
    return CalibrationFit(
        status=status, omega_rad_s=omega,
        parameters=dict(zip(free_keys.keys, est[:nt], strict=True)),
        detector_gain_V_per_m=_gain_estimates(problem, gain, err[nt:nt + ng]),
        imprecision_V2_per_hz=dict(zip(problem.channels, est[nt + ng:], strict=True)),
        derived=_derived_estimates(free_keys, omega, theta, cov[:nt, :nt]),
        correlations={"names": names, "matrix": np.where(np.isfinite(corr), corr, np.nan).tolist()},
        degenerate=degenerate_combinations(info, names), goodness_of_fit=goodness,
        setup=free_keys.setup_data(theta), periodograms=tuple(data),
        model_psd_V2_per_hz=tuple({c: m[:, i, i].real for i, c in enumerate(p.channels)}
                                  for p, m in zip(data, problem.spectra(q), strict=True)),
        bootstrap=bootstrap, cross_talk=cross_talk)


def _gain_values(problem: _Problem, gain: np.ndarray) -> np.ndarray:
    """The fitted gain parameters as values [V/m] (the entries of G they stand for)."""
    return np.array([gain[i, j] for i, j in problem.entries])


def _gain_row_scale(problem: _Problem) -> np.ndarray:
    """[V/m] per unit of each parameter where it is linear (the cross-talk entries), 1 elsewhere."""
    out = np.ones(problem.n)
    if problem.cross_talk:
        for k, (i, _) in enumerate(problem.entries):
            out[problem.n_theta + k] = problem.gain_scale[i]
    return out


def _gain_estimates(problem: _Problem, gain: np.ndarray, err: np.ndarray):
    """Per channel (diagonal gains), or the matrix G with its errors (cross-talk; the gauge entry
    is 0 by convention, with error 0)."""
    if not problem.cross_talk:
        return {c: Estimate(float(gain[i, AXES.index(c)]), float(err[i]))
                for i, c in enumerate(problem.channels)}
    stderr = np.zeros_like(gain)
    for (i, j), e in zip(problem.entries, err, strict=True):
        stderr[i, j] = e
    return GainMatrix(value=gain, stderr=stderr, rows=tuple(problem.channels))


def _fixed_signs(problem: _Problem, q) -> np.ndarray:
    """The cross-talk convention: the first channel's x entry and the z column's largest entry
    positive (the spectra do not change when the lab x, y columns or the z column of G change sign)."""
    q = np.array(q, float)
    if not problem.cross_talk:
        return q
    _, gain, _ = problem.split(q)
    flip = np.ones(3)
    if gain[0, 0] < 0:
        flip[:2] = -1.0
    if gain[np.argmax(np.abs(gain[:, 2])), 2] < 0:
        flip[2] = -1.0
    for k, (_, j) in enumerate(problem.entries):
        q[problem.n_theta + k] *= flip[j]
    return q


def _bootstrap(problem: _Problem, q, bounds, names, values, n: int, seed: int) -> dict:
    """Parametric bootstrap: cross-periodograms redrawn from the fitted spectra (complex Wishart
    with K degrees of freedom), refitted from the estimate."""
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    spectra = problem.spectra(q)
    draws = []
    for _ in range(n):
        fake = []
        for p, s in zip(problem.data, spectra, strict=True):
            chol = np.linalg.cholesky(s)
            z = (rng.normal(size=(s.shape[0], p.n_segments, s.shape[1]))
                 + 1j * rng.normal(size=(s.shape[0], p.n_segments, s.shape[1]))) / math.sqrt(2)
            x = np.einsum("nij,nkj->nki", chol, z)
            fake.append(p.with_csd(np.einsum("nki,nkj->nij", x, x.conj()) / p.n_segments))
        res = _scoring(problem, q, bounds, 1, data=fake)
        theta, gain, floor = problem.split(_fixed_signs(problem, res.x))
        draws.append(np.concatenate([problem.free.values(theta), _gain_values(problem, gain), floor]))
    spread = np.std(np.array(draws), axis=0, ddof=1) if n > 1 else np.full(len(names), np.nan)
    return {"n": n, "stderr": {k: float(s) for k, s in zip(names, spread, strict=True)},
            "mean": {k: float(m) for k, m in zip(names, np.mean(draws, axis=0), strict=True)}}
