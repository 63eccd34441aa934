"""A bit-true integer implementation of the exported periodic LQG (what the FPGA computes).

The controller of a :class:`~saddlectl.control.delay.DelayedLqgDesign` per phase i = k mod N is
v = C_c s + D_c y, s+ = A_c s + B_c y (SI). In firmware every signal is an integer word with a
least-significant-bit weight (LSB, SI per count):

* ADC word y (``adc_bits``, signed): y_count = sat(round(y_m / lsb_y)), lsb_y chosen so that the
  predicted rms of the measured motion spans ``motion_bits`` bits (2^motion_bits counts), unless
  given; a warning when the given LSB leaves fewer bits;
* state word s (``state_bits``, signed): each estimate with LSB rms / 2^(motion_bits + guard_bits)
  (its predicted rms [m, m/s]), the buffered commands with the DAC LSB [N];
* DAC word v (``dac_bits``, signed): LSB lsb_v chosen as lsb_y (rms command over 2^motion_bits);
* coefficients: per phase the two matrices G_s = [A_c B_c] and G_v = [C_c D_c] in counts per count,
  G~ = diag(1/lsb_out) G diag(lsb_in), each (one exponent for all phases) stored as signed
  Qm.n words ``q = round(G~ 2^f)`` with f = n - ceil(log2 max|G~|) (so the m integer bits are
  headroom, as :mod:`saddlectl.io.fixed_point` does for the gains);
* accumulator (``accumulator_bits``, 64): sum_j q_ij w_j exactly in integers (refused when
  coefficient bits + word bits + log2(terms) do not fit), then shifted right by f with
  ``rounding`` ("half-away": round half away from zero; "convergent": round half to even) and
  saturated to the output word (state or DAC).

Arithmetic is numpy int64 throughout (``step_counts``), identical to the C reference
(:mod:`saddlectl.io.c_lqg_export`), so test vectors computed here are reproduced bit for bit.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from saddlectl.checks import count, positive_number
from saddlectl.control.delay import closed_loop_state_space, periodic_covariance
from saddlectl.errors import ConfigError, ConfigWarning, SolverError

__all__ = ["FixedPointCheck", "FixedPointController", "FixedPointLqg", "check_fixed_point",
           "fixed_point_lqg", "round_shift"]

ROUNDING = ("half-away", "convergent")


def round_shift(acc: np.ndarray, shift: int, rounding: str) -> np.ndarray:
    """acc / 2^shift rounded to an integer (int64; ``shift`` >= 1).

    ``"half-away"``: ties away from zero; ``"convergent"``: ties to even.
    """
    acc = np.asarray(acc, np.int64)
    half = np.int64(1) << np.int64(shift - 1)
    mag = np.abs(acc)
    q = (mag + half) >> np.int64(shift)
    if rounding == "convergent":
        tie = (mag & ((np.int64(1) << np.int64(shift)) - 1)) == half
        q = np.where(tie & (q & 1).astype(bool), q - 1, q)
    return np.where(acc < 0, -q, q)


def _saturate(value: np.ndarray, bits: int) -> tuple[np.ndarray, int]:
    hi = (1 << (bits - 1)) - 1
    n = int(np.count_nonzero((value > hi) | (value < -hi)))
    return np.clip(value, -hi, hi), n


@dataclass(frozen=True, eq=False)
class FixedPointLqg:
    """The integer controller: words, LSBs and coefficient tables (module docstring).

    Attributes
    ----------
    design : DelayedLqgDesign
        The float design it implements.
    int_bits, frac_bits : int
        Coefficient format Qm.n (1 + m + n bits).
    adc_bits, state_bits, dac_bits, accumulator_bits : int
        Word lengths [bits, signed].
    lsb_y_m : ndarray (3,)
        ADC LSB [m/count] (lab x, y, z).
    lsb_s : ndarray (n_c,)
        State LSBs [m, m/s, N per count].
    lsb_v_N : ndarray (3,)
        DAC LSB [N/count].
    q_s, q_v : ndarray of int64 (N, n_c, n_c + 3), (N, 3, n_c + 3)
        Coefficient words of G_s = [A_c B_c] and G_v = [C_c D_c].
    shift_s, shift_v : int
        Right shifts f of the two accumulators.
    rounding : str
    motion_bits : ndarray (3,)
        log2 of the predicted rms measured motion in ADC counts, per axis.
    """

    design: object
    int_bits: int
    frac_bits: int
    adc_bits: int
    state_bits: int
    dac_bits: int
    accumulator_bits: int
    lsb_y_m: np.ndarray
    lsb_s: np.ndarray
    lsb_v_N: np.ndarray
    q_s: np.ndarray
    q_v: np.ndarray
    shift_s: int
    shift_v: int
    rounding: str
    motion_bits: np.ndarray

    @property
    def coefficient_bits(self) -> int:
        """Bits of a coefficient word, 1 + m + n."""
        return 1 + self.int_bits + self.frac_bits

    @property
    def n_phases(self) -> int:
        """Phases N of the gain tables."""
        return int(self.q_s.shape[0])

    def adc_counts(self, y_rel_m: np.ndarray) -> np.ndarray:
        """ADC words (int64, saturated) of positions relative to the equilibrium [m]."""
        c = np.rint(np.nan_to_num(np.asarray(y_rel_m, float)) / self.lsb_y_m)
        hi = (1 << (self.adc_bits - 1)) - 1
        return np.clip(c, -hi, hi).astype(np.int64)

    def step_counts(self, phase: int, state: np.ndarray, y_counts: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, int]:
        """One integer step: (DAC words, next state words, saturation events) for one phase.

        ``state`` (n, n_c) and ``y_counts`` (n, 3) are int64 words.
        """
        w = np.concatenate([state, y_counts], axis=-1).astype(np.int64)
        v, n_v = _saturate(round_shift(w @ self.q_v[phase].T, self.shift_v, self.rounding),
                           self.dac_bits)
        s, n_s = _saturate(round_shift(w @ self.q_s[phase].T, self.shift_s, self.rounding),
                           self.state_bits)
        d = self.design.delay_samples
        if d > 0:  # the buffer holds the DAC words actually sent (saturated), not the raw sum
            s[..., -3:] = v
        return v, s, n_v + n_s

    def float_matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """The quantised G_s, G_v back in SI (N, ...) (what the integer tables represent)."""
        lsb_in = np.concatenate([self.lsb_s, self.lsb_y_m])
        g_s = self.q_s * 2.0**-self.shift_s * self.lsb_s[None, :, None] / lsb_in[None, None, :]
        g_v = self.q_v * 2.0**-self.shift_v * self.lsb_v_N[None, :, None] / lsb_in[None, None, :]
        return g_s, g_v

    def make_controller(self, n_particles: int, *, initial_estimate=None) -> FixedPointController:
        """The :class:`FixedPointController` running these tables (for ``simulate_designs``)."""
        return FixedPointController(self, n_particles, initial_state=initial_estimate)

    # what simulate_designs reads: the float design's plant, phases and prediction
    @property
    def plant(self):
        """The float design's sampled plant."""
        return self.design.plant

    @property
    def delay_samples(self) -> int:
        """Loop latency [samples] of the design."""
        return self.design.delay_samples

    @property
    def n_gains(self) -> int:
        """Phases N (as :attr:`n_phases`)."""
        return self.n_phases

    @property
    def periodic(self) -> bool:
        """Always True."""
        return True

    @property
    def state_covariance(self) -> np.ndarray:
        """The float design's predicted state covariance (N, 6, 6)."""
        return self.design.state_covariance

    def energy(self, model):
        """The float design's predicted energies."""
        return self.design.energy(model)

    def stationary_initial_states(self, rng: np.random.Generator, n_particles: int):
        """The float design's initial draw (:meth:`DelayedLqgDesign.stationary_initial_states`)."""
        return self.design.stationary_initial_states(rng, n_particles)


