"""The controller design model: one storable, exportable form of every LQG design (all SI).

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

Units of the matrix entries are derived from the row and column signal units with the pint registry
of :mod:`saddlectl.config.units` and written by :func:`format_unit` (``"N*s/m"``, ``"1/s^2"``,
``"m/(N*s)"``). The closed-loop and consistency checks are in :mod:`saddlectl.control.design_check`;
storage in datasets, fixed point and the gain files are in :mod:`saddlectl.io`.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, NamedTuple

import numpy as np
import pint
from pint.util import to_units_container

from saddlectl.config.units import unit_registry
from saddlectl.control.delay import DelayedLqgDesign
from saddlectl.control.fixed_point_controller import FixedPointLqg
from saddlectl.control.sampled import SampledLqgDesign
from saddlectl.errors import ConfigError, show_value
from saddlectl.frames import FRAMES

__all__ = [
    "ESTIMATOR_FORMS",
    "KINDS",
    "THETA_DEFINITION",
    "CompensatorMatrices",
    "GainDesign",
    "MatrixInfo",
    "as_gain_design",
    "format_unit",
    "lti_compensator",
]

#: the kinds of design (``GainDesign.kind``)
KINDS = ("continuous-lti", "continuous-periodic", "discrete-periodic")
#: the forms of a discrete estimator: one-step predictor or current estimator
ESTIMATOR_FORMS = ("predictor", "current")

#: the definition of the saddle angle theta stated in every export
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


class MatrixInfo(NamedTuple):
    """Signals a matrix of a :class:`GainDesign` maps between (``col`` to ``row``: "state", "input" or
    "output") and a one-line ``description``."""

    row: str
    col: str
    description: str


@dataclass(frozen=True, eq=False)
class CompensatorMatrices:
    """The LTI output-feedback compensator from y to u of a design.

    ``dx/dt = A x + B y`` (discrete, ``dt_s > 0``: ``x_{k+1} = A x_k + B y_k``), ``u = C x + D y``.

    Attributes
    ----------
    A : ndarray, shape (n, n)
        State matrix [state unit per state unit, per s if continuous].
    B : ndarray, shape (n, p)
        Input matrix, from the measurement y [state unit per output unit, per s if continuous].
    C : ndarray, shape (m, n)
        Output matrix, to the input u [input unit per state unit].
    D : ndarray, shape (m, p)
        Feedthrough [input unit per output unit].
    dt_s : float
        Sample period [s]; 0 for a continuous compensator.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt_s: float
    #: one-line statement of the equations
    DESCRIPTION: ClassVar[str] = ("LTI compensator from y to u, dx/dt = A x + B y "
                                  "(discrete: x_{k+1} = A x_k + B y_k), u = C x + D y")
    #: (row signal, column signal) of each matrix
    SIGNALS: ClassVar[dict[str, tuple[str, str]]] = {
        "A": ("state", "state"), "B": ("state", "output"), "C": ("input", "state"),
        "D": ("input", "output")}

    def arrays(self) -> dict[str, np.ndarray]:
        """``{"A": A, "B": B, "C": C, "D": D}``."""
        return {"A": self.A, "B": self.B, "C": self.C, "D": self.D}


