"""Rotation protocols Omega(t) on [0, T] for state expansion, their constraints and AOM waveforms.

A protocol is piecewise linear in Omega (knots ``times_s``, ``omega_rad_s``): slew-limited
switches, smooth ramps from the optimal-control solver (piecewise-constant dOmega/dt) and linear
ramps are all of this form. The protocol holds them as a piecewise-linear
:class:`~saddlectl.drive.Drive` (:attr:`Protocol.drive`), which gives Omega(t) and its exact
quadratic integral theta(t), and which the simulator and the Floquet tools take as it is.

AOM waveform. The saddle is LG00 + a (LG0,+2 + LG0,-2). Shifting the optical frequency of the
l = +-2 components by delta_+-2 relative to the Gaussian multiplies them by exp(-2 pi i delta t);
the pattern depends on the angle only through exp(+-2 i (phi - theta)), so it is rotated by theta
when the accumulated phase of the l = +2 component is 2 theta and that of l = -2 is -2 theta:
delta_+-2(t) = +-2 Omega(t) / (2 pi) = +-Omega(t) / pi
(:func:`saddlectl.physics.field.frequency_shift_for_rotation`). The exported waveform gives the
shifts and the phases +-2 theta(t) (the phase a DDS must accumulate, so that the final orientation
is exact even when the shift is resampled).

Release. A protocol may switch the trapping light off at ``light_off_s`` (t_off): from then on
there is no optical force and no photon-recoil noise, only gas damping and gas noise (free
flight). The drive carries it as its light-off time (``Drive.power_off_s``, power factor 0
for t >= t_off), so the simulator runs the release as it is, and
:meth:`~saddlectl.linear.gaussian.LinearGaussianModel.propagate` predicts it; the waveform has
a ``power_scale`` column (the AOM amplitude of all beam components: 1, then 0 from t_off).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from saddlectl.checks import finite_array, positive_number
from saddlectl.drive import Drive
from saddlectl.errors import ConfigError, show_value
from saddlectl.physics.field import frequency_shift_for_rotation

#: relative tolerance of the constraint checks (knot values come from floating-point solvers)
CHECK_RTOL = 1e-9
#: the waveform's last light-on sample precedes the light-off time by this fraction of a sample
#: period (a step, resolved by the 15 significant digits of the CSV times)
STEP_FRACTION = 1e-3


@dataclass(frozen=True, eq=False)
class Protocol:
    """A rotation protocol: piecewise-linear Omega(t) [rad/s] on [0, T] with its constraints.

    Construction refuses (:class:`ConfigError`) knots that are not finite, times that do not start
    at 0 and increase, bounds ``omega_max_rad_s`` and ``slew_limit_rad_s2`` that are not finite and
    > 0, and knots outside the protocol's own range 0 <= Omega <= ``omega_max_rad_s`` (within
    :data:`CHECK_RTOL` of the bound); the constraints between knots and windows (slew rate,
    feedback windows, light-off time) are reported by :meth:`violations` and :meth:`check`.

    Attributes
    ----------
    times_s : ndarray (k,)
        Knot times [s], strictly increasing, from 0 to T.
    omega_rad_s : ndarray (k,)
        Omega at the knots [rad/s]; linear in between.
    omega_max_rad_s : float
        Upper bound of Omega [rad/s] (the lower bound is 0).
    slew_limit_rad_s2 : float
        Bound on |dOmega/dt| [rad/s^2] (AOM frequency ramp rate times pi).
    theta0_rad : float
        Saddle angle at t = 0 [rad].
    feedback_windows_s : tuple of (start, stop)
        Intervals [s] in which feedback forces may act.
    force_limit_N : float, optional
        Bound on each lab component of the feedback force [N].
    label : str
        Short description (method and parameters).
    light_off_s : float, optional
        Light-off (release) time t_off [s]: no optical force and no recoil from then on (power
        factor 0); None keeps the light on. Admissible within [0, T] (:meth:`violations`).
    """

    times_s: np.ndarray
    omega_rad_s: np.ndarray
    omega_max_rad_s: float
    slew_limit_rad_s2: float
    theta0_rad: float = 0.0
    feedback_windows_s: tuple[tuple[float, float], ...] = ()
    force_limit_N: float | None = None
    label: str = ""
    light_off_s: float | None = None
    _drive: Drive = field(init=False, repr=False)

    def __post_init__(self):
        ts = finite_array("protocol times_s", self.times_s, unit="s")
        ws = finite_array("protocol omega_rad_s", self.omega_rad_s, unit="rad/s")
        object.__setattr__(self, "times_s", ts)
        object.__setattr__(self, "omega_rad_s", ws)
        object.__setattr__(self, "feedback_windows_s",
                           tuple((float(a), float(b)) for a, b in self.feedback_windows_s))
        if ts.ndim != 1 or ts.size < 2 or ts.shape != ws.shape:
            raise ConfigError(f"protocol: times and omega need equal 1-D lengths >= 2, got "
                              f"{ts.shape} and {ws.shape}")
        if ts[0] != 0.0 or np.any(np.diff(ts) <= 0):
            raise ConfigError("protocol: knot times must start at 0 and increase strictly")
        top = positive_number("protocol omega_max_rad_s", self.omega_max_rad_s, unit="rad/s")
        object.__setattr__(self, "omega_max_rad_s", top)
        object.__setattr__(self, "slew_limit_rad_s2", positive_number(
            "protocol slew_limit_rad_s2", self.slew_limit_rad_s2, unit="rad/s^2"))
        tol = CHECK_RTOL * top
        if ws.min() < -tol or ws.max() > top + tol:
            worst = int(np.argmax(ws) if ws.max() > top + tol else np.argmin(ws))
            raise ConfigError(f"protocol omega_rad_s: got {ws[worst]:.6g} rad/s at t = "
                              f"{ts[worst]:.6g} s, outside [0, omega_max_rad_s] = [0, {top:.6g}] "
                              "rad/s; expected Omega within the protocol's own bounds")
        off = self.light_off_s
        if off is not None:
            if isinstance(off, bool) or not isinstance(off, int | float | np.floating | np.integer) \
                    or not math.isfinite(off):
                raise ConfigError(f"protocol light_off_s: got {show_value(off)}, expected a finite "
                                  f"time in [0, T] = [0, {ts[-1]:.6g}] s (or None: light on)")
            off = float(off)
            object.__setattr__(self, "light_off_s", off)
        # a light-off before t = 0 (reported by violations) is the light off throughout
        object.__setattr__(self, "_drive", Drive.piecewise_linear(
            ts, ws, theta0_rad=self.theta0_rad, power_off_s=None if off is None else max(off, 0.0)))

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_slopes(cls, omega0_rad_s: float, slopes_rad_s2: Sequence[float], duration_s: float,
                    **kwargs) -> Protocol:
        """Omega from ``omega0`` with piecewise-constant dOmega/dt on equal intervals of [0, T]."""
        slopes = np.asarray(slopes_rad_s2, float)
        ts = np.linspace(0.0, duration_s, slopes.size + 1)
        ws = omega0_rad_s + np.concatenate([[0.0], np.cumsum(slopes * np.diff(ts))])
        return cls(ts, ws, **kwargs)

    @classmethod
    def switching(cls, levels_rad_s: Sequence[float], dwell_s: Sequence[float],
                  slew_limit_rad_s2: float, **kwargs) -> Protocol:
        """Bang-bang sequence: dwell at each level, switch between levels at the slew limit.

        Parameters
        ----------
        levels_rad_s : sequence of k floats
            Omega levels [rad/s], visited in order.
        dwell_s : sequence of k floats
            Time [s] spent at each level (>= 0); the switches of duration |dOmega| / slew come
            in between, so T = sum(dwell) + sum(|dOmega|) / slew.
        """
        levels = np.asarray(levels_rad_s, float)
        dwell = np.asarray(dwell_s, float)
        if levels.shape != dwell.shape or levels.size < 1:
            raise ConfigError(f"switching protocol: {levels.size} levels need as many dwell times, "
                              f"got {dwell.size}")
        if np.any(dwell < 0):
            raise ConfigError(f"switching protocol: dwell times must be >= 0, got {dwell.tolist()}")
        ts, ws = [0.0], [levels[0]]
        for i, level in enumerate(levels):
            if i > 0:
                ts.append(ts[-1] + abs(level - levels[i - 1]) / slew_limit_rad_s2)
                ws.append(level)
            ts.append(ts[-1] + dwell[i])
            ws.append(level)
        ts, ws = np.array(ts), np.array(ws)
        keep = np.concatenate([[True], np.diff(ts) > 0])  # zero-length pieces
        return cls(ts[keep], ws[keep], slew_limit_rad_s2=slew_limit_rad_s2, **kwargs)

    @classmethod
    def from_record(cls, record: dict) -> Protocol:
        """The protocol of an :meth:`as_record` mapping (e.g. a task's result, read back)."""
        return cls(**record)

    def as_record(self) -> dict:
        """The protocol's fields as plain values (arrays, numbers, strings; JSON-able with the
        checkpoint's lossless codec), so that a task can return it; :meth:`from_record` rebuilds it."""
        return {"times_s": self.times_s, "omega_rad_s": self.omega_rad_s,
                "omega_max_rad_s": self.omega_max_rad_s, "slew_limit_rad_s2": self.slew_limit_rad_s2,
                "theta0_rad": self.theta0_rad,
                "feedback_windows_s": [list(w) for w in self.feedback_windows_s],
                "force_limit_N": self.force_limit_N, "label": self.label, "light_off_s": self.light_off_s}

    # ------------------------------------------------------------------ evaluation
    @property
    def duration_s(self) -> float:
        """T [s]."""
        return float(self.times_s[-1])

    @property
    def drive(self) -> Drive:
        """The piecewise-linear :class:`~saddlectl.drive.Drive` of the knots (Omega constant beyond them).

        Its light-off time ``power_off_s`` is :attr:`light_off_s`.
        """
        return self._drive

    @property
    def schedule(self) -> Drive:
        """The drive the simulator takes (:attr:`drive`, under the simulator's name)."""
        return self._drive

    def omega(self, t) -> np.ndarray:
        """Omega(t) [rad/s] at times ``t`` [s]."""
        return self._drive.omega(t)

    def theta(self, t) -> np.ndarray:
        """theta(t) [rad] at times ``t`` [s], the exact integral of Omega (plus theta0)."""
        return self._drive.theta(t)

    def power_scale(self, t) -> np.ndarray:
        """Power factor (dimensionless) at times ``t`` [s]: 1, and 0 from :attr:`light_off_s` on."""
        return self._drive.power_scale(t)

    @property
    def slopes_rad_s2(self) -> np.ndarray:
        """dOmega/dt on each knot interval [rad/s^2]."""
        return np.diff(self.omega_rad_s) / np.diff(self.times_s)

    @property
    def max_abs_domega_dt(self) -> float:
        """max |dOmega/dt| [rad/s^2] over the protocol."""
        return float(np.max(np.abs(self.slopes_rad_s2)))

    @property
    def final_theta_rad(self) -> float:
        """theta(T) [rad]; the saddle stays at this angle once Omega = 0."""
        return float(self.theta(self.duration_s))

    def light_on(self) -> Protocol:
        """The same knots with the light on to T (label ``"<label>, light on"``, without the
        light-off time it named)."""
        return dataclasses.replace(self, light_off_s=None,
                                   label=f"{self.label.split(', light off')[0]}, light on")

    @property
    def stop_time_s(self) -> float:
        """The time [s] the rotation reaches 0 for good: the knot after the last one with Omega > 0
        (0 when Omega is 0 throughout)."""
        moving = np.nonzero(self.omega_rad_s > 0)[0]
        if not moving.size:
            return 0.0
        return float(self.times_s[min(moving[-1] + 1, self.times_s.size - 1)])

    def feedback_on(self, t) -> np.ndarray:
        """True where t [s] lies in a feedback window."""
        t = np.asarray(t, float)
        on = np.zeros(t.shape, bool)
        for start, stop in self.feedback_windows_s:
            on |= (t >= start) & (t < stop)
        return on

    def violations(self) -> list[str]:
        """Human-readable constraint violations (empty when the protocol is admissible)."""
        out = []
        if self.max_abs_domega_dt > self.slew_limit_rad_s2 * (1 + CHECK_RTOL):
            out.append(f"|dOmega/dt| reaches {self.max_abs_domega_dt:.6g} rad/s^2 > slew limit "
                       f"{self.slew_limit_rad_s2:.6g}")
        for start, stop in self.feedback_windows_s:
            if not 0.0 <= start < stop <= self.duration_s * (1 + CHECK_RTOL):
                out.append(f"feedback window ({start:.6g}, {stop:.6g}) s is not inside [0, T]")
        off = self.light_off_s
        if off is not None and not 0.0 <= off <= self.duration_s * (1 + CHECK_RTOL):
            out.append(f"light-off time light_off_s = {off:.6g} s is not inside [0, T] = "
                       f"[0, {self.duration_s:.6g}] s")
        return out

    def check(self) -> Protocol:
        """Raise :class:`ConfigError` naming the first violated constraint; return self."""
        bad = self.violations()
        if bad:
            raise ConfigError(f"protocol {self.label or ''}: {bad[0]}".replace("  ", " "))
        return self

    # ------------------------------------------------------------------ AOM waveform
    def waveform(self, sample_rate_hz: float) -> dict[str, np.ndarray]:
        """The protocol sampled for an AOM/DDS driver.

        Returns
        -------
        dict of ndarray
            ``time_s``; ``omega_rad_s``; ``theta_rad``; ``shift_l_plus2_hz`` and
            ``shift_l_minus2_hz``, the optical frequency shifts of the l = +2 and l = -2 components
            relative to the Gaussian (+-Omega/pi) [Hz]; ``phase_l_plus2_rad`` and
            ``phase_l_minus2_rad`` (+-2 theta) [rad]; ``feedback_on`` (0/1); ``power_scale``, the
            AOM amplitude of all beam components (1 while the light is on, 0 from
            :attr:`light_off_s` on). The knots are included so that the piecewise-linear shift is
            reproduced exactly by linear interpolation; with a light-off time t_off > 0 so are
            t_off (power 0) and t_off - :data:`STEP_FRACTION` / ``sample_rate_hz`` (power 1),
            the step of the switch-off.
        """
        if sample_rate_hz <= 0:
            raise ConfigError(f"sample_rate_hz: got {sample_rate_hz!r}, expected a positive rate")
        n = max(2, math.ceil(self.duration_s * sample_rate_hz) + 1)
        t = np.union1d(np.linspace(0.0, self.duration_s, n), self.times_s)
        off = self.light_off_s
        if off is not None and 0.0 < off <= self.duration_s:
            t = np.union1d(t, [max(off - STEP_FRACTION / sample_rate_hz, 0.0), off])
        omega = self.omega(t)
        theta = self.theta(t)
        return {
            "time_s": t,
            "omega_rad_s": omega,
            "theta_rad": theta,
            "shift_l_plus2_hz": frequency_shift_for_rotation(2, omega),
            "shift_l_minus2_hz": frequency_shift_for_rotation(-2, omega),
            "phase_l_plus2_rad": 2.0 * theta,
            "phase_l_minus2_rad": -2.0 * theta,
            "feedback_on": self.feedback_on(t).astype(int),
            "power_scale": self.power_scale(t),
        }

    def waveform_metadata(self) -> dict[str, float]:
        """Constraint figures written next to the waveform (SI; NaN force limit and light-off time
        [s] when none)."""
        return {"slew_limit_rad_s2": self.slew_limit_rad_s2, "omega_max_rad_s": self.omega_max_rad_s,
                "max_abs_domega_dt": self.max_abs_domega_dt, "final_theta_rad": self.final_theta_rad,
                "force_limit_N": np.nan if self.force_limit_N is None else self.force_limit_N,
                "light_off_s": np.nan if self.light_off_s is None else self.light_off_s}

    def export_waveform(self, path: str | Path, sample_rate_hz: float = 100e6,
                        fmt: str | None = None) -> Path:
        """Write :meth:`waveform` to ``path`` (CSV or NPZ).

        A convenience for :func:`saddlectl.io.waveforms.write_waveform` (the writer lives in ``io``).
        """
        from saddlectl.io.waveforms import write_waveform

        return write_waveform(self, path, sample_rate_hz=sample_rate_hz, fmt=fmt)