@dataclass(frozen=True)
class FixedPointCheck:
    """Result of :func:`check_fixed_point`: the quantised closed loop against the float design.

    Attributes
    ----------
    float_occupations, fixed_occupations : ndarray (3,)
        Predicted normal-mode occupations [1] of the float design and of the integer controller
        (its quantised coefficients, with white rounding noise of variance LSB^2 / 12 at the ADC,
        at every state word and at the DAC).
    relative_difference : float
        max_i |fixed_i / float_i - 1|.
    tolerance : float
        The relative tolerance checked.
    """

    float_occupations: np.ndarray
    fixed_occupations: np.ndarray
    relative_difference: float
    tolerance: float


def check_fixed_point(tables: FixedPointLqg, model, *, tolerance: float = 0.02) -> FixedPointCheck:
    """Predicted occupations with the integer controller against the float design.

    The quantised tables (:meth:`FixedPointLqg.float_matrices`) close the loop on the sampled
    plant; each rounding is an independent white error, uniform over one LSB (variance LSB^2/12):
    the ADC's adds to the measurement noise, the state words' to the controller state, the DAC's
    to the applied force. The stationary periodic covariance
    (``saddlectl.control.delay.periodic_covariance``) gives the occupations.

    Parameters
    ----------
    tables : FixedPointLqg
    model : TrapModel
    tolerance : float
        Largest accepted relative difference of any occupation [1].

    Returns
    -------
    FixedPointCheck

    Raises
    ------
    ConfigError
        The integer loop is unstable or its occupations differ by more than ``tolerance``: the
        message names the coefficient format and word lengths that are too short.
    """
    tolerance = positive_number("tolerance", tolerance)
    des = tables.design
    plant = des.plant
    nc = des.n_controller_state
    g_s, g_v = tables.float_matrices()
    d = des.delay_samples
    label = (f"Q{tables.int_bits}.{tables.frac_bits} coefficients with {tables.state_bits}-bit states, "
             f"{tables.adc_bits}-bit ADC, {tables.dac_bits}-bit DAC")
    f, noise = closed_loop_state_space(plant, g_s[:, :, :nc], g_s[:, :, nc:], g_v[:, :, :nc],
                                       g_v[:, :, nc:], d)
    adc = np.diag(tables.lsb_y_m**2 / 12)
    # ADC rounding: through the controller's y inputs (and for d = 0 the feedthrough to the force)
    gy = np.zeros((f.shape[0], 6 + nc, 3))
    gy[:, 6:] = g_s[:, :, nc:]
    if d == 0:
        gy[:, :6] = plant.B_d[:f.shape[0]] @ g_v[:, :, nc:]
    noise = noise + gy @ adc @ np.swapaxes(gy, 1, 2)
    noise[:, 6:, 6:] += np.diag(tables.lsb_s**2 / 12)
    if d == 0:  # the DAC rounding enters the plant directly (otherwise it is the buffer's)
        b = plant.B_d[:f.shape[0]]
        noise[:, :6, :6] += b @ np.diag(tables.lsb_v_N**2 / 12) @ np.swapaxes(b, 1, 2)
    units = plant.scales()
    scale = np.concatenate([units.state, units.state, np.full(3 * d, units.force_N)])
    try:
        cov = periodic_covariance(f, noise, scale)[0]
    except SolverError:
        raise ConfigError(f"fixed_point: {label} too short: the integer closed loop is unstable") from None
    quantised = type(des)(base=des.base, delay_samples=d, A_c=g_s[:, :, :nc], B_c=g_s[:, :, nc:],
                          C_c=g_v[:, :, :nc], D_c=g_v[:, :, nc:], covariance=cov,
                          closed_loop_multipliers=np.array([], complex))
    exact, fixed = des.mode_occupations(model), quantised.mode_occupations(model)
    diff = float(np.max(np.abs(fixed / exact - 1)))
    if not diff <= tolerance:
        raise ConfigError(f"fixed_point: {label} too short: predicted occupations "
                          f"{np.round(fixed, 3).tolist()} "
                          f"against {np.round(exact, 3).tolist()} of the float design (relative "
                          f"difference {diff:.3g}, tolerance {tolerance:g})")
    return FixedPointCheck(float_occupations=exact, fixed_occupations=fixed,
                           relative_difference=diff, tolerance=tolerance)