# ---------------------------------------------------------------------------- the design object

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
    #: definition of the saddle angle theta the design refers to
    theta_definition: ClassVar[str] = THETA_DEFINITION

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
        """True for a ``"discrete-periodic"`` design (sampled gains), False for a continuous one."""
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

    def entry_units(self, name: str) -> np.ndarray:
        """(rows, cols) object array of the SI unit string of every entry of matrix ``name``."""
        return _entry_units(self, name)

    @staticmethod
    def matrix_info(name: str) -> MatrixInfo:
        """Row and column signals and description of the matrix ``name`` (``"K"``, ``"A_d"``, ...)."""
        try:
            row, _, col, _, _, description = _MATRICES[name]
        except KeyError:
            raise ConfigError(f"design: unknown matrix {name!r}; expected one of "
                              f"{', '.join(_ARRAY_ORDER)}") from None
        return MatrixInfo(row, col, description)

    def compensator(self) -> CompensatorMatrices:
        """The LTI compensator from y to u (see :func:`lti_compensator`).

        Raises
        ------
        ConfigError
            For a design whose compensator is time varying (periodic with N > 1 samples).
        """
        return _compensator_matrices(self)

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
            raise ConfigError(f"design.{attr}: got {show_value(getattr(g, attr))}, expected "
                              "'rotating' or 'lab'")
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
            raise ConfigError(f"design.sample_rate_hz: got {show_value(rate)}, expected > 0 Hz")
        put("sample_rate_hz", rate)
        counts = set(stacks.values())
        if len(counts) > 1:
            raise ConfigError(f"design: the sample axes differ in length: {stacks}")
        n_samples = counts.pop() if counts else 1
        if g.t_grid is None:
            put("t_grid", np.arange(n_samples) / rate)
        period = n_samples / rate
        if g.period_s is not None and not math.isclose(float(g.period_s), period, rel_tol=1e-9):
            raise ConfigError(f"design.period_s: got {show_value(g.period_s)} s, but N / sample_rate_hz "
                              f"= {show_value(period)} s")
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
        raise ConfigError(f"design.period_s: got {show_value(period)} s, expected > 0 and longer than "
                          "the span "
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
        raise ConfigError(f"design.{name}: expected a finite number, got {show_value(value)}") from None
    if not math.isfinite(out):
        raise ConfigError(f"design.{name}: expected a finite number, got {show_value(value)}")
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
    design : GainDesign, LqgDesign, SampledLqgDesign, DelayedLqgDesign, Mapping or object
        A SampledLqgDesign gives its periodic gains, plant and weights, a DelayedLqgDesign of 0
        or 1 sample of latency those of its base design (filter or predictor form; 2 samples or
        more, and a FixedPointLqg, are refused); mappings must use the field names of
        :class:`GainDesign` (unknown keys are an error); other objects are read attribute by
        attribute (missing or callable attributes are skipped), so
        :class:`saddlectl.control.lqg.LqgDesign` and designs with attributes ``K``, ``L``,
        ``A_d``, ``B_d``, ``C_d``, ``sample_rate_hz``, ... fit directly.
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
        Unknown keys, missing or inconsistent arrays (the message names the field), a latency
        of 2 samples or more, a FixedPointLqg.
    """
    if isinstance(design, GainDesign):
        values = design.to_dict()
    elif isinstance(design, SampledLqgDesign | DelayedLqgDesign):
        values = _sampled_design_values(design)
    elif isinstance(design, FixedPointLqg):
        raise ConfigError("design: got a FixedPointLqg (integer words), expected its float .design")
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


def _sampled_design_values(sampled: SampledLqgDesign | DelayedLqgDesign) -> dict[str, Any]:
    """Fields of a :class:`saddlectl.control.sampled.SampledLqgDesign` (lab frame, periodic), or of
    the base design of a DelayedLqgDesign, with its latency: 0 (filter form) exports the
    measurement-update gains M_k as ``L`` (``estimator_form = "current"``), 1 the predictor gains
    L_k = A_d M_k (``"predictor"``); K_k, M_k, L_k are the same in both forms. The cost weights are
    per sample (Q_k h, R h): ``cost_unit`` is J s."""
    design = sampled.base if isinstance(sampled, DelayedLqgDesign) else sampled
    if design.kind not in ("periodic", "lti"):
        raise ConfigError(f"design: a sampled {design.kind} design is not periodic; "
                          "only periodic and LTI sampled designs can be stored and exported")
    plant = design.plant
    delay = int(sampled.delay_samples)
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


# ---------------------------------------------------------------------------- units (pint)

#: order of the symbols in a formatted unit (others follow in the order they appear)
_UNIT_ORDER = ("J", "W", "N", "kg", "m", "s", "rad", "Hz", "K", "A", "V")


@functools.cache
def _unit(text: str) -> pint.Unit:
    return unit_registry().parse_units(text.strip() or "1")


def _parse_unit(text: str, where: str) -> pint.Unit:
    try:
        return _unit(str(text))
    except Exception as exc:  # pint raises many kinds of errors for bad strings
        raise ConfigError(f"{where}: cannot parse the unit {text!r} ({exc.__class__.__name__}); expected "
                          "unit symbols joined by * and /, with powers as ^n (e.g. 'N*s/m', 'm^2/s')"
                          ) from None


def format_unit(unit: pint.Unit | str) -> str:
    """Write a unit the way datasets and gain files show it.

    Symbols (``N``, ``m``, ``s``, ...) in the order J, W, N, kg, m, s, rad, Hz, K, A, V (others
    after them, in order of appearance), ``*`` between factors, powers as ``^n`` and at most one
    ``/``: ``"N*s/m"``, ``"1/s^2"``, ``"m^2*s"``, ``"m/(N*s^2)"``, ``"1"`` (dimensionless).
    Pint's own compact format differs (``m**2*s``, ``m/N/s**2``, ``""``).

    Parameters
    ----------
    unit : pint.Unit or str
        A unit of the registry :func:`saddlectl.config.units.unit_registry` or a string it parses.

    Returns
    -------
    str
    """
    if isinstance(unit, str):
        unit = _parse_unit(unit, "unit")
    ureg = unit_registry()
    powers: dict[str, float] = {}
    for name, power in to_units_container(unit).items():
        symbol = ureg.get_symbol(name)
        powers[symbol] = powers.get(symbol, 0) + power
    rank = {symbol: i for i, symbol in enumerate(_UNIT_ORDER)}
    items = sorted(((k, v) for k, v in powers.items() if v), key=lambda kv: rank.get(kv[0], len(rank)))

    def fmt(symbol, power):
        power = int(power) if float(power).is_integer() else power
        return symbol if power == 1 else f"{symbol}^{power}"

    num = "*".join(fmt(k, v) for k, v in items if v > 0) or "1"
    den = [fmt(k, -v) for k, v in items if v < 0]
    if not den:
        return num
    return f"{num}/{den[0]}" if len(den) == 1 else f"{num}/({'*'.join(den)})"


@functools.cache
def _entry_unit(row: str, row_power: int, col: str, col_power: int, extra: str) -> str:
    unit = (_parse_unit(row, "units") ** row_power * _parse_unit(col, "units") ** col_power
            * _parse_unit(extra, "units"))
    return format_unit(unit)


def _entry_units(g: GainDesign, name: str) -> np.ndarray:
    """(rows, cols) array of the unit string of every entry of matrix ``name``."""
    row, rp, col, cp, extra, _ = _MATRICES[name]
    discrete = g.is_discrete
    extra = {"@t": "" if discrete else "1/s", "@T": "" if discrete else "s", "@cost": g.cost_unit,
             "@costT": g.cost_unit if discrete else g.cost_unit + " * s"}.get(extra, extra)
    rows, cols = g.signal(row)[1], g.signal(col)[1]
    out = np.empty((len(rows), len(cols)), dtype=object)
    for i, ru in enumerate(rows):
        for j, cu in enumerate(cols):
            out[i, j] = _entry_unit(ru, rp, cu, cp, extra or "1")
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


# ---------------------------------------------------------------------------- compensator

def _compensator_matrices(g: GainDesign) -> CompensatorMatrices:
    k, ell = g.K, g.L
    if g.kind == "continuous-lti":
        a_c = g.A - g.B @ k - ell @ g.C
        return CompensatorMatrices(a_c, ell.copy(), -k, np.zeros((k.shape[0], ell.shape[1])), 0.0)
    if g.is_discrete and g.n_samples == 1:
        a, b, c = (g.stacked(x)[0] for x in ("A_d", "B_d", "C_d"))
        k, ell = g.stacked("K")[0], g.stacked("L")[0]
        dt = 1.0 / g.sample_rate_hz
        if g.estimator_form == "predictor":
            return CompensatorMatrices(a - b @ k - ell @ c, ell, -k, np.zeros((k.shape[0], ell.shape[1])), dt)
        n = a.shape[0]
        a_k = a - b @ k
        return CompensatorMatrices(a_k @ (np.eye(n) - ell @ c), a_k @ ell, -k @ (np.eye(n) - ell @ c),
                                   -k @ ell, dt)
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
    comp = g.compensator()
    clean = lambda s: re.sub(r"\W", "_", s.replace("'", "p"))  # noqa: E731
    return control.ss(comp.A, comp.B, comp.C, comp.D, comp.dt_s,
                      inputs=[clean(s) for s in g.output_labels],
                      outputs=[clean(s) for s in g.input_labels],
                      states=["xhat_" + clean(s) for s in g.state_labels], name="saddlectl_compensator")

