"""Controller designs inside results datasets, and gain export (JSON, NPZ, MAT, C header, fixed point).

Three kinds of design share one representation, :class:`GainDesign` (state dimension ``n``, ``m``
inputs, ``p`` outputs, ``N`` samples or grid points of a periodic design):

``"continuous-lti"``
    ``K`` (m, n), ``L`` (n, p) and the model ``A`` (n, n), ``B`` (n, m), ``C`` (p, n):
    ``dx_hat/dt = A x_hat + B u + L (y - C x_hat)``, ``u = -K x_hat``
    (:class:`saddlectl.control.lqg.LqgDesign`).
``"continuous-periodic"``
    ``K(t)`` (N, m, n) and ``L(t)`` (N, n, p) on the time grid ``t_grid`` (N,) [s] covering one
    period ``period_s``; the model ``A``, ``B``, ``C`` optional, constant or on the same grid.
``"discrete-periodic"``
    ``K_k`` (N, m, n), ``L_k`` (N, n, p), ``A_d`` (N, n, n), ``B_d`` (N, n, m), ``C_d`` (N, p, n)
    at ``sample_rate_hz`` (each also accepted without the leading axis when constant), sample
    ``k`` at ``t_k = t_grid[k]`` (default ``k / sample_rate_hz``), period ``N / sample_rate_hz``.
    ``estimator_form`` says which recursion the gains belong to:

    * ``"predictor"`` (default): ``u_k = -K_k x_k``,
      ``x_{k+1} = A_d,k x_k + B_d,k u_k + L_k (y_k - C_d,k x_k)`` (``x`` the estimate);
    * ``"current"``: ``x_k|k = x_k + L_k (y_k - C_d,k x_k)``, ``u_k = -K_k x_k|k``,
      ``x_{k+1} = A_d,k x_k|k + B_d,k u_k``.

Frame and units: SI, the rotating frame co-rotating with the saddle, state
``x' = [x', y', z', vx', vy', vz']`` [m, m, m, m/s, m/s, m/s] relative to the equilibrium
``(0, 0, z_eq)``, ``x_lab = T(theta) x' + x_eq``, ``T = [[R, 0], [dR/dt, R]]``,
``theta = theta0 + Omega t``; inputs ``u'`` are forces along the rotating axes [N], outputs
``y' = R(theta)^T (y_lab - r_eq)`` [m] (other labels, units and ``input_frame``/``output_frame``
``"lab"`` can be declared by the design).

Storage in a results dataset (:func:`design_to_dataset`, :func:`design_from_dataset`): variables
``design_<name>`` (``design_K``, ``design_A_d``, ...) on the dimensions ``design_state``,
``design_input``, ``design_output`` (``design_*_col`` for the second axis of a square matrix) and
``design_time`` (the grid/sample times [s], with the sample index ``design_sample``), every
variable with ``units`` (the entry units, derived from the row and column units stored as the
coordinates ``design_state_unit``, ``design_input_unit``, ``design_output_unit``); attributes
``design_kind``, ``design_frame``, ``design_theta_reference``, ``design_omega_rad_s``,
``design_theta0_rad``, ``design_period_s``, ``design_sample_rate_hz``, ... The prefix keeps a
design clear of a study's own variables and of the provenance attribute ``kind``.

Fixed point (:func:`quantise_design`): signals are first scaled by powers of two chosen by a
log-domain balancing of ``K`` and ``L``, ``x~ = 2^-e_x x``, ``u~ = 2^-e_u u``,
``y~ = 2^-e_y y`` (integer exponent vectors), so a matrix ``M`` from signal ``c`` to signal ``r``
becomes the dimensionless ``M~ = diag(2^-e_r) M diag(2^e_c)`` (exact in binary floating point).
Each matrix then gets one exponent ``s_M`` (the same for all samples) with
``max |M~| 2^-s_M`` in ``(1/2, 1]``, and is stored as integers in Qm.n::

    q = round(M~ 2^(n - s_M)),      M[i, j] = q[i, j] * 2^(s_M - n) * 2^(e_r[i] - e_c[j]),

so the quantisation error of an entry is at most ``2^(s_M - n - 1) 2^(e_r[i] - e_c[j])`` and the
``m`` integer bits are headroom for the firmware's arithmetic. A common power of two on all
signals leaves every scaled matrix unchanged; the firmware picks it for its signal ranges.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import xarray as xr
from scipy import linalg

from saddlectl.errors import ConfigError, SaddlectlError, SolverError
from saddlectl.io.jsonable import to_jsonable

__all__ = [
    "FORMATS",
    "KINDS",
    "FixedPointGains",
    "GainDesign",
    "QFormat",
    "as_gain_design",
    "closed_loop_check",
    "design_from_dataset",
    "design_to_dataset",
    "export_gains",
    "has_design",
    "lti_compensator",
    "parse_q_format",
    "quantise_design",
    "read_gains",
]

FORMAT_VERSION = 1
KINDS = ("continuous-lti", "continuous-periodic", "discrete-periodic")
ESTIMATOR_FORMS = ("predictor", "current")
FRAMES = ("rotating", "lab")
#: export format -> file name written into the results folder
FORMATS = {"json": "gains.json", "npz": "gains.npz", "mat": "gains.mat", "c-header": "gains.h"}
FIXED_POINT_REPORT = "gains_fixed_point.json"
PREFIX = "design_"

THETA_DEFINITION = ("theta is the saddle angle: the l = +-2 modes carry exp(-i l theta), which turns the "
                    "intensity pattern by +theta about z (x' = x cos theta + y sin theta); theta = 0 is "
                    "the pattern of the setup file; theta(t) = theta0 + Omega t")

# matrix name -> (row signal, row power, column signal, column power, extra unit, description)
# entry unit = row_unit^row_power * column_unit^column_power * extra; "@t" is 1/s for continuous kinds
_MATRICES: dict[str, tuple[str, int, str, int, str, str]] = {
    "K": ("input", 1, "state", -1, "", "state-feedback gain, u = -K x_hat"),
    "L": ("state", 1, "output", -1, "@t", "estimator gain (Kalman), innovation y - C x_hat to the state"),
    "A": ("state", 1, "state", -1, "1/s", "state matrix of the model, dx/dt = A x + B u"),
    "B": ("state", 1, "input", -1, "1/s", "input matrix of the model"),
    "C": ("output", 1, "state", -1, "", "measurement matrix, y = C x"),
    "A_d": ("state", 1, "state", -1, "", "discrete state matrix, x_{k+1} = A_d x_k + B_d u_k"),
    "B_d": ("state", 1, "input", -1, "", "discrete input matrix"),
    "C_d": ("output", 1, "state", -1, "", "discrete measurement matrix, y_k = C_d x_k"),
    "W": ("state", 1, "state", 1, "@t", "process-noise intensity (continuous) or covariance (discrete)"),
    "V": ("output", 1, "output", 1, "@T", "measurement-noise two-sided PSD (continuous) or covariance"),
    "Q": ("state", -1, "state", -1, "@cost", "state weight of the cost x'Qx + u'Ru"),
    "R": ("input", -1, "input", -1, "@cost", "input weight of the cost x'Qx + u'Ru"),
    "X": ("state", -1, "state", -1, "@costT", "control Riccati solution (cost-to-go x'Xx)"),
    "P": ("state", 1, "state", 1, "", "filter Riccati solution (estimation-error covariance)"),
}
_ARRAY_ORDER = ("K", "L", "A", "B", "C", "A_d", "B_d", "C_d", "W", "V", "Q", "R", "X", "P")
_COMPENSATOR = {"A": ("state", "state"), "B": ("state", "output"), "C": ("input", "state"),
                "D": ("input", "output")}
_DEFAULT_LABELS = {
    "rotating": {
        "state": (("x'", "y'", "z'", "vx'", "vy'", "vz'"), ("m", "m", "m", "m/s", "m/s", "m/s")),
        "input": (("u_x'", "u_y'", "u_z'"), ("N", "N", "N")),
        "output": (("y_x'", "y_y'", "y_z'"), ("m", "m", "m")),
    },
    "lab": {
        "state": (("x", "y", "z", "vx", "vy", "vz"), ("m", "m", "m", "m/s", "m/s", "m/s")),
        "input": (("u_x", "u_y", "u_z"), ("N", "N", "N")),
        "output": (("y_x", "y_y", "y_z"), ("m", "m", "m")),
    },
}
_FIELDS = ("kind", "omega_rad_s", "K", "L", "A", "B", "C", "A_d", "B_d", "C_d", "sample_rate_hz",
           "t_grid", "period_s", "theta0_rad", "estimator_form", "W", "V", "Q", "R", "X", "P",
           "equilibrium_m", "state_frame", "input_frame", "output_frame", "state_labels", "state_units",
           "input_labels", "input_units", "output_labels", "output_units", "cost_unit", "description")


# --------------------------------------------------------------------------------------------
# the design object
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class GainDesign:
    """A controller + estimator design in a storable, exportable form (all SI).

    Parameters
    ----------
    kind : {"continuous-lti", "continuous-periodic", "discrete-periodic"}
    omega_rad_s : float
        Rotation rate Omega [rad/s] of the frame the design lives in.
    K : ndarray, shape (m, n) or (N, m, n)
        State-feedback gain(s), ``u = -K x_hat`` [input unit per state unit].
    L : ndarray, shape (n, p) or (N, n, p)
        Estimator gain(s) [state unit per output unit, per second for continuous kinds].
    A, B, C : ndarray, optional
        Continuous model (each constant or on the grid: leading axis N) [1/s, state unit per input
        unit per s, output unit per state unit]; required for ``"continuous-lti"``.
    A_d, B_d, C_d : ndarray, optional
        Discrete model per sample (``"discrete-periodic"``, required).
    sample_rate_hz : float, optional
        Sample rate [Hz] of a discrete design.
    t_grid : ndarray, shape (N,), optional
        Grid (continuous periodic, required) or sample times (discrete, default ``k / f_s``) [s].
    period_s : float, optional
        Period [s]; continuous periodic: default ``N dt`` for a uniform grid; discrete: ``N / f_s``.
    theta0_rad : float
        Saddle angle at t = 0 [rad] (theta = theta0 + Omega t).
    estimator_form : {"predictor", "current"}
        Recursion of a discrete design (see the module docstring).
    W, V, Q, R, X, P : ndarray, optional
        Noise intensities, weights and Riccati solutions (kept for reference; not needed to run the
        controller).
    equilibrium_m : tuple of 3 floats, optional
        Lab position [m] the state is measured from, (0, 0, z_eq).
    state_frame : {"rotating", "lab"}
        Axes of the state: rotating (x' with x_lab = T(theta) x', default) or lab (x_lab - x_eq,
        the sampled lab-frame designs of :mod:`saddlectl.control.sampled`).
    input_frame, output_frame : {"rotating", "lab"}
        Axes of u and y (default: those of the state; rotating means u' = R^T u_lab,
        y' = R^T (y_lab - r_eq)).
    state_labels, state_units, input_labels, input_units, output_labels, output_units : tuple of str
        Names and SI units of the signals (default x', ..., vz' [m, m/s]; u' [N]; y' [m], without
        the primes in the lab frame).
    cost_unit : str
        Unit of the cost rate x'Qx + u'Ru of a continuous design (default J), of one term of the
        cost sum of a discrete design (e.g. J s for the weights Q_k h of a sampled design).
    description : str
    """

    kind: str
    omega_rad_s: float
    K: np.ndarray
    L: np.ndarray
    A: np.ndarray | None = None
    B: np.ndarray | None = None
    C: np.ndarray | None = None
    A_d: np.ndarray | None = None
    B_d: np.ndarray | None = None
    C_d: np.ndarray | None = None
    sample_rate_hz: float | None = None
    t_grid: np.ndarray | None = None
    period_s: float | None = None
    theta0_rad: float = 0.0
    estimator_form: str = "predictor"
    W: np.ndarray | None = None
    V: np.ndarray | None = None
    Q: np.ndarray | None = None
    R: np.ndarray | None = None
    X: np.ndarray | None = None
    P: np.ndarray | None = None
    equilibrium_m: tuple | None = None
    state_frame: str = "rotating"
    input_frame: str | None = None
    output_frame: str | None = None
    state_labels: tuple | None = None
    state_units: tuple | None = None
    input_labels: tuple | None = None
    input_units: tuple | None = None
    output_labels: tuple | None = None
    output_units: tuple | None = None
    cost_unit: str = "J"
    description: str = ""

    def __post_init__(self):
        _validate(self)

    # sizes ------------------------------------------------------------------------------------
    @property
    def n_state(self) -> int:
        """State dimension n."""
        return self.K.shape[-1]

    @property
    def n_input(self) -> int:
        """Number of inputs m."""
        return self.K.shape[-2]

    @property
    def n_output(self) -> int:
        """Number of outputs p."""
        return self.L.shape[-1]

    @property
    def n_samples(self) -> int:
        """N: grid points (continuous periodic), samples per period (discrete), 1 (LTI)."""
        if self.kind == "continuous-lti":
            return 1
        return int(self.t_grid.size)

    @property
    def is_discrete(self) -> bool:
        return self.kind == "discrete-periodic"

    def arrays(self) -> dict[str, np.ndarray]:
        """The matrices present, in export order (``K``, ``L``, model, then the extras)."""
        return {name: getattr(self, name) for name in _ARRAY_ORDER if getattr(self, name) is not None}

    def signal(self, which: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
        """(labels, units) of ``"state"``, ``"input"`` or ``"output"``."""
        return getattr(self, f"{which}_labels"), getattr(self, f"{which}_units")

    def stacked(self, name: str) -> np.ndarray:
        """Matrix ``name`` with the sample axis, broadcast to (N, rows, cols)."""
        value = getattr(self, name)
        if value is None:
            raise ConfigError(f"design: {name} is not part of this {self.kind} design")
        if value.ndim == 2:
            value = np.broadcast_to(value, (self.n_samples, *value.shape))
        return value

    def units_of(self, name: str) -> str:
        """Human-readable unit description of matrix ``name`` (entry units by row/column group)."""
        return _matrix_units(self, name)

    def replace(self, **changes) -> GainDesign:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict of the fields (arrays not copied), accepted by :func:`as_gain_design`."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def to_lqg_design(self):
        """The :class:`saddlectl.control.lqg.LqgDesign` of a continuous LTI design with all of
        A, B, C, W, V, Q, R, X, P."""
        from saddlectl.control.lqg import LqgDesign

        need = ("A", "B", "C", "W", "V", "Q", "R", "X", "P")
        missing = [name for name in need if getattr(self, name) is None]
        if self.kind != "continuous-lti" or missing:
            raise ConfigError(f"design: an LqgDesign needs a continuous-lti design with {', '.join(need)}"
                              f" (kind {self.kind}, missing {', '.join(missing) or 'nothing'})")
        return LqgDesign(self.omega_rad_s, *(getattr(self, k) for k in ("A", "B", "C", "W", "V", "Q",
                                                                        "R", "K", "L", "X", "P")))

    # conventions ------------------------------------------------------------------------------
    def frame_convention(self) -> str:
        """One-paragraph statement of the frame, the theta reference and the signal axes."""
        eq = ("(0, 0, z_eq)" if self.equilibrium_m is None else
              "(" + ", ".join(f"{v:.9g}" for v in self.equilibrium_m) + ") m")
        theta = (f"theta = theta0 + Omega t, theta0 = {self.theta0_rad!r} rad, "
                 f"Omega = {self.omega_rad_s!r} rad/s")
        state = f"[{', '.join(self.state_labels)}]"
        if self.state_frame == "rotating":
            text = (f"rotating frame co-rotating with the saddle; x_lab = T(theta) x' + x_eq, "
                    f"T(theta) = [[R(theta), 0], [dR/dt, R(theta)]], R(theta) the rotation by theta about z; "
                    f"{theta}; state {state} relative to the equilibrium x_eq = {eq} at rest; ")
        else:
            text = (f"lab frame; state {state} = x_lab - x_eq relative to the equilibrium x_eq = {eq} at "
                    f"rest; the gains are periodic in the saddle angle, {theta}; ")
        text += ("inputs u' along the rotating axes (lab force u_lab = R(theta) u'); "
                 if self.input_frame == "rotating" else "inputs along the lab axes; ")
        text += ("outputs y' = R(theta)^T (y_lab - r_eq) along the rotating axes"
                 if self.output_frame == "rotating" else "outputs along the lab axes, y_lab - r_eq")
        return text

    def control_law(self) -> str:
        """The equations the gains belong to."""
        if self.kind == "continuous-lti":
            return "u = -K x_hat; dx_hat/dt = A x_hat + B u + L (y - C x_hat)"
        if self.kind == "continuous-periodic":
            return ("u(t) = -K(t) x_hat(t); dx_hat/dt = A(t) x_hat + B(t) u + L(t) (y - C(t) x_hat); "
                    "K(t), L(t) tabulated at t_grid over one period (t mod period_s)")
        if self.estimator_form == "predictor":
            return ("u_k = -K_k x_k; x_{k+1} = A_d,k x_k + B_d,k u_k + L_k (y_k - C_d,k x_k) "
                    "(predictor form), k taken mod N, t_k = t_grid[k] + j period_s")
        return ("x_k|k = x_k + L_k (y_k - C_d,k x_k); u_k = -K_k x_k|k; x_{k+1} = A_d,k x_k|k + B_d,k u_k "
                "(current-estimator form), k taken mod N, t_k = t_grid[k] + j period_s")


def _validate(g: GainDesign) -> None:
    put = lambda name, value: object.__setattr__(g, name, value)  # noqa: E731 (frozen dataclass)
    if g.kind not in KINDS:
        raise ConfigError(f"design.kind: got {g.kind!r}, expected one of {', '.join(KINDS)}")
    put("omega_rad_s", _finite_float(g.omega_rad_s, "omega_rad_s"))
    put("theta0_rad", _finite_float(g.theta0_rad, "theta0_rad"))
    for name in _ARRAY_ORDER:
        value = getattr(g, name)
        if value is not None:
            put(name, _real_array(value, name))
    if g.K is None or g.L is None:
        raise ConfigError("design: K and L are required")
    if g.K.ndim not in (2, 3) or g.L.ndim not in (2, 3):
        raise ConfigError(f"design: K and L must be (m, n)/(n, p) or stacked (N, ...), got shapes "
                          f"{g.K.shape} and {g.L.shape}")
    n, m, p = g.K.shape[-1], g.K.shape[-2], g.L.shape[-1]
    if g.L.shape[-2] != n:
        raise ConfigError(f"design.L: shape {g.L.shape} does not match K {g.K.shape}: expected "
                          f"(..., {n}, p) for n = {n} states")
    if g.state_frame not in FRAMES:
        raise ConfigError(f"design.state_frame: got {g.state_frame!r}, expected 'rotating' or 'lab'")
    for attr in ("input_frame", "output_frame"):
        if getattr(g, attr) is None:
            put(attr, g.state_frame)
        if getattr(g, attr) not in FRAMES:
            raise ConfigError(f"design.{attr}: got {getattr(g, attr)!r}, expected 'rotating' or 'lab'")
    for which, size in (("state", n), ("input", m), ("output", p)):
        labels, units = _DEFAULT_LABELS[g.state_frame if which == "state" else
                                        getattr(g, which + "_frame")][which]
        if len(labels) != size:
            labels = tuple(f"{which}{i}" for i in range(size))
            units = ("1",) * size
        for attr, default in ((f"{which}_labels", labels), (f"{which}_units", units)):
            value = getattr(g, attr)
            value = default if value is None else tuple(str(v) for v in np.atleast_1d(value))
            if len(value) != size:
                raise ConfigError(f"design.{attr}: {len(value)} entries for {size} {which}s")
            put(attr, value)
        for unit in getattr(g, f"{which}_units"):
            _parse_unit(unit, f"design.{which}_units")
    if g.estimator_form not in ESTIMATOR_FORMS:
        raise ConfigError(f"design.estimator_form: got {g.estimator_form!r}, expected 'predictor' or "
                          "'current'")
    if g.equilibrium_m is not None:
        eq = np.asarray(g.equilibrium_m, float).ravel()
        if eq.size != 3 or not np.all(np.isfinite(eq)):
            raise ConfigError(f"design.equilibrium_m: expected 3 finite numbers [m], got {g.equilibrium_m!r}")
        put("equilibrium_m", tuple(float(v) for v in eq))
    put("cost_unit", str(g.cost_unit))
    _parse_unit(g.cost_unit, "design.cost_unit")
    put("description", str(g.description))

    # kind-specific requirements and the sample count N
    stacks = {name: getattr(g, name).shape[0] for name in _ARRAY_ORDER
              if getattr(g, name) is not None and getattr(g, name).ndim == 3}
    if g.kind == "continuous-lti":
        if stacks:
            raise ConfigError(f"design: a continuous-lti design has constant matrices, but "
                              f"{', '.join(stacks)} carry a sample axis (use continuous-periodic)")
        missing = [k for k in ("A", "B", "C") if getattr(g, k) is None]
        if missing:
            raise ConfigError("design: a continuous-lti design needs A, B and C "
                              f"(missing: {', '.join(missing)})")
        for name in ("A_d", "B_d", "C_d", "sample_rate_hz", "t_grid", "period_s"):
            if getattr(g, name) is not None:
                raise ConfigError(f"design.{name}: not part of a continuous-lti design")
        n_samples = 1
    elif g.kind == "continuous-periodic":
        if g.t_grid is None:
            raise ConfigError("design: a continuous-periodic design needs t_grid [s] "
                              "(the times of K(t), L(t))")
        for name in ("A_d", "B_d", "C_d", "sample_rate_hz"):
            if getattr(g, name) is not None:
                raise ConfigError(f"design.{name}: not part of a continuous-periodic design (use "
                                  "discrete-periodic)")
        if g.K.ndim != 3 or g.L.ndim != 3:
            raise ConfigError(f"design: K(t) and L(t) of a continuous-periodic design need a leading grid "
                              f"axis, got shapes {g.K.shape} and {g.L.shape}")
        n_samples = _time_grid(g, g.K.shape[0])
    else:
        missing = [k for k in ("A_d", "B_d", "C_d", "sample_rate_hz") if getattr(g, k) is None]
        if missing:
            raise ConfigError("design: a discrete-periodic design needs A_d, B_d, C_d and sample_rate_hz "
                              f"(missing: {', '.join(missing)})")
        rate = _finite_float(g.sample_rate_hz, "sample_rate_hz")
        if rate <= 0:
            raise ConfigError(f"design.sample_rate_hz: got {rate!r}, expected > 0 Hz")
        put("sample_rate_hz", rate)
        counts = set(stacks.values())
        if len(counts) > 1:
            raise ConfigError(f"design: the sample axes differ in length: {stacks}")
        n_samples = counts.pop() if counts else 1
        if g.t_grid is None:
            put("t_grid", np.arange(n_samples) / rate)
        period = n_samples / rate
        if g.period_s is not None and not math.isclose(float(g.period_s), period, rel_tol=1e-9):
            raise ConfigError(f"design.period_s: got {g.period_s!r} s, but N / sample_rate_hz = {period!r} s")
        put("period_s", period)
        _time_grid(g, n_samples)
        dt = np.diff(g.t_grid)
        if n_samples > 1 and not np.allclose(dt, 1.0 / rate, rtol=1e-9, atol=0):
            raise ConfigError("design.t_grid: discrete samples must be spaced by 1 / sample_rate_hz")
    for name, count in stacks.items():
        if count != n_samples:
            raise ConfigError(f"design.{name}: {count} samples, expected {n_samples}")
    for name, value in g.arrays().items():
        expected = _expected_shape(name, n, m, p)
        if value.ndim not in (2, 3) or value.shape[-2:] != expected:
            raise ConfigError(f"design.{name}: shape {value.shape}, expected {expected} "
                              f"or ({n_samples}, {expected[0]}, {expected[1]}) for n={n}, m={m}, p={p}")


def _time_grid(g: GainDesign, n_samples: int) -> int:
    t = _real_array(g.t_grid, "t_grid").ravel()
    if t.size != n_samples:
        raise ConfigError(f"design.t_grid: {t.size} times for {n_samples} samples of K and L")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise ConfigError("design.t_grid: times must be strictly increasing")
    object.__setattr__(g, "t_grid", t)
    if g.period_s is None:
        dt = np.diff(t)
        if t.size < 2 or not np.allclose(dt, dt[0], rtol=1e-9, atol=0):
            raise ConfigError("design.period_s: required unless t_grid is uniform (then N dt)")
        object.__setattr__(g, "period_s", float(t.size * dt[0]))
    period = _finite_float(g.period_s, "period_s")
    if period <= 0 or t[-1] - t[0] >= period * (1 + 1e-12):
        raise ConfigError(f"design.period_s: got {period!r} s, expected > 0 and longer than the span "
                          f"of t_grid ({t[-1] - t[0]!r} s)")
    object.__setattr__(g, "period_s", period)
    return n_samples


def _expected_shape(name: str, n: int, m: int, p: int) -> tuple[int, int]:
    size = {"state": n, "input": m, "output": p}
    row, _, col, _, _, _ = _MATRICES[name]
    return size[row], size[col]


def _finite_float(value, name: str) -> float:
    try:
        out = float(np.asarray(value, float).reshape(()))
    except (TypeError, ValueError):
        raise ConfigError(f"design.{name}: expected a finite number, got {value!r}") from None
    if not math.isfinite(out):
        raise ConfigError(f"design.{name}: expected a finite number, got {value!r}")
    return out


def _real_array(value, name: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"design.{name}: expected a real array, got {type(value).__name__}") from None
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"design.{name}: contains non-finite values")
    arr.setflags(write=False)
    return arr


def as_gain_design(design: Any, **overrides) -> GainDesign:
    """Normalise a design given as a :class:`GainDesign`, a mapping or an object with attributes.

    Parameters
    ----------
    design : GainDesign, LqgDesign, Mapping or object
        Mappings must use the field names of :class:`GainDesign` (unknown keys are an error);
        other objects are read attribute by attribute (missing or callable attributes are skipped),
        so :class:`saddlectl.control.lqg.LqgDesign` and sampled designs with attributes ``K``,
        ``L``, ``A_d``, ``B_d``, ``C_d``, ``sample_rate_hz``, ... fit directly.
    **overrides
        Fields to set or replace, e.g. ``theta0_rad=0.3``, ``equilibrium_m=(0, 0, z_eq)``.

    Returns
    -------
    GainDesign
        ``kind`` defaults to ``"discrete-periodic"`` when ``A_d`` or ``sample_rate_hz`` is given,
        ``"continuous-periodic"`` when ``K`` has a sample axis, else ``"continuous-lti"``.

    Raises
    ------
    ConfigError
        Unknown keys, missing or inconsistent arrays (the message names the field).
    """
    if isinstance(design, GainDesign):
        values = design.to_dict()
    elif hasattr(design, "plant") and hasattr(design, "delay_samples"):
        values = _sampled_design_values(design)
    elif isinstance(design, Mapping):
        unknown = sorted(set(design) - set(_FIELDS))
        if unknown:
            raise ConfigError(f"design: unknown keys {', '.join(map(str, unknown))}; expected some of "
                              f"{', '.join(_FIELDS)}")
        values = dict(design)
    else:
        values = {}
        for name in _FIELDS:
            value = getattr(design, name, None)
            if value is not None and not callable(value):
                values[name] = value
    unknown = sorted(set(overrides) - set(_FIELDS))
    if unknown:
        raise ConfigError(f"design: unknown keys {', '.join(unknown)}")
    values.update(overrides)
    for name in ("K", "L", "omega_rad_s"):
        if values.get(name) is None:
            raise ConfigError(f"design: {name} is required (got a {type(design).__name__} without it)")
    if values.get("kind") is None:
        if values.get("A_d") is not None or values.get("sample_rate_hz") is not None:
            values["kind"] = "discrete-periodic"
        elif np.ndim(values["K"]) == 3:
            values["kind"] = "continuous-periodic"
        else:
            values["kind"] = "continuous-lti"
    return GainDesign(**{k: v for k, v in values.items() if v is not None})


def _sampled_design_values(design) -> dict[str, Any]:
    """Fields of a :class:`saddlectl.control.sampled.SampledLqgDesign` (lab frame, periodic).

    ``delay_samples = 0`` (filter form) exports the measurement-update gains M_k as ``L`` with
    ``estimator_form = "current"``; ``delay_samples = 1`` the predictor gains L_k = A_d M_k
    (``"predictor"``). The cost weights are per sample (Q_k h, R h), so ``cost_unit`` is J s.
    """
    if getattr(design, "kind", None) not in ("periodic", "lti"):
        raise ConfigError(f"design: a sampled {getattr(design, 'kind', '?')} design is not periodic; "
                          "only periodic and LTI sampled designs can be stored and exported")
    plant = design.plant
    delay = int(design.delay_samples)
    if delay not in (0, 1):
        raise ConfigError(f"design.delay_samples: got {delay}, expected 0 (current) or 1 (predictor)")
    n_samples = int(np.shape(design.K)[0])
    fs = float(plant.sample_rate_hz)
    values = {
        "kind": "discrete-periodic", "omega_rad_s": plant.omega_rad_s, "theta0_rad": plant.theta0_rad,
        "K": design.K, "L": design.M if delay == 0 else design.L,
        "estimator_form": "current" if delay == 0 else "predictor",
        "A_d": plant.A_d, "B_d": plant.B_d, "C_d": plant.C_d, "W": plant.W_d, "V": plant.V_d,
        "Q": design.Q, "R": design.R, "X": design.X, "P": design.P, "sample_rate_hz": fs,
        "t_grid": (int(getattr(plant, "k0", 0)) + np.arange(n_samples)) / fs,
        "equilibrium_m": plant.equilibrium_m, "state_frame": "lab", "cost_unit": "J*s",
        "description": f"sampled-data LQG ({design.kind}, delay_samples = {delay}) of "
                       "saddlectl.control.sampled",
    }
    return values


# --------------------------------------------------------------------------------------------
# units
# --------------------------------------------------------------------------------------------

_UNIT_TOKEN = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)(?:(?:\^|\*\*)(-?\d+))?$")
_UNIT_ORDER = ("J", "W", "N", "kg", "m", "s", "rad", "Hz", "K", "A", "V")


@functools.cache
def _unit_powers(text: str) -> tuple[tuple[str, int], ...]:
    """Parse a product of unit symbols, ``"N*s/m"``, ``"m^2 s"``, ``"1/s**2"``, into (symbol, power)."""
    powers: dict[str, int] = {}
    text = text.strip().replace("**", "^")
    if "(" in text or ")" in text:
        raise ValueError(text)
    sign = 1
    for token in re.split(r"\s*([*/ ])\s*", text):
        if token in ("*", " ", ""):
            continue
        if token == "/":
            sign = -1
            continue
        if token != "1":
            match = _UNIT_TOKEN.match(token)
            if match is None:
                raise ValueError(text)
            symbol, power = match.group(1), int(match.group(2) or 1)
            powers[symbol] = powers.get(symbol, 0) + sign * power
        sign = 1
    return tuple((k, v) for k, v in powers.items() if v != 0)


def _parse_unit(text: str, where: str) -> tuple[tuple[str, int], ...]:
    try:
        return _unit_powers(str(text))
    except ValueError:
        raise ConfigError(f"{where}: cannot parse the unit {text!r}; expected symbols joined by * and /, "
                          "with powers as ^n (e.g. 'N*s/m', 'm^2/s')") from None


def _combine_units(*factors: tuple[tuple[tuple[str, int], ...], int]) -> str:
    """Format the product of units raised to powers, e.g. ((N,), 1), ((m/s,), -1) -> 'N*s/m'."""
    powers: dict[str, int] = {}
    for unit, exponent in factors:
        for symbol, power in unit:
            powers[symbol] = powers.get(symbol, 0) + exponent * power
    rank = {symbol: i for i, symbol in enumerate(_UNIT_ORDER)}
    items = sorted(((k, v) for k, v in powers.items() if v), key=lambda kv: rank.get(kv[0], len(rank)))

    def fmt(symbol, power):
        return symbol if power == 1 else f"{symbol}^{power}"

    num = "*".join(fmt(k, v) for k, v in items if v > 0) or "1"
    den = [fmt(k, -v) for k, v in items if v < 0]
    if not den:
        return num
    return f"{num}/{den[0]}" if len(den) == 1 else f"{num}/({'*'.join(den)})"


def _entry_units(g: GainDesign, name: str) -> np.ndarray:
    """(rows, cols) array of the unit string of every entry of matrix ``name``."""
    row, rp, col, cp, extra, _ = _MATRICES[name]
    discrete = g.is_discrete
    extra = {"@t": "" if discrete else "1/s", "@T": "" if discrete else "s", "@cost": g.cost_unit,
             "@costT": g.cost_unit if discrete else g.cost_unit + " * s"}.get(extra, extra)
    ex = _parse_unit(extra or "1", "units")
    rows = [_parse_unit(u, "units") for u in g.signal(row)[1]]
    cols = [_parse_unit(u, "units") for u in g.signal(col)[1]]
    out = np.empty((len(rows), len(cols)), dtype=object)
    for i, ru in enumerate(rows):
        for j, cu in enumerate(cols):
            out[i, j] = _combine_units((ru, rp), (cu, cp), (ex, 1))
    return out


def _matrix_units(g: GainDesign, name: str) -> str:
    units = _entry_units(g, name)
    row, _, col, _, _, _ = _MATRICES[name]
    rlab, clab = g.signal(row)[0], g.signal(col)[0]
    distinct = list(dict.fromkeys(units.ravel()))
    if len(distinct) == 1:
        return distinct[0]
    if all(len(set(units[:, j])) == 1 for j in range(units.shape[1])):
        parts = [f"{u} (columns {', '.join(c for j, c in enumerate(clab) if units[0, j] == u)})"
                 for u in distinct]
    elif all(len(set(units[i, :])) == 1 for i in range(units.shape[0])):
        parts = [f"{u} (rows {', '.join(r for i, r in enumerate(rlab) if units[i, 0] == u)})"
                 for u in distinct]
    else:  # blocks of rows with equal units x columns with equal units
        row_unit, col_unit = g.signal(row)[1], g.signal(col)[1]
        row_groups = {u: [lab for lab, v in zip(rlab, row_unit, strict=True) if v == u] for u in row_unit}
        col_groups = {u: [lab for lab, v in zip(clab, col_unit, strict=True) if v == u] for u in col_unit}
        blocks: dict[str, list[str]] = {}
        for rows in row_groups.values():
            for cols in col_groups.values():
                unit = units[rlab.index(rows[0]), clab.index(cols[0])]
                blocks.setdefault(unit, []).append(f"rows {', '.join(rows)} x columns {', '.join(cols)}")
        parts = [f"{u} ({' and '.join(b)})" for u, b in blocks.items()]
    return "; ".join(parts)


# --------------------------------------------------------------------------------------------
# datasets
# --------------------------------------------------------------------------------------------

def _dims(name: str) -> tuple[str, str]:
    row, _, col, _, _, _ = _MATRICES[name]
    return PREFIX + row, PREFIX + col + ("_col" if row == col else "")


def design_to_dataset(design: Any, **overrides) -> xr.Dataset:
    """Store a design as dataset variables ``design_*`` with units and convention attributes.

    Parameters
    ----------
    design : GainDesign, LqgDesign, Mapping or object
        See :func:`as_gain_design`.
    **overrides
        Fields of :class:`GainDesign` to add or replace (``theta0_rad``, ``equilibrium_m``, ...).

    Returns
    -------
    xarray.Dataset
        Variables ``design_K``, ``design_L``, ... (a leading ``design_time`` axis for stacked
        matrices), coordinates with labels and units of the signals, attributes ``design_kind``,
        ``design_frame``, ``design_theta_reference``, ``design_control_law``, ``design_omega_rad_s``,
        ``design_theta0_rad`` and, when they apply, ``design_period_s``, ``design_sample_rate_hz``,
        ``design_estimator_form``, ``design_equilibrium_m``. Merge it into a study's dataset with
        ``ds.update(gains_ds); ds.attrs.update(gains_ds.attrs)``; it can be written with
        :func:`saddlectl.io.datasets.write_dataset` as it is.
    """
    g = as_gain_design(design, **overrides)
    coords: dict[str, Any] = {}
    for which in ("state", "input", "output"):
        labels, units = g.signal(which)
        coords[PREFIX + which] = (PREFIX + which, list(labels),
                                  {"units": "1", "long_name": f"{which} labels"})
        coords[PREFIX + which + "_unit"] = (PREFIX + which, list(units),
                                            {"units": "1", "long_name": f"SI unit of each {which}"})
        coords[PREFIX + which + "_col"] = (PREFIX + which + "_col", list(labels),
                                           {"units": "1", "long_name": f"{which} labels (second axis)"})
    if g.kind != "continuous-lti":
        coords[PREFIX + "time"] = (PREFIX + "time", g.t_grid,
                                   {"units": "s", "long_name": "grid / sample times over one period"})
        coords[PREFIX + "sample"] = (PREFIX + "time", np.arange(g.n_samples),
                                     {"units": "1", "long_name": "sample index k"})
    data_vars = {}
    for name, value in g.arrays().items():
        dims = ((PREFIX + "time",) if value.ndim == 3 else ()) + _dims(name)
        data_vars[PREFIX + name] = (dims, np.array(value),
                                    {"units": g.units_of(name), "long_name": _MATRICES[name][5]})
    attrs: dict[str, Any] = {
        "design_format_version": FORMAT_VERSION,
        "design_kind": g.kind,
        "design_frame": g.frame_convention(),
        "design_theta_reference": THETA_DEFINITION,
        "design_control_law": g.control_law(),
        "design_omega_rad_s": g.omega_rad_s,
        "design_theta0_rad": g.theta0_rad,
        "design_state_frame": g.state_frame,
        "design_input_frame": g.input_frame,
        "design_output_frame": g.output_frame,
        "design_cost_unit": g.cost_unit,
        "design_description": g.description,
    }
    if g.period_s is not None:
        attrs["design_period_s"] = g.period_s
    if g.is_discrete:
        attrs["design_sample_rate_hz"] = g.sample_rate_hz
        attrs["design_estimator_form"] = g.estimator_form
    if g.equilibrium_m is not None:
        attrs["design_equilibrium_m"] = np.array(g.equilibrium_m)
    return xr.Dataset(data_vars, coords=coords, attrs=attrs)


def has_design(ds: xr.Dataset) -> bool:
    """Whether ``ds`` holds a design stored by :func:`design_to_dataset`."""
    return "design_kind" in ds.attrs and PREFIX + "K" in ds and PREFIX + "L" in ds


def design_from_dataset(ds: xr.Dataset, *, where: str = "dataset") -> GainDesign:
    """Read back the design stored by :func:`design_to_dataset`.

    Parameters
    ----------
    ds : xarray.Dataset
        A dataset (e.g. ``results.nc`` of an ``lqg`` study read with
        :func:`saddlectl.io.datasets.read_dataset`).
    where : str
        Name of the source used in error messages.

    Returns
    -------
    GainDesign
        Use :meth:`GainDesign.to_lqg_design` for an :class:`~saddlectl.control.lqg.LqgDesign`.

    Raises
    ------
    ConfigError
        The dataset holds no design, or a stored design is inconsistent.
    """
    if not has_design(ds):
        raise ConfigError(f"{where}: holds no controller design (no design_K, design_L and design_kind; "
                          f"gains come from the results of a study of kind lqg)")
    attrs = ds.attrs
    values: dict[str, Any] = {"kind": str(attrs["design_kind"]),
                              "omega_rad_s": float(attrs["design_omega_rad_s"]),
                              "theta0_rad": float(attrs.get("design_theta0_rad", 0.0))}
    for name in _ARRAY_ORDER:
        if PREFIX + name in ds:
            values[name] = ds[PREFIX + name].values
    for key in ("period_s", "sample_rate_hz"):
        if "design_" + key in attrs:
            values[key] = float(attrs["design_" + key])
    for key in ("estimator_form", "state_frame", "input_frame", "output_frame", "cost_unit",
                "description"):
        if "design_" + key in attrs:
            values[key] = str(attrs["design_" + key])
    if "design_equilibrium_m" in attrs:
        values["equilibrium_m"] = tuple(np.atleast_1d(attrs["design_equilibrium_m"]).astype(float))
    if values["kind"] != "continuous-lti" and PREFIX + "time" in ds.coords:
        values["t_grid"] = ds[PREFIX + "time"].values
    for which in ("state", "input", "output"):
        if PREFIX + which in ds.coords:
            values[which + "_labels"] = tuple(str(v) for v in ds[PREFIX + which].values)
        if PREFIX + which + "_unit" in ds.coords:
            values[which + "_units"] = tuple(str(v) for v in ds[PREFIX + which + "_unit"].values)
    try:
        return as_gain_design(values)
    except ConfigError as exc:
        raise ConfigError(f"{where}: stored design is inconsistent: {exc}") from None


# --------------------------------------------------------------------------------------------
# compensator and closed loop
# --------------------------------------------------------------------------------------------

def _compensator_matrices(g: GainDesign) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    k, ell = g.K, g.L
    if g.kind == "continuous-lti":
        a_c = g.A - g.B @ k - ell @ g.C
        return a_c, ell.copy(), -k, np.zeros((k.shape[0], ell.shape[1])), 0.0
    if g.is_discrete and g.n_samples == 1:
        a, b, c = (g.stacked(x)[0] for x in ("A_d", "B_d", "C_d"))
        k, ell = g.stacked("K")[0], g.stacked("L")[0]
        dt = 1.0 / g.sample_rate_hz
        if g.estimator_form == "predictor":
            return a - b @ k - ell @ c, ell, -k, np.zeros((k.shape[0], ell.shape[1])), dt
        n = a.shape[0]
        a_k = a - b @ k
        return a_k @ (np.eye(n) - ell @ c), a_k @ ell, -k @ (np.eye(n) - ell @ c), -k @ ell, dt
    raise ConfigError(f"design: a {g.kind} design with {g.n_samples} samples has a time-varying "
                      "compensator; only LTI designs (continuous-lti, or discrete with N = 1) give a "
                      "StateSpace")


def lti_compensator(design: Any):
    """The LTI output-feedback compensator from y to u as a python-control ``StateSpace``.

    Continuous LTI: ``dx_hat/dt = (A - B K - L C) x_hat + L y``, ``u = -K x_hat`` (input y' [m],
    output u' [N], state x_hat'). A discrete design with one sample (N = 1) gives the discrete
    compensator (``dt = 1 / sample_rate_hz``) of its estimator form (predictor:
    ``x_{k+1} = (A_d - B_d K - L C_d) x_k + L y_k``, ``u_k = -K x_k``; current:
    ``x_{k+1} = (A_d - B_d K)(I - L C_d) x_k + (A_d - B_d K) L y_k``,
    ``u_k = -K (I - L C_d) x_k - K L y_k``).

    Parameters
    ----------
    design : GainDesign, LqgDesign, Mapping or object
        See :func:`as_gain_design`.

    Returns
    -------
    control.StateSpace
        Named signals: inputs = output labels of the design, outputs = input labels, states
        ``xhat_<state label>``. The loop closes with positive feedback,
        ``control.feedback(plant, compensator, sign=1)``, since the minus sign is inside ``-K``.

    Raises
    ------
    ConfigError
        For periodic designs (time-varying compensator).
    """
    import control

    g = as_gain_design(design)
    a_c, b_c, c_c, d_c, dt = _compensator_matrices(g)
    clean = lambda s: re.sub(r"\W", "_", s.replace("'", "p"))  # noqa: E731
    return control.ss(a_c, b_c, c_c, d_c, dt,
                      inputs=[clean(s) for s in g.output_labels],
                      outputs=[clean(s) for s in g.input_labels],
                      states=["xhat_" + clean(s) for s in g.state_labels], name="saddlectl_compensator")


def _closed_loop_factor(g: GainDesign, k: int, est: Mapping[str, np.ndarray]) -> np.ndarray:
    """Closed-loop matrix/factor at sample k of [x; x_hat] with the plant of ``g`` and the
    controller + estimator matrices ``est`` (K, L and the estimator's model copy)."""
    disc = g.is_discrete
    names = ("A_d", "B_d", "C_d") if disc else ("A", "B", "C")
    a, b, c = (g.stacked(x)[k] for x in names)
    a_h, b_h, c_h = (est[x][k] if est[x].ndim == 3 else est[x] for x in names)
    kk = est["K"][k] if est["K"].ndim == 3 else est["K"]
    ll = est["L"][k] if est["L"].ndim == 3 else est["L"]
    if not disc or g.estimator_form == "predictor":
        return np.block([[a, -b @ kk], [ll @ c, a_h - b_h @ kk - ll @ c_h]])
    n = a.shape[0]
    proj = np.eye(n) - ll @ c_h
    top = np.hstack([a - b @ kk @ ll @ c, -b @ kk @ proj])
    bottom = np.hstack([(a_h - b_h @ kk) @ ll @ c, (a_h - b_h @ kk) @ proj])
    return np.vstack([top, bottom])


def _spectrum(g: GainDesign, est: Mapping[str, np.ndarray]) -> dict[str, Any]:
    if g.kind == "continuous-lti":
        eig = np.linalg.eigvals(_closed_loop_factor(g, 0, est))
        eig = eig[np.lexsort((eig.imag, -eig.real))]
        abscissa = float(eig.real.max())
        return {"measure": "spectral_abscissa_per_s", "value": abscissa, "stable": abscissa < 0,
                "eigenvalues": eig}
    mats = np.array([_closed_loop_factor(g, k, est) for k in range(g.n_samples)])
    # SI entries span ~25 decades: one power-of-two similarity D^-1 M_k D (the same for every k,
    # so the product's eigenvalues are unchanged) makes the factors well scaled; without it the
    # factorwise backward error of the periodic Schur form moved the multipliers by ~1e-6
    _, (scale, _) = linalg.matrix_balance(np.abs(mats).sum(axis=0), permute=False, separate=True)
    mats = mats / scale[None, :, None] * scale[None, None, :]
    if g.kind == "continuous-periodic":
        t_next = np.append(g.t_grid[1:], g.t_grid[0] + g.period_s)
        # trapezoidal coefficient over each interval (periodic wrap): second order in the grid step
        mean = 0.5 * (mats + np.roll(mats, -1, axis=0))
        factors = _expm_stack(mean * (t_next - g.t_grid)[:, None, None])
    else:
        factors = mats
    log_abs, arg = _product_eigs(factors)
    order = np.lexsort((-arg, -log_abs))
    log_abs, arg = log_abs[order], arg[order]
    radius_log = float(log_abs.max())
    with np.errstate(under="ignore", over="ignore"):
        mult = np.exp(log_abs) * np.exp(1j * arg)
    return {"measure": "log_spectral_radius_of_monodromy", "value": radius_log, "stable": radius_log < 0,
            "multipliers": mult, "log_abs_multipliers": log_abs,
            "growth_rate_per_s": radius_log / g.period_s}


def _expm_stack(a: np.ndarray) -> np.ndarray:
    """exp of every matrix of a stack (N, n, n): scaling to 1-norm <= 1/2, Taylor series to degree 18
    (truncation < 1e-22 relative), squaring; vectorised over the stack (scipy's expm took ~3 ms per
    12 x 12 matrix here)."""
    norm = np.abs(a).sum(axis=-2).max(axis=-1)
    with np.errstate(divide="ignore"):
        squarings = np.maximum(np.ceil(np.log2(np.where(norm > 0, norm, 1.0) / 0.5)), 0).astype(int)
    scaled = a * np.ldexp(1.0, -squarings)[:, None, None]
    eye = np.broadcast_to(np.eye(a.shape[-1]), a.shape)
    out, term = eye.copy(), eye
    for k in range(1, 19):
        term = term @ scaled / k
        out = out + term
    for i in range(int(squarings.max(initial=0))):
        out = np.where((squarings > i)[:, None, None], out @ out, out)
    return out


def _product_eigs(factors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if factors.shape[0] == 1:
        eig = np.linalg.eigvals(factors[0])
        with np.errstate(divide="ignore"):
            return np.log(np.abs(eig)), np.angle(eig)
    try:
        from saddlectl.linalg.periodic_schur import periodic_eigvals

        return periodic_eigvals(factors)
    except (SolverError, ConfigError):
        product = np.eye(factors.shape[1])
        for f in factors:
            product = f @ product
        eig = np.linalg.eigvals(product)
        with np.errstate(divide="ignore"):
            return np.log(np.abs(eig)), np.angle(eig)


def _estimator_matrices(g: GainDesign) -> dict[str, np.ndarray] | None:
    names = ("A_d", "B_d", "C_d") if g.is_discrete else ("A", "B", "C")
    if any(getattr(g, x) is None for x in names):
        return None
    return {"K": g.K, "L": g.L, **{x: getattr(g, x) for x in names}}


def closed_loop_check(design: Any, quantised: Mapping[str, np.ndarray] | None = None) -> dict[str, Any]:
    """Stability of the closed loop plant + compensator, optionally with replaced (quantised) matrices.

    The plant is always the design's own model; the controller uses ``K``, ``L`` and the estimator's
    copy of the model, any of which ``quantised`` may replace.

    * continuous LTI: eigenvalues of ``[[A, -B K], [L C, A - B K - L C]]`` (2n x 2n), stable if
      every real part is < 0 (``value`` = spectral abscissa [1/s]);
    * discrete periodic: eigenvalues of the product of the N closed-loop factors (predictor:
      ``[[A_d, -B_d K], [L C_d, A_d - B_d K - L C_d]]``; current form analogous) from the periodic
      Schur decomposition, stable if every modulus is < 1 (``value`` = log spectral radius);
    * continuous periodic (needs A, B, C): the same with the factors
      ``expm((A_cl(t_k) + A_cl(t_k+1)) dt_k / 2)`` of the grid intervals (second order in the grid
      step; the error of this approximation shows in the unquantised check).

    Parameters
    ----------
    design : GainDesign or anything :func:`as_gain_design` accepts
    quantised : mapping of str to ndarray, optional
        Replacements for ``K``, ``L``, ``A``/``B``/``C`` or ``A_d``/``B_d``/``C_d`` in the controller.

    Returns
    -------
    dict
        ``checked`` (bool), ``reason`` (if not checked), ``measure``, ``value``, ``stable`` and the
        eigenvalues (``eigenvalues`` [1/s], or ``multipliers`` and ``log_abs_multipliers``).
    """
    g = as_gain_design(design)
    est = _estimator_matrices(g)
    if est is None:
        return {"checked": False, "stable": None,
                "reason": "the design carries no model (A, B, C), so the closed loop cannot be formed"}
    est.update(dict(quantised or {}))
    return {"checked": True, **_spectrum(g, est)}


# --------------------------------------------------------------------------------------------
# fixed point
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class QFormat:
    """Signed fixed-point format Qm.n: 1 sign bit, m integer bits, n fractional bits.

    Stored in the smallest of int32 / int64 that holds 1 + m + n bits.
    """

    int_bits: int
    frac_bits: int

    @property
    def bits(self) -> int:
        return 1 + self.int_bits + self.frac_bits

    @property
    def word_bits(self) -> int:
        return 32 if self.bits <= 32 else 64

    @property
    def dtype(self):
        return np.int32 if self.word_bits == 32 else np.int64

    @property
    def c_type(self) -> str:
        return f"int{self.word_bits}_t"

    @property
    def q_max(self) -> int:
        return (1 << (self.int_bits + self.frac_bits)) - 1

    @property
    def q_min(self) -> int:
        return -(1 << (self.int_bits + self.frac_bits))

    def __str__(self) -> str:
        return f"Q{self.int_bits}.{self.frac_bits}"


_Q_RE = re.compile(r"^[Qq](?:(\d+)\.)?(\d+)$")


def parse_q_format(text: str | QFormat) -> QFormat:
    """Parse ``"Qm.n"`` (``"Q3.28"``; ``"Qn"`` means ``Q0.n``) into a :class:`QFormat`.

    Parameters
    ----------
    text : str or QFormat
        m integer bits and n >= 1 fractional bits, signed, 1 + m + n <= 64 (int32 up to 32 bits,
        int64 above).

    Raises
    ------
    ConfigError
        One line naming the bad value and the expected form.
    """
    if isinstance(text, QFormat):
        return text
    if not isinstance(text, str):
        raise ConfigError(f"--fixed-point: expected a Q format such as 'Q3.28', got {text!r}")
    match = _Q_RE.match(text.strip())
    if match is None:
        raise ConfigError(f"--fixed-point: cannot parse {text!r}; expected Qm.n with m integer and n "
                          "fractional bits, e.g. 'Q3.28' (signed, 1 + m + n <= 64 bits)")
    m = int(match.group(1) or 0)
    n = int(match.group(2))
    if n < 1:
        raise ConfigError(f"--fixed-point: {text!r} has no fractional bits; expected n >= 1 in Qm.n")
    if 1 + m + n > 64:
        raise ConfigError(f"--fixed-point: {text!r} needs 1 + {m} + {n} = {1 + m + n} bits; at most 64 "
                          "(int64_t) are supported")
    return QFormat(m, n)


@dataclass(frozen=True, eq=False)
class FixedPointGains:
    """Quantised matrices of a design, their scaling and the quantisation report.

    Attributes
    ----------
    q_format : QFormat
    exponents : dict of str to ndarray of int
        ``"state"`` (e_x, n), ``"input"`` (e_u, m), ``"output"`` (e_y, p): signal scaling
        ``x~ = 2^-e_x x``.
    integers : dict of str to ndarray
        ``q`` of each quantised matrix (int32/int64, same shape as the matrix).
    matrix_exponents : dict of str to int
        ``s_M`` of each quantised matrix.
    values : dict of str to ndarray
        The quantised matrices back in SI, ``q 2^(s_M - n) 2^(e_r[i] - e_c[j])``.
    report : dict
        JSON-ready report: scaling, per-matrix errors, closed-loop check exact vs quantised.
    """

    q_format: QFormat
    exponents: dict
    integers: dict
    matrix_exponents: dict
    values: dict
    report: dict = field(repr=False)

    def signal_scale(self, name: str) -> np.ndarray:
        """(rows, cols) power-of-two factors 2^(e_r[i] - e_c[j]) of matrix ``name``."""
        row, _, col, _, _, _ = _MATRICES[name]
        return np.ldexp(1.0, self.exponents[row][:, None] - self.exponents[col][None, :])


def _log2_magnitudes(stack: np.ndarray) -> np.ndarray:
    mag = np.abs(stack).max(axis=0) if stack.ndim == 3 else np.abs(stack)
    with np.errstate(divide="ignore"):
        return np.where(mag > 0, np.log2(np.where(mag > 0, mag, 1.0)), np.nan)


def _balance_exponents(g: GainDesign) -> dict[str, np.ndarray]:
    """Integer signal exponents e_x, e_u, e_y making K~ and L~ as uniform in magnitude as possible.

    Least squares on log2 magnitudes: log2|K_ij| + e_x[j] - e_u[i] - s_K = 0 and
    log2|L_jl| + e_y[l] - e_x[j] - s_L = 0 over the non-zero entries (max over samples); the two
    gauge freedoms are fixed by mean(e_u) = 0 and mean(e_y) = 0, then rounded.
    """
    n, m, p = g.n_state, g.n_input, g.n_output
    ix, iu, iy, i_sk, i_sl = 0, n, n + m, n + m + p, n + m + p + 1
    rows, rhs = [], []
    for (i, j), v in np.ndenumerate(_log2_magnitudes(g.K)):
        if np.isfinite(v):
            r = np.zeros(i_sl + 1)
            r[ix + j], r[iu + i], r[i_sk] = 1.0, -1.0, -1.0
            rows.append(r)
            rhs.append(-v)
    for (j, col), v in np.ndenumerate(_log2_magnitudes(g.L)):
        if np.isfinite(v):
            r = np.zeros(i_sl + 1)
            r[iy + col], r[ix + j], r[i_sl] = 1.0, -1.0, -1.0
            rows.append(r)
            rhs.append(-v)
    if rows:
        sol = np.linalg.lstsq(np.array(rows), np.array(rhs), rcond=None)[0]
    else:
        sol = np.zeros(i_sl + 1)
    e_x, e_u, e_y = sol[ix:iu], sol[iu:iy], sol[iy:i_sk]
    shift = e_u.mean()
    e_x, e_u = e_x - shift, e_u - shift
    e_y = e_y - e_y.mean()
    return {"state": np.rint(e_x).astype(int), "input": np.rint(e_u).astype(int),
            "output": np.rint(e_y).astype(int)}


def _quantise_matrix(value: np.ndarray, scale: np.ndarray, q: QFormat) -> tuple[np.ndarray, int]:
    scaled = value / scale  # exact: scale is a power of two entrywise
    amax = float(np.abs(scaled).max())
    if amax == 0.0:
        return np.zeros(value.shape, q.dtype), 0
    frac, exp2 = math.frexp(amax)  # amax = frac 2^exp2, frac in [1/2, 1)
    s = exp2 - 1 if frac == 0.5 else exp2  # smallest s with amax <= 2^s
    while True:
        ints = np.rint(np.ldexp(scaled, q.frac_bits - s))
        if ints.max() <= q.q_max and ints.min() >= q.q_min:
            return ints.astype(q.dtype), s
        s += 1  # only with m = 0, where +1.0 is not representable


def _error_stats(name: str, exact: np.ndarray, quant: np.ndarray, unit_scale: np.ndarray, s: int,
                 q: QFormat, units: np.ndarray) -> dict[str, Any]:
    err = quant - exact
    full_scale = np.ldexp(unit_scale, s)  # SI value of 1.0 in the scaled representation
    rel_fs = np.abs(err) / full_scale
    at = np.unravel_index(int(np.argmax(np.abs(err))), err.shape)
    nonzero = exact != 0
    rel_entry = np.abs(err[nonzero]) / np.abs(exact[nonzero]) if nonzero.any() else np.zeros(1)
    dimless = exact / unit_scale
    norm = float(np.linalg.norm(dimless.ravel()))
    return {
        "matrix_exponent": int(s),
        "max_abs_error": float(np.abs(err).max()),
        "max_abs_error_entry": [int(i) for i in at],
        "max_abs_error_units": str(units[at[-2], at[-1]]),
        "max_rel_error": float(rel_fs.max()),
        "max_rel_error_bound": 2.0 ** (-q.frac_bits - 1),
        "max_error_lsb": float(rel_fs.max() * 2.0**q.frac_bits),
        "max_rel_error_entrywise": float(rel_entry.max()),
        "norm_rel_error": float(np.linalg.norm((err / unit_scale).ravel()) / norm) if norm else 0.0,
        "n_entries_zeroed": int(np.count_nonzero(nonzero & (quant == 0))),
    }


def quantise_design(design: Any, q_format: str | QFormat) -> FixedPointGains:
    """Quantise the controller of a design to Qm.n and re-check the closed loop.

    Quantised are the matrices the controller runs with: ``K`` and ``L`` (all kinds) and, for a
    discrete design, the estimator's ``A_d``, ``B_d``, ``C_d``; continuous models stay in floating
    point (a continuous compensator has to be discretised for firmware anyway). The closed loop is
    formed with the exact plant and the quantised controller (:func:`closed_loop_check`).

    Scaling (see the module docstring): signal exponents ``e_x, e_u, e_y`` from a log-domain
    balancing of ``K`` and ``L``; per matrix ``s_M`` with ``max|M~| 2^-s_M`` in (1/2, 1];
    ``M[i, j] = q[i, j] 2^(s_M - n) 2^(e_r[i] - e_c[j])``.

    Parameters
    ----------
    design : GainDesign or anything :func:`as_gain_design` accepts
    q_format : str or QFormat
        e.g. ``"Q3.28"``.

    Returns
    -------
    FixedPointGains
        With ``report``: ``q_format``, ``scaling`` (formula), the exponents, per-matrix errors
        (``max_abs_error`` in the entry's SI unit, ``max_rel_error`` relative to the full scale
        ``2^(s_M) 2^(e_r - e_c)``, at most ``2^-(n+1)``, ``max_rel_error_entrywise``,
        ``norm_rel_error`` of the dimensionless matrix, entries rounded to zero), overall
        ``max_rel_error``, and ``closed_loop`` {``exact``, ``quantised``} with ``stable``.
    """
    g = as_gain_design(design)
    q = parse_q_format(q_format)
    exponents = _balance_exponents(g)
    names = ["K", "L"] + (["A_d", "B_d", "C_d"] if g.is_discrete else [])
    integers, mexp, values, stats = {}, {}, {}, {}
    for name in names:
        value = getattr(g, name)
        row, _, col, _, _, _ = _MATRICES[name]
        unit_scale = np.ldexp(1.0, exponents[row][:, None] - exponents[col][None, :])
        ints, s = _quantise_matrix(value, unit_scale, q)
        quant = np.ldexp(ints.astype(float), s - q.frac_bits) * unit_scale
        integers[name], mexp[name], values[name] = ints, s, quant
        stats[name] = _error_stats(name, value, quant, unit_scale, s, q, _entry_units(g, name))
    exact = closed_loop_check(g)
    quantised = closed_loop_check(g, values)
    report = {
        "q_format": str(q), "int_bits": q.int_bits, "frac_bits": q.frac_bits, "word_bits": q.word_bits,
        "c_type": q.c_type,
        "scaling": ("M[i, j] = q[i, j] * 2^(s_M - frac_bits) * 2^(e_row[i] - e_col[j]); signals scaled as "
                    "x~ = 2^-e_state x, u~ = 2^-e_input u, y~ = 2^-e_output y (SI); max |q| <= 2^frac_bits"),
        "exponents": {k: v.tolist() for k, v in exponents.items()},
        "quantised": names,
        "matrices": stats,
        "max_rel_error": max(s["max_rel_error"] for s in stats.values()),
        "max_rel_error_entrywise": max(s["max_rel_error_entrywise"] for s in stats.values()),
        "closed_loop": {"exact": _jsonable(exact), "quantised": _jsonable(quantised)},
        "stable": quantised.get("stable"),
    }
    if exact.get("checked") and quantised.get("checked"):
        report["closed_loop"]["value_change"] = float(quantised["value"] - exact["value"])
    return FixedPointGains(q, exponents, integers, mexp, values, report)


# --------------------------------------------------------------------------------------------
# export
# --------------------------------------------------------------------------------------------

def _jsonable(value):
    return to_jsonable(value, nonfinite="string")


def _metadata(g: GainDesign, source: Mapping[str, Any]) -> dict[str, Any]:
    meta: dict[str, Any] = {
        "format": "saddlectl-gains", "format_version": FORMAT_VERSION, "kind": g.kind,
        "frame": g.frame_convention(),
        "theta_reference": {"definition": THETA_DEFINITION, "theta0_rad": g.theta0_rad,
                            "omega_rad_s": g.omega_rad_s},
        "control_law": g.control_law(),
        "omega_rad_s": g.omega_rad_s, "theta0_rad": g.theta0_rad,
        "period_s": g.period_s, "sample_rate_hz": g.sample_rate_hz,
        "estimator_form": g.estimator_form if g.is_discrete else None,
        "equilibrium_m": None if g.equilibrium_m is None else list(g.equilibrium_m),
        "state_frame": g.state_frame, "input_frame": g.input_frame, "output_frame": g.output_frame,
        "cost_unit": g.cost_unit,
        "description": g.description,
        "dimensions": {"n_state": g.n_state, "n_input": g.n_input, "n_output": g.n_output,
                       "n_samples": g.n_samples},
        "signals": {which: {"labels": list(g.signal(which)[0]), "units": list(g.signal(which)[1])}
                    for which in ("state", "input", "output")},
        "source": dict(source),
    }
    meta["arrays"] = {}
    for name, value in g.arrays().items():
        row, _, col, _, _, desc = _MATRICES[name]
        dims = (["sample"] if value.ndim == 3 else []) + [row, col]
        meta["arrays"][name] = {"dims": dims, "shape": list(value.shape), "units": g.units_of(name),
                                "description": desc}
    if g.t_grid is not None and g.kind != "continuous-lti":
        meta["arrays"]["t_grid"] = {"dims": ["sample"], "shape": [g.n_samples], "units": "s",
                                    "description": "grid / sample times over one period"}
    try:
        a_c, b_c, c_c, d_c, dt = _compensator_matrices(g)
    except ConfigError:
        meta["compensator"] = None
    else:
        meta["compensator"] = {
            "description": ("LTI compensator from y to u, dx/dt = A x + B y "
                            "(discrete: x_{k+1} = A x_k + B y_k), u = C x + D y"),
            "dt_s": dt,
            "arrays": {k: {"dims": list(_COMPENSATOR[k]), "shape": list(v.shape)}
                       for k, v in zip("ABCD", (a_c, b_c, c_c, d_c), strict=True)},
        }
    return meta


def _all_arrays(g: GainDesign) -> dict[str, np.ndarray]:
    arrays = dict(g.arrays())
    if g.kind != "continuous-lti":
        arrays["t_grid"] = g.t_grid
    try:
        comp = _compensator_matrices(g)
    except ConfigError:
        return arrays
    for key, value in zip("ABCD", comp[:4], strict=True):
        arrays["compensator_" + key] = value
    return arrays


def _write_json(path: Path, g: GainDesign, meta: dict, fxp: FixedPointGains | None) -> Path:
    doc = dict(meta)
    doc["arrays"] = {name: {**info, "data": _jsonable(getattr(g, name) if name != "t_grid" else g.t_grid)}
                     for name, info in meta["arrays"].items()}
    if meta["compensator"] is not None:
        comp = _compensator_matrices(g)
        doc["compensator"] = {**meta["compensator"],
                              "arrays": {k: {**meta["compensator"]["arrays"][k], "data": _jsonable(v)}
                                         for k, v in zip("ABCD", comp[:4], strict=True)}}
    if fxp is not None:
        doc["fixed_point"] = {**fxp.report,
                              "integers": {k: v.tolist() for k, v in fxp.integers.items()}}
    path.write_text(json.dumps(_jsonable(doc), indent=1, allow_nan=False) + "\n")
    return path


def _fixed_point_arrays(fxp: FixedPointGains) -> dict[str, np.ndarray]:
    out = {f"e_{k}": np.asarray(v, np.int32) for k, v in fxp.exponents.items()}
    for name, ints in fxp.integers.items():
        out[name + "_q"] = ints
        out[name + "_exp"] = np.int32(fxp.matrix_exponents[name])
    out["q_int_bits"] = np.int32(fxp.q_format.int_bits)
    out["q_frac_bits"] = np.int32(fxp.q_format.frac_bits)
    return out


def _write_npz(path: Path, g: GainDesign, meta: dict, fxp: FixedPointGains | None) -> Path:
    arrays: dict[str, Any] = dict(_all_arrays(g))
    arrays["metadata_json"] = np.array(json.dumps(_jsonable({**meta, "fixed_point": None if fxp is None
                                                                      else fxp.report})))
    arrays["kind"] = np.array(g.kind)
    arrays["omega_rad_s"] = np.float64(g.omega_rad_s)
    arrays["theta0_rad"] = np.float64(g.theta0_rad)
    if g.sample_rate_hz is not None:
        arrays["sample_rate_hz"] = np.float64(g.sample_rate_hz)
    if g.period_s is not None:
        arrays["period_s"] = np.float64(g.period_s)
    if fxp is not None:
        arrays.update(_fixed_point_arrays(fxp))
    tmp = path.with_name(path.stem + ".tmp.npz")
    np.savez(tmp, **arrays)
    tmp.replace(path)
    return path


def _mat_layout(value: np.ndarray) -> np.ndarray:
    """MATLAB layout: stacked (N, r, c) arrays become r x c x N (M(:, :, k+1) is sample k)."""
    value = np.asarray(value)
    return np.moveaxis(value, 0, -1) if value.ndim == 3 else value


def _write_mat(path: Path, g: GainDesign, meta: dict, fxp: FixedPointGains | None) -> Path:
    from scipy.io import savemat

    data: dict[str, Any] = {k: _mat_layout(v) for k, v in _all_arrays(g).items()}
    data["metadata_json"] = json.dumps(_jsonable({**meta, "mat_layout": "stacked arrays are rows x cols x N "
                                                  "(M(:, :, k+1) is sample k)",
                                                  "fixed_point": None if fxp is None else fxp.report}))
    data["kind"] = g.kind
    data["frame"] = g.frame_convention()
    data["omega_rad_s"] = g.omega_rad_s
    data["theta0_rad"] = g.theta0_rad
    if g.sample_rate_hz is not None:
        data["sample_rate_hz"] = g.sample_rate_hz
    if g.period_s is not None:
        data["period_s"] = g.period_s
    data["units"] = {name: info["units"] for name, info in meta["arrays"].items()}
    if fxp is not None:
        data.update({k: _mat_layout(v) for k, v in _fixed_point_arrays(fxp).items()})
    tmp = path.with_name(path.stem + ".tmp.mat")
    savemat(tmp, data, do_compression=True, oned_as="column")
    tmp.replace(path)
    return path


def _c_comment(text: str) -> str:
    return str(text).replace("*/", "* /").replace("/*", "/ *")


def _c_double(value: float) -> str:
    text = repr(float(value))
    if not math.isfinite(float(value)):
        raise SaddlectlError(f"cannot write the non-finite value {value!r} to a C header")
    if "e" not in text and "." not in text:
        text += ".0"
    return text


def _c_int(value: int, bits: int) -> str:
    value = int(value)
    if value == -(1 << (bits - 1)):
        text = f"({value + 1} - 1)"
    else:
        text = str(value)
    return f"INT64_C({text})" if bits == 64 else text


def _c_array(ctype: str, cname: str, value: np.ndarray, fmt) -> str:
    value = np.asarray(value)
    dims = "".join(f"[{d}]" for d in value.shape)

    def body(a, indent):
        if a.ndim == 1:
            return "{" + ", ".join(fmt(v) for v in a) + "}"
        inner = (",\n" + " " * (indent + 1)).join(body(sub, indent + 1) for sub in a)
        return "{" + inner + "}"

    return f"static const {ctype} {cname}{dims} SADDLECTL_UNUSED = {body(value, 0)};\n"


def _write_header(path: Path, g: GainDesign, meta: dict, fxp: FixedPointGains | None) -> Path:
    guard = "SADDLECTL_GAINS_H"
    src = meta["source"]
    lines = [
        "/* gains.h - controller and estimator of a saddlectl design, generated by saddlectl export-gains.",
        " * source: {} (study kind {}, saddlectl {}, git {}, created {})".format(
            *(_c_comment(src.get(key, "")) for key in ("results", "study_kind", "saddlectl_version",
                                                        "git_revision", "created_utc"))),
        f" * kind: {g.kind}",
        f" * frame: {_c_comment(g.frame_convention())}",
        f" * theta: {_c_comment(THETA_DEFINITION)}",
        f" * control law: {_c_comment(g.control_law())}",
        " * state: " + ", ".join(f"{lab} [{u}]" for lab, u in zip(*g.signal("state"), strict=True)),
        " * input: " + ", ".join(f"{lab} [{u}]" for lab, u in zip(*g.signal("input"), strict=True)),
        " * output: " + ", ".join(f"{lab} [{u}]" for lab, u in zip(*g.signal("output"), strict=True)),
        " * Arrays are row-major C arrays; stacked arrays have the sample index first, [k][row][col].",
        " * All values SI.",
    ]
    if fxp is not None:
        stable = fxp.report["stable"]
        verdict = "STABLE" if stable else ("NOT STABLE" if stable is False else "not checked")
        lines += [
            f" * Fixed point {fxp.q_format}: {_c_comment(fxp.report['scaling'])}.",
            f" * Quantised: {', '.join(fxp.integers)}; max relative error (to full scale) "
            f"{fxp.report['max_rel_error']:.3g}; closed loop with quantised gains "
            f"{verdict}.",
        ]
    lines += [" */", f"#ifndef {guard}", f"#define {guard}", ""]
    if fxp is not None:
        lines += ["#include <stdint.h>", ""]
    lines += ["#if defined(__GNUC__) || defined(__clang__)",
              "#define SADDLECTL_UNUSED __attribute__((unused))",
              "#else", "#define SADDLECTL_UNUSED", "#endif", ""]
    kind_macro = g.kind.upper().replace("-", "_")
    defines = [
        ("SADDLECTL_GAINS_FORMAT_VERSION", str(FORMAT_VERSION), ""),
        (f"SADDLECTL_KIND_{kind_macro}", "1", f"kind {g.kind}"),
        ("SADDLECTL_N_STATE", str(g.n_state), "state dimension n"),
        ("SADDLECTL_N_INPUT", str(g.n_input), "inputs m"),
        ("SADDLECTL_N_OUTPUT", str(g.n_output), "outputs p"),
        ("SADDLECTL_N_SAMPLES", str(g.n_samples), "samples / grid points per period (1: LTI)"),
        ("SADDLECTL_OMEGA_RAD_S", _c_double(g.omega_rad_s), "rotation rate Omega [rad/s]"),
        ("SADDLECTL_THETA0_RAD", _c_double(g.theta0_rad),
         "saddle angle at t = 0 [rad], theta = theta0 + Omega t"),
    ]
    if g.period_s is not None:
        defines.append(("SADDLECTL_PERIOD_S", _c_double(g.period_s), "period of the design [s]"))
    if g.is_discrete:
        defines += [("SADDLECTL_SAMPLE_RATE_HZ", _c_double(g.sample_rate_hz), "sample rate [Hz]"),
                    ("SADDLECTL_SAMPLE_PERIOD_S", _c_double(1.0 / g.sample_rate_hz), "sample period [s]"),
                    (f"SADDLECTL_ESTIMATOR_{g.estimator_form.upper()}", "1",
                     f"{g.estimator_form} estimator form")]
    if fxp is not None:
        qf = fxp.q_format
        defines += [("SADDLECTL_Q_INT_BITS", str(qf.int_bits), f"{qf}: integer bits"),
                    ("SADDLECTL_Q_FRAC_BITS", str(qf.frac_bits), f"{qf}: fractional bits"),
                    ]
        if fxp.report["stable"] is not None:
            defines.append(("SADDLECTL_FIXED_POINT_CLOSED_LOOP_STABLE", "1" if fxp.report["stable"] else "0",
                            "closed loop re-checked with the quantised gains"))
        for name, s in fxp.matrix_exponents.items():
            defines.append((f"SADDLECTL_{name.upper()}_EXP", str(s), f"s_M of {name}"))
    for macro, value, comment in defines:
        value = f"({value})" if value.startswith("-") else value
        lines.append(f"#define {macro} {value}" + (f"  /* {_c_comment(comment)} */" if comment else ""))
    lines.append("")
    if g.equilibrium_m is not None:
        lines.append("/* equilibrium (lab) the state is measured from [m] */")
        lines.append(_c_array("double", "saddlectl_equilibrium_m", np.array(g.equilibrium_m), _c_double))
    if fxp is not None:
        for which, exps in fxp.exponents.items():
            lines.append(f"/* e_{which}: {which} scaling exponents, {which}~ = 2^-e * {which} (SI) */")
            lines.append(_c_array("int", f"saddlectl_e_{which}", np.asarray(exps), str))
    arrays = {k: v for k, v in _all_arrays(g).items() if k not in ("W", "V", "Q", "R", "X", "P")}
    for name, value in arrays.items():
        if name == "t_grid":
            lines.append("/* t_grid: grid / sample times over one period [s] */")
            lines.append(_c_array("double", "saddlectl_t_grid", value, _c_double))
            continue
        if name.startswith("compensator_"):
            info = meta["compensator"]
            part = {"A": "state matrix", "B": "input matrix (from y)", "C": "output matrix (to u)",
                    "D": "feedthrough"}[name[-1]]
            lines.append(f"/* {name}: {part} of the {_c_comment(info['description'])}; "
                         f"dt = {info['dt_s']!r} s (0: continuous) */")
            lines.append(_c_array("double", f"saddlectl_{name}", value, _c_double))
            continue
        desc = f"/* {name}: {_c_comment(_MATRICES[name][5])}; units {_c_comment(g.units_of(name))}"
        if fxp is not None and name in fxp.integers:
            lines.append(desc + f"; {fxp.q_format} integers q, {name}[i][j] = q * 2^(SADDLECTL_{name.upper()}"
                         f"_EXP - SADDLECTL_Q_FRAC_BITS) * 2^(e_row[i] - e_col[j]) */")
            bits = fxp.q_format.word_bits
            lines.append(_c_array(fxp.q_format.c_type, f"saddlectl_{name}_q", fxp.integers[name],
                                  lambda v, b=bits: _c_int(v, b)))
        else:
            lines.append(desc + " */")
            lines.append(_c_array("double", f"saddlectl_{name}", value, _c_double))
    lines += [f"#endif /* {guard} */", ""]
    path.write_text("\n".join(lines))
    return path


_WRITERS = {"json": _write_json, "npz": _write_npz, "mat": _write_mat, "c-header": _write_header}


def export_gains(results_dir: str | Path, fmt: str, fixed_point: str | QFormat | None = None) -> list[Path]:
    """Write the design stored in ``results_dir/results.nc`` as gains for a controller.

    Parameters
    ----------
    results_dir : str or Path
        Results folder of an ``lqg`` study (``DIR/<study name>/``).
    fmt : {"json", "npz", "mat", "c-header"}
        ``gains.json`` (numbers, units, conventions, metadata), ``gains.npz`` (arrays + a
        ``metadata_json`` string), ``gains.mat`` (MATLAB; stacked arrays rows x cols x N),
        ``gains.h`` (static const arrays and ``#define``s for firmware).
    fixed_point : str or QFormat, optional
        ``"Qm.n"``: also quantise the controller (:func:`quantise_design`): the file carries the
        integers, the exponents and the report, and ``gains_fixed_point.json`` (the report:
        quantisation errors, closed loop exact vs quantised) is written too.

    Returns
    -------
    list of Path
        The files written (the gains file, then the fixed-point report if any).

    Raises
    ------
    ConfigError
        Unknown format, bad Q format, no ``results.nc``, or results without a design.
    """
    if fmt not in FORMATS:
        raise ConfigError(f"export-gains --format: got {fmt!r}, expected one of {', '.join(FORMATS)}")
    q = None if fixed_point is None else parse_q_format(fixed_point)
    results_dir = Path(results_dir)
    nc = results_dir / "results.nc"
    if not nc.is_file():
        raise ConfigError(f"{results_dir}: no results.nc here; expected the results folder of an lqg "
                          "study (DIR/<study name>/)")
    from saddlectl.io.datasets import read_dataset

    try:
        ds = read_dataset(nc)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{nc}: cannot read the results dataset ({exc.__class__.__name__})") from None
    design = design_from_dataset(ds, where=str(nc))
    source = {"results": str(nc), "study": results_dir.name, "study_kind": str(ds.attrs.get("kind", "")),
              "saddlectl_version": str(ds.attrs.get("saddlectl_version", "")),
              "git_revision": str(ds.attrs.get("git_revision", "")),
              "created_utc": str(ds.attrs.get("created_utc", ""))}
    meta = _metadata(design, source)
    fxp = None if q is None else quantise_design(design, q)
    paths = [_WRITERS[fmt](results_dir / FORMATS[fmt], design, meta, fxp)]
    if fxp is not None:
        report = {"source": source, "kind": design.kind, **fxp.report}
        path = results_dir / FIXED_POINT_REPORT
        path.write_text(json.dumps(_jsonable(report), indent=1, allow_nan=False) + "\n")
        paths.append(path)
    return paths


def read_gains(path: str | Path) -> tuple[GainDesign, dict]:
    """Read a ``gains.json``, ``gains.npz`` or ``gains.mat`` back.

    Returns
    -------
    design : GainDesign
    metadata : dict
        The metadata document (units, conventions, source, ``fixed_point`` report or None).
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such gains file")
    suffix = path.suffix.lower()
    if suffix == ".json":
        doc = json.loads(path.read_text())
        arrays = {k: np.array(v["data"], float) for k, v in doc["arrays"].items()}
        meta = {k: v for k, v in doc.items() if k != "arrays"}
        meta["arrays"] = {k: {kk: vv for kk, vv in v.items() if kk != "data"}
                          for k, v in doc["arrays"].items()}
    elif suffix == ".npz":
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["metadata_json"]))
            arrays = {k: data[k] for k in meta["arrays"]}
    elif suffix == ".mat":
        from scipy.io import loadmat

        data = loadmat(path)
        meta = json.loads(str(data["metadata_json"][0]))
        arrays = {}
        for name, info in meta["arrays"].items():
            value = np.asarray(data[name])
            if len(info["shape"]) == 3:
                value = np.moveaxis(value.reshape(info["shape"][1:] + info["shape"][:1]), -1, 0)
            arrays[name] = value.reshape(info["shape"])
    else:
        raise ConfigError(f"{path}: unknown gains file type {suffix!r}; expected .json, .npz or .mat")
    values: dict[str, Any] = {k: meta[k] for k in ("kind", "omega_rad_s", "theta0_rad", "period_s",
                                                   "sample_rate_hz", "equilibrium_m", "state_frame",
                                                   "input_frame",
                                                   "output_frame", "cost_unit", "description")}
    if meta.get("estimator_form"):
        values["estimator_form"] = meta["estimator_form"]
    for which in ("state", "input", "output"):
        values[which + "_labels"] = tuple(meta["signals"][which]["labels"])
        values[which + "_units"] = tuple(meta["signals"][which]["units"])
    values.update(arrays)
    return as_gain_design(values), meta