def _table(g: np.ndarray, lsb_out: np.ndarray, lsb_in: np.ndarray, int_bits: int, frac_bits: int,
           name: str) -> tuple[np.ndarray, int]:
    scaled = g / lsb_out[None, :, None] * lsb_in[None, None, :]
    top = float(np.max(np.abs(scaled)))
    exponent = math.ceil(math.log2(top)) if top > 0 else 0
    shift = frac_bits - exponent
    if shift < 1:
        raise ConfigError(f"fixed_point: Q{int_bits}.{frac_bits} too short for {name}: its largest "
                          f"entry in counts per count is {top:.3g}, expected below 2^{frac_bits - 1} "
                          "(more fractional bits, or a coarser state LSB)")
    q = np.rint(scaled * 2.0**shift).astype(np.int64)
    if np.max(np.abs(q)) > (1 << (int_bits + frac_bits)) - 1:
        raise ConfigError(f"fixed_point: Q{int_bits}.{frac_bits} overflows for {name}")
    return q, shift


def fixed_point_lqg(design, *, int_bits: int = 3, frac_bits: int = 28, adc_bits: int = 16,
                    state_bits: int = 24, dac_bits: int = 16, accumulator_bits: int = 64,
                    guard_bits: int = 6, motion_bits: int = 8, adc_lsb_m=None, dac_lsb_N=None,
                    rounding: str = "half-away") -> FixedPointLqg:
    """Quantise a delayed (or delay-0) periodic LQG controller to integer tables.

    Parameters
    ----------
    design : DelayedLqgDesign
        :func:`saddlectl.control.delay.delay_design` of a periodic or LTI sampled design.
    int_bits, frac_bits : int
        Coefficient format Qm.n (m >= 0, n >= 1).
    adc_bits, state_bits, dac_bits : int
        Signed word lengths [bits] of the ADC input, the controller state and the DAC output.
    accumulator_bits : int
        Accumulator width [bits] (at most 64: numpy int64 and C int64_t).
    guard_bits : int
        Extra bits of the state words beyond ``motion_bits`` (the estimates' rms spans
        ``motion_bits + guard_bits`` bits).
    motion_bits : int
        Bits the predicted rms measured motion (and the rms command) should span: the default
        LSBs are rms / 2^motion_bits.
    adc_lsb_m : float or sequence of 3, optional
        ADC LSB [m/count] (from the detector calibration); default from ``motion_bits``.
    dac_lsb_N : float or sequence of 3, optional
        DAC LSB [N/count]; default from ``motion_bits``.
    rounding : {"half-away", "convergent"}
        Rounding of the accumulator shifts (ties away from zero, or to even).

    Returns
    -------
    FixedPointLqg

    Raises
    ------
    ConfigError
        A word length out of range, an unknown rounding, a Q format too short for the
        coefficients, or words that overflow the accumulator (the message names the word).

    Warns
    -----
    ConfigWarning
        A given LSB leaves the predicted rms motion fewer than ``motion_bits`` bits, or the rms
        motion within 4 sigma of the ADC or DAC full scale.
    """
    int_bits = count("int_bits", int_bits, minimum=0)
    frac_bits = count("frac_bits", frac_bits, minimum=1)
    words = {name: count(name, value, minimum=2) for name, value in
             (("adc_bits", adc_bits), ("state_bits", state_bits), ("dac_bits", dac_bits),
              ("accumulator_bits", accumulator_bits))}
    if words["accumulator_bits"] > 64:
        raise ConfigError(f"accumulator_bits: got {accumulator_bits}, expected at most 64 (int64)")
    guard_bits = count("guard_bits", guard_bits, minimum=0)
    motion_bits = count("motion_bits", motion_bits, minimum=1)
    if rounding not in ROUNDING:
        raise ConfigError(f"rounding: got {rounding!r}, expected one of {', '.join(ROUNDING)}")
    plant = design.plant
    cov = design.covariance
    c = plant.C_d
    sig_y = np.sqrt(np.max(np.diagonal(c @ cov[:, :6, :6] @ c.T, axis1=1, axis2=2), axis=0)
                    + np.diag(plant.V_d))
    nc = design.n_controller_state
    full = np.concatenate([design.C_c, design.D_c], axis=2)  # v = G_v [s; y]
    cov_sy = np.zeros((cov.shape[0], nc + 3, nc + 3))
    cov_sy[:, :nc, :nc] = cov[:, 6:, 6:]
    cov_sy[:, nc:, nc:] = c @ cov[:, :6, :6] @ c.T + plant.V_d
    cov_sy[:, :nc, nc:] = cov[:, 6:, :6] @ c.T
    cov_sy[:, nc:, :nc] = np.swapaxes(cov_sy[:, :nc, nc:], 1, 2)
    sig_v = np.sqrt(np.max(np.diagonal(full @ cov_sy @ np.swapaxes(full, 1, 2), axis1=1, axis2=2),
                           axis=0))
    lsb_y = _lsb("adc_lsb_m", adc_lsb_m, sig_y / 2.0**motion_bits, unit="m")
    lsb_v = _lsb("dac_lsb_N", dac_lsb_N, sig_v / 2.0**motion_bits, unit="N")
    spans = np.log2(sig_y / lsb_y)
    for name, sig, lsb, bits in (("ADC", sig_y, lsb_y, words["adc_bits"]),
                                 ("DAC", sig_v, lsb_v, words["dac_bits"])):
        b = np.log2(sig / lsb)
        if np.min(b) < motion_bits:
            warnings.warn(f"fixed_point: the predicted rms {name} signal spans only "
                          f"{np.min(b):.1f} bits (expected {motion_bits}); a finer LSB or a larger gain "
                          "before the converter", ConfigWarning, stacklevel=2)
        if np.max(b) > bits - 1 - 2:
            warnings.warn(f"fixed_point: the predicted rms {name} signal spans {np.max(b):.1f} of "
                          f"{bits} bits: less than 4 sigma to full scale", ConfigWarning, stacklevel=2)
    sig_x = np.sqrt(np.max(np.diagonal(cov[:, 6:12, 6:12], axis1=1, axis2=2), axis=0))
    lsb_s = np.concatenate([sig_x / 2.0**(motion_bits + guard_bits),
                            np.tile(lsb_v, design.delay_samples)])
    lsb_in = np.concatenate([lsb_s, lsb_y])
    q_s, shift_s = _table(np.concatenate([design.A_c, design.B_c], axis=2), lsb_s, lsb_in,
                          int_bits, frac_bits, "the estimator update [A_c B_c]")
    q_v, shift_v = _table(full, lsb_v, lsb_in, int_bits, frac_bits, "the output gains [C_c D_c]")
    need = 1 + int_bits + frac_bits + max(words["state_bits"], words["adc_bits"]) - 1 \
        + math.ceil(math.log2(nc + 3))
    if need > words["accumulator_bits"]:
        raise ConfigError(f"accumulator_bits: got {accumulator_bits}, expected at least {need} for "
                          f"Q{int_bits}.{frac_bits} coefficients times {words['state_bits']}-bit "
                          f"states summed over {nc + 3} terms (shorter words or a wider accumulator)")
    return FixedPointLqg(design=design, int_bits=int_bits, frac_bits=frac_bits,
                         adc_bits=words["adc_bits"], state_bits=words["state_bits"],
                         dac_bits=words["dac_bits"], accumulator_bits=words["accumulator_bits"],
                         lsb_y_m=lsb_y, lsb_s=lsb_s, lsb_v_N=lsb_v, q_s=q_s, q_v=q_v,
                         shift_s=shift_s, shift_v=shift_v, rounding=rounding, motion_bits=spans)


