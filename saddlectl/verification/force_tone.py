"""The force-tone check of the force sensitivity on the plant.

A weak lab-frame force tone ``F0 cos(2 pi f0 t)`` along one axis is injected by
:class:`~saddlectl.control.tone_injection.ToneInjection` (added to the output of the sampled LQG
controller with feedback) and recovered by a lock-in on the *measured* position
(:mod:`saddlectl.verification.lockin`). Without feedback every particle starts at rest in the
tone's steady state (:func:`~saddlectl.quantum.force_sensitivity.tone_steady_state`), so the tone
has no transient; with feedback the particles start from the closed-loop stationary covariance of
plant and estimator plus the tone's steady state. The prediction is the continuous-time loop of
the design; the simulated controller is sampled
(:class:`~saddlectl.control.lqg.RotatingLqgController`: the force from the estimate of the
previous sample, held for one sample), a loop delay of ~1.5 samples that shows as a small phase
lag of the closed-loop response.

Where the check is made (:func:`check_frequency_hz`): with feedback at the frequency of the
smallest total force ASD along the tone's axis (the closed-loop lines are >= 1 kHz wide, the
in-loop S_y is smooth). Without feedback the trap's lines at 1e-9 mbar are ~1e-6 Hz wide: a
stationary lock-in near them would need records much longer than 1/gamma, so the free check is
made ``free_detuning_hz`` below the frequency of the minimum (it tests the free lab response H_0
and the noise away from the lines).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from saddlectl.control.lqg import RotatingLqgController
from saddlectl.control.tone_injection import ToneInjection
from saddlectl.errors import ConfigError
from saddlectl.frames import frame_transform
from saddlectl.linalg.gaussian_samples import gaussian_samples
from saddlectl.quantum.force_sensitivity import force_sensitivity, tone_steady_state
from saddlectl.simulator.core import simulate
from saddlectl.verification.lockin import WINDOW_SPAN_BINS, lockin_noise_variance

__all__ = ["ToneCheckSettings", "TonePlan", "check_frequency_hz", "plan_tone", "run_tone_check",
           "sample_period"]


@dataclass(frozen=True)
class ToneCheckSettings:
    """The sampling of a force-tone check (:func:`run_tone_check`).

    Attributes
    ----------
    check_axis : {"x", "y", "z"}
        Lab axis of the tone and of the lock-in.
    n_particles : int
    n_segments : int
        Lock-in segments per particle.
    segment_s, discard_s : float
        Segment length and the time before the first segment [s].
    sample_rate_hz : float
        Controller and detector rate [Hz].
    dt_s : float
        Integrator step [s].
    """

    check_axis: str
    n_particles: int
    n_segments: int
    segment_s: float
    discard_s: float
    sample_rate_hz: float
    dt_s: float

    def check_sampling(self, *, free_detuning_hz: float | None = None, prefix: str = "") -> None:
        """Refuse a sampling the check cannot use.

        The integrator step must fit in one sample, a segment must hold at least 64 samples, and
        the free check's detuning (if given) must leave the lock-in's band
        (:data:`~saddlectl.verification.lockin.WINDOW_SPAN_BINS` / ``segment_s``) around the
        free minimum.

        Parameters
        ----------
        free_detuning_hz : float, optional
            The detuning of the free check [Hz] (None: no free check).
        prefix : str
            Put before the names in the messages, e.g. ``"params."``.

        Raises
        ------
        ConfigError
            Naming ``dt_s``, ``segment_s`` or ``free_detuning_hz``, the value and what was expected.
        """
        if self.sample_rate_hz * self.dt_s > 1.0 + 1e-9:
            raise ConfigError(f"{prefix}dt_s: got {self.dt_s:g} s, longer than one sample "
                              f"1/sample_rate_hz = {1 / self.sample_rate_hz:g} s; expected "
                              "dt_s <= 1/sample_rate_hz")
        if self.segment_s * self.sample_rate_hz < 64:
            raise ConfigError(f"{prefix}segment_s: got {self.segment_s:g} s, fewer than 64 samples "
                              f"at {prefix}sample_rate_hz = {self.sample_rate_hz:g} Hz; expected a "
                              "longer segment or a faster rate")
        span_hz = WINDOW_SPAN_BINS / self.segment_s
        if free_detuning_hz is not None and free_detuning_hz <= span_hz:
            raise ConfigError(f"{prefix}free_detuning_hz: got {free_detuning_hz:g} Hz, within the "
                              f"lock-in's band {span_hz:g} Hz ({WINDOW_SPAN_BINS} / segment_s) of "
                              "the free minimum; expected a larger detuning or a longer segment")


def sample_period(sample_rate_hz: float, dt_s: float) -> tuple[float, int]:
    """The simulator's controller sample period h [s] (a whole number of steps ``dt_s``) for the
    rate ``sample_rate_hz`` [Hz], and that number of steps."""
    chunk = max(1, round(1.0 / (sample_rate_hz * dt_s)))
    return chunk * dt_s, chunk


def check_frequency_hz(minimum, *, axis: int, case: str, free_detuning_hz: float) -> float:
    """The tone frequency f0 [Hz] of the check of one case (module docstring).

    Parameters
    ----------
    minimum : ForceNoiseMinimum
        :func:`~saddlectl.quantum.force_sensitivity.minimum_force_noise` of the case.
    axis : int
        Lab axis of the tone (0, 1, 2).
    case : {"free", "feedback"}
    free_detuning_hz : float
        How far below the minimum the free check is made [Hz].

    Returns
    -------
    float
        The frequency of the minimum along ``axis``, less ``free_detuning_hz`` without feedback.
    """
    f0 = float(minimum.frequency_hz[axis])
    return f0 - free_detuning_hz if case == "free" else f0


@dataclass(frozen=True)
class TonePlan:
    """The predicted lock-in of a tone at f0 (:func:`plan_tone`).

    Attributes
    ----------
    frequency_hz : float
        f0 [Hz].
    force_N : float
        Tone amplitude F0 [N] giving the requested power SNR of one segment.
    response_m_per_N : complex
        ``H_0(f0)`` along the axis [m/N].
    expected_m : complex
        ``E Z = H_0 F0`` [m].
    noise_variance_m2 : float
        ``E |Z - E Z|^2`` [m^2] (:func:`~saddlectl.verification.lockin.lockin_noise_variance`).
    snr_flat : float
        ``|H_0 F0|^2`` over the flat-spectrum noise ``2 S_y(f0) ENBW / T``.
    force_asd_N_per_sqrt_hz : float
        Predicted total force ASD at f0 [N/sqrt(Hz)].
    """

    frequency_hz: float
    force_N: float
    response_m_per_N: complex
    expected_m: complex
    noise_variance_m2: float
    snr_flat: float
    force_asd_N_per_sqrt_hz: float


def plan_tone(model, omega_rad_s: float, design, *, frequency_hz: float, axis: int,
              snr: float, sample_dt_s: float, n_samples: int) -> TonePlan:
    """The tone amplitude for a power SNR of one segment, and what the lock-in should give.

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Rotation rate [rad/s].
    design : LtiLqgDesign or None
        The feedback design (None: free).
    frequency_hz : float
        f0 [Hz].
    axis : int
        Lab axis (0, 1, 2).
    snr : float
        Predicted power SNR ``|H_0 F0|^2 / E|Z - E Z|^2`` of one segment.
    sample_dt_s : float
        Sample period h [s].
    n_samples : int
        Samples per segment.

    Returns
    -------
    TonePlan
    """
    def psd(f):
        f = np.atleast_1d(np.asarray(f, float))
        return force_sensitivity(model, omega_rad_s, f, design=design
                                 ).measured_total_psd_m2_per_hz[:, axis]

    variance, flat = lockin_noise_variance(psd, frequency_hz, sample_dt_s=sample_dt_s,
                                           n_samples=n_samples)
    at_f0 = force_sensitivity(model, omega_rad_s, [frequency_hz], design=design)
    h0 = complex(at_f0.response_m_per_N[0, axis])
    force = np.sqrt(snr * variance) / abs(h0)
    return TonePlan(frequency_hz=frequency_hz, force_N=float(force), response_m_per_N=h0,
                    expected_m=h0 * force, noise_variance_m2=variance,
                    snr_flat=abs(h0 * force) ** 2 / flat,
                    force_asd_N_per_sqrt_hz=float(at_f0.total_asd_N_per_sqrt_hz[0, axis]))


def _stationary_samples(rng, covariance: np.ndarray, n: int, rate: float) -> np.ndarray:
    """Gaussian samples (n, dim) of a covariance of [positions, velocities] blocks, balanced by
    the velocity scale ``rate`` [1/s] (:func:`~saddlectl.linalg.gaussian_samples.gaussian_samples`)."""
    dim = covariance.shape[0]
    d = np.ones(dim)
    for start in range(3, dim, 6):
        d[start:start + 3] = rate
    return gaussian_samples(covariance, n, seed=rng, scale=d)


def run_tone_check(model, omega, design, case, plant, f0, force_n, params, seed):
    """One simulated tone-injection ensemble (module docstring).

    Parameters
    ----------
    model : TrapModel
    omega : float
        Rotation rate [rad/s].
    design : LtiLqgDesign or None
        The feedback design (``case="feedback"``); None without feedback.
    case : {"free", "feedback"}
    plant : {"full", "linear"}
        Simulator plant.
    f0 : float
        Tone frequency [Hz].
    force_n : float
        Tone amplitude F0 [N] along ``params.check_axis``.
    params : ToneCheckSettings
        The sampling of the check (or any object with its attributes, such as the
        ``force_sensitivity`` study's parameters).
    seed : int
        Initial states and simulator noise.

    Returns
    -------
    (ndarray (n_segments, n_particles) complex, float, float, int)
        Lock-in outputs Z [m] (NaN for escaped particles), surviving fraction, sample period [s]
        and samples per segment.
    """
    rng = np.random.default_rng(seed)
    n = params.n_particles
    axes = ("x", "y", "z")
    eq = model.equilibrium_state[:3]
    h, _ = sample_period(params.sample_rate_hz, params.dt_s)
    n_seg = round(params.segment_s / h)
    axis = axes.index(params.check_axis)
    tone = np.zeros(3)
    tone[axis] = force_n
    inner = None
    rate = float(np.sqrt(np.max(np.abs(model.rotating_frame_matrices(omega)[0][3:, :3]))))
    if case == "free":
        a, b = model.rotating_frame_matrices(omega)
        rot = np.tile(tone_steady_state(a, b, omega_rad_s=omega, frequency_hz=f0, force_N=tone),
                      (n, 1))
    else:
        a_cl = design.closed_loop_matrix()
        b_cl = np.vstack([design.B, np.zeros_like(design.B)])
        start = tone_steady_state(a_cl, b_cl, omega_rad_s=omega, frequency_hz=f0, force_N=tone)
        both = start + _stationary_samples(rng, design.closed_loop_covariance(), n, rate)
        rot = both[:, :6]
        inner = RotatingLqgController(design, params.sample_rate_hz, eq, n)
        inner.estimator.initial_estimate = both[:, 6:].copy()
    initial = rot @ frame_transform(0.0, omega).T
    initial[:, :3] += eq
    ctrl = ToneInjection(tone, f0, h, n, axis=axis, reference_m=float(eq[axis]),
                         start_s=params.discard_s, n_segment_samples=n_seg,
                         n_segments=params.n_segments, inner=inner)
    duration = params.discard_s + params.n_segments * n_seg * h + 2 * h
    ds = simulate(model, omega=omega, duration_s=duration, dt_s=params.dt_s, n_particles=n,
                  seed=seed, plant=plant, initial=initial, controller=ctrl,
                  sample_rate_hz=params.sample_rate_hz, save_every=max(1, round(duration
                                                                                 / params.dt_s)))
    z = ctrl.lockin_m.copy()
    z[:, ~ds["survived"].values] = np.nan
    return z, float(ds["survived"].mean()), h, n_seg