def _lsb(name: str, value, default: np.ndarray, *, unit: str) -> np.ndarray:
    if value is None:
        return default
    arr = np.broadcast_to(np.asarray(value, float), (3,)).copy()
    for v in arr:
        positive_number(name, v, unit=unit)
    return arr


class FixedPointController:
    """:class:`FixedPointLqg` in the simulator's loop (controller protocol).

    Each sample: ADC conversion of y - r_eq, the integer step of phase k mod N, the DAC word
    times its LSB as the force [N]. Run with
    ``simulate(..., sample_rate_hz=fs, delay_samples=design.delay_samples)``.

    Parameters
    ----------
    tables : FixedPointLqg
    n_particles : int
    initial_state : ndarray (n_particles, n_c), optional
        Initial controller state in SI [m, m/s, N] (rounded to state words).
    record_particle : int, optional
        Keep the words of this particle in :attr:`records` (for test vectors).

    Attributes
    ----------
    saturations : int
        Saturation events (ADC excluded) since :meth:`reset`.
    records : list of tuple
        ``(k, phase, adc (3,), dac (3,))`` per sample of ``record_particle``.
    """

    def __init__(self, tables: FixedPointLqg, n_particles: int, *, initial_state=None,
                 record_particle: int | None = None):
        self.record_particle = record_particle
        self.tables = tables
        self.n_particles = count("n_particles", n_particles, minimum=1)
        self.fs = tables.design.plant.sample_rate_hz
        self.equilibrium = tables.design.plant.equilibrium_m
        nc = tables.lsb_s.size
        init = (np.zeros((self.n_particles, nc)) if initial_state is None
                else np.asarray(initial_state, float).reshape(self.n_particles, nc))
        self._initial = np.rint(init / tables.lsb_s).astype(np.int64)
        self.reset()

    def reset(self) -> None:
        """Restart at sample 0 from the initial state words."""
        self.state = self._initial.copy()
        self.saturations = 0
        self.records: list = []
        self._last_k = -1

    def step(self, t: float, y: np.ndarray) -> np.ndarray:
        """Force [N] (n_particles, 3) from the lab positions y [m] at time t [s]."""
        kf = t * self.fs
        k = round(kf)
        if abs(kf - k) > 1e-6 or k != self._last_k + 1:
            raise ConfigError(f"controller called at t = {t:.9g} s after sample {self._last_k}: the "
                              f"simulator's sample period must be 1/fs = {1 / self.fs:.9g} s")
        self._last_k = k
        counts = self.tables.adc_counts(np.asarray(y, float) - self.equilibrium)
        phase = k % self.tables.n_phases
        v, self.state, n_sat = self.tables.step_counts(phase, self.state, counts)
        self.saturations += n_sat
        if self.record_particle is not None:
            p = self.record_particle
            self.records.append((k, phase, counts[p].copy(), v[p].copy()))
        return v * self.tables.lsb_v_N
