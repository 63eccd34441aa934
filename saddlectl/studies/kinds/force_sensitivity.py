"""Study kind ``force_sensitivity``: force-noise ASD along lab x, y, z, free and with LQG feedback.

The spectra come from :mod:`saddlectl.quantum.force_sensitivity` (thermal, recoil, backaction and
imprecision referred to force through the lab-frame response ``H_0``, one-sided). They are checked
on the simulator by a weak lab-frame force tone ``F0 cos(2 pi f0 t)`` along one axis, injected by
a controller (:class:`ToneInjection`, added to the output of the sampled LQG controller with
feedback) and recovered by a lock-in on the *measured* position (with imprecision):

    Z = (2 / sum_k w_k) sum_k w_k (y_k - y_eq) e^{-i 2 pi f0 t_k},    Hann window w over a segment,

per particle and segment. The tone gives ``E Z = H_0(f0) F0``; the noise of a stationary measured
position of time-averaged one-sided PSD S_y gives exactly

    E |Z - E Z|^2 = 2 / (sum w)^2  int S_y(f) |W(f - f0)|^2 df,     W(f) = sum_k w_k e^{-i 2 pi f t_k},

(:func:`lockin_noise_variance`; the images at -f0 and at the sidebands f0 +- 2 Omega / 2 pi are
negligible), which for S_y flat over the window's width is ``2 S_y(f0) ENBW / T`` (T the segment,
ENBW = N sum w^2 / (sum w)^2 = 1.5 for Hann). The signal-to-noise ratio of one segment is then

    SNR = |H_0 F0|^2 / E|Z - E Z|^2  ->  F0^2 T / (2 S_F(f0) ENBW),   S_F = S_y / |H_0|^2,

the force sensitivity at work. Reported: measured/predicted amplitude (complex mean of Z over
particles and segments, sigma from its spread), noise variance and SNR, each with its 1-sigma
statistical error.

Where the check is made: with feedback at the frequency of the smallest total force ASD along the
tone's axis (the closed-loop lines are >= 1 kHz wide, the in-loop S_y is smooth). Without feedback
the trap's lines at 1e-9 mbar are ~1e-6 Hz wide: a stationary lock-in near them would need records
much longer than 1/gamma, and a ms record of a particle started at rest is not stationary there.
The free check is therefore made ``free_detuning_hz`` below the frequency of the minimum (it tests
the free lab response H_0 and the noise away from the lines), starting each particle at rest in
the tone's steady state (:func:`~saddlectl.quantum.force_sensitivity.tone_steady_state`), so the
tone has no transient. With feedback the particles start from the closed-loop stationary
covariance of plant and estimator plus the tone's steady state.

The prediction is the continuous-time loop of the design; the simulated controller is sampled
(:class:`~saddlectl.control.lqg.RotatingLqgController`: the force from the estimate of the previous
sample, held for one sample), a loop delay of ~1.5 samples that shows as a small phase lag of the
closed-loop response (a few 1e-2 rad at 50 MHz, shrinking with the sample period).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field

from saddlectl.control.lqg import RotatingLqgController, design_lti_lqg
from saddlectl.errors import ConfigError, SolverError
from saddlectl.frames import frame_transform
from saddlectl.quantum.force_sensitivity import (
    FORCE_NOISE_SOURCES,
    force_sensitivity,
    minimum_force_noise,
    standard_quantum_limit_N2_per_hz,
    tone_steady_state,
)
from saddlectl.simulator.core import simulate
from saddlectl.studies.figures import Figures, new_figure
from saddlectl.studies.param_checks import OMEGA_RATIO_MAX, Plant
from saddlectl.studies.registry import StudyKind, register

AXES = ("x", "y", "z")
CASES = ("free", "feedback")
#: half-width of the frequency band of the exact lock-in noise integral, in bins 1/T
WINDOW_SPAN_BINS = 4
#: zero padding of the window's spectrum in that integral
WINDOW_PADDING = 16


class ForceSensitivityParams(BaseModel):
    """Parameters of a ``force_sensitivity`` study."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    omega_ratio: float = Field(default=1.5, gt=1.0, le=OMEGA_RATIO_MAX, description="Omega / Omega_c")
    min_frequency_hz: float = Field(default=1e3, gt=0)
    max_frequency_hz: float = Field(default=2e6, gt=0)
    n_frequencies: int = Field(default=1500, ge=16, le=100000, description="log grid of the spectra")
    input_weight: float = Field(default=100.0, gt=0, description="LQG input-weight factor")
    check_axis: str = Field(default="x", pattern="^[xyz]$", description="axis of the force tone")
    check_cases: tuple[Literal["free", "feedback"], ...] = Field(default=CASES, min_length=1)
    check_plants: tuple[Plant, ...] = Field(default=("linear", "full"), min_length=1)
    tone_snr: float = Field(default=100.0, gt=0,
                            description="predicted power SNR of one segment (sets F0)")
    free_detuning_hz: float = Field(default=10e3, gt=0,
                                    description="free check: f0 below the free minimum [Hz]")
    n_particles: int = Field(default=32, ge=2)
    n_segments: int = Field(default=4, ge=1)
    segment_s: float = Field(default=1e-3, gt=0, description="lock-in segment [s]")
    discard_s: float = Field(default=0.1e-3, ge=0, description="before the first segment [s]")
    sample_rate_hz: float = Field(default=50e6, gt=0, description="controller and detector rate")
    dt_s: float = Field(default=10e-9, gt=0, description="integrator step [s]")


def check(params: ForceSensitivityParams, setup_data) -> None:
    """What the schema cannot see: the grid, the names, the sampling of the check."""
    if params.max_frequency_hz <= params.min_frequency_hz:
        raise ConfigError(f"params.max_frequency_hz: got {params.max_frequency_hz:g} Hz, expected "
                          f"more than params.min_frequency_hz = {params.min_frequency_hz:g} Hz")
    for key, values in (("check_cases", params.check_cases), ("check_plants", params.check_plants)):
        if len(set(values)) != len(values):
            raise ConfigError(f"params.{key}: got {list(values)}, expected no repeats")
    if params.sample_rate_hz * params.dt_s > 1.0 + 1e-9:
        raise ConfigError(f"params.dt_s: got {params.dt_s:g} s, longer than one sample "
                          f"1/sample_rate_hz = {1 / params.sample_rate_hz:g} s; expected "
                          "dt_s <= 1/sample_rate_hz")
    if params.segment_s * params.sample_rate_hz < 64:
        raise ConfigError(f"params.segment_s: got {params.segment_s:g} s, fewer than 64 samples "
                          f"at params.sample_rate_hz = {params.sample_rate_hz:g} Hz; expected a longer "
                          "segment or a faster rate")
    span_hz = WINDOW_SPAN_BINS / params.segment_s
    if "free" in params.check_cases and params.free_detuning_hz <= span_hz:
        raise ConfigError(f"params.free_detuning_hz: got {params.free_detuning_hz:g} Hz, within "
                          f"the lock-in's band {span_hz:g} Hz ({WINDOW_SPAN_BINS} / segment_s) of "
                          "the free minimum; expected a larger detuning or a longer segment")
    if setup_data.get("detection") is None:
        raise ConfigError("detection: the force-sensitivity study needs a detection section "
                          "(efficiency x, y, z)")


# ------------------------------------------------------------------------------ the check
def hann_window(n_samples: int) -> np.ndarray:
    """Periodic-centred Hann window ``sin^2(pi (k + 1/2) / N)`` of ``n_samples`` points."""
    k = np.arange(int(n_samples))
    return np.sin(np.pi * (k + 0.5) / n_samples) ** 2


def lockin_noise_variance(psd_m2_per_hz, frequency_hz: float, *, sample_dt_s: float,
                          n_samples: int) -> tuple[float, float]:
    """Predicted ``E|Z - E Z|^2`` [m^2] of the Hann lock-in (module docstring): exact and flat.

    Parameters
    ----------
    psd_m2_per_hz : callable
        ``f [Hz] -> S_y(f)``, the time-averaged one-sided PSD of the measured position [m^2/Hz].
    frequency_hz : float
        Lock-in frequency f0 [Hz].
    sample_dt_s : float
        Sample period h [s].
    n_samples : int
        Samples per segment N (T = N h).

    Returns
    -------
    (float, float)
        The window-weighted integral over ``f0 +- 4 / T`` (the rest of the window's weight at
        S_y(f0)), and the flat-spectrum value ``2 S_y(f0) ENBW / T``.
    """
    w = hann_window(n_samples)
    n_fft = WINDOW_PADDING * n_samples
    spectrum = np.abs(np.fft.fft(w, n_fft)) ** 2
    df = 1.0 / (n_fft * sample_dt_s)
    j = np.arange(-WINDOW_SPAN_BINS * WINDOW_PADDING, WINDOW_SPAN_BINS * WINDOW_PADDING + 1)
    weights = spectrum[j % n_fft] * df
    s_band = np.asarray(psd_m2_per_hz(frequency_hz + j * df), float)
    s0 = float(np.asarray(psd_m2_per_hz(np.array([frequency_hz])), float)[0])
    total_weight = np.sum(w**2) / sample_dt_s  # Parseval over one period of the DTFT
    scale = 2.0 / np.sum(w) ** 2
    exact = scale * (np.sum(weights * s_band) + s0 * (total_weight - np.sum(weights)))
    return float(exact), float(scale * s0 * total_weight)


class ToneInjection:
    """Controller: a lab force tone (plus an inner controller's force) and a lock-in on y.

    Parameters
    ----------
    force_N : sequence of 3 floats
        Tone amplitude F0 along lab x, y, z [N]: the force is ``F0 cos(2 pi f0 t)``.
    frequency_hz : float
        f0 [Hz].
    sample_dt_s : float
        Sample period h [s] of the simulator's controller calls.
    n_particles : int
    axis : int
        Lab axis (0, 1, 2) the lock-in demodulates.
    reference_m : float
        Subtracted from the measured position before demodulation [m].
    start_s : float
        Time of the first segment [s].
    n_segment_samples, n_segments : int
        Segment length (samples) and number of segments.
    inner : Controller, optional
        Whose force is added (feedback).

    Attributes
    ----------
    lockin_m : ndarray (n_segments, n_particles), complex
        Z per segment and particle [m] after the run.
    """

    def __init__(self, force_N, frequency_hz: float, sample_dt_s: float, n_particles: int, *,
                 axis: int, reference_m: float, start_s: float, n_segment_samples: int,
                 n_segments: int, inner=None):
        h = float(sample_dt_s)
        omega = 2 * np.pi * float(frequency_hz)
        # the force is held over [t_k, t_k + h]: its fundamental is sinc(omega h / 2) times the
        # mid-sample value, so F0 / sinc gives the amplitude F0 at f0
        self.force = np.asarray(force_N, float) / np.sinc(omega * h / (2 * np.pi))
        self.omega, self.h, self.inner = omega, h, inner
        self.axis, self.reference = int(axis), float(reference_m)
        self.first = int(np.ceil(start_s / h - 1e-9))
        self.length, self.n_segments = int(n_segment_samples), int(n_segments)
        self.window = hann_window(self.length) * (2.0 / np.sum(hann_window(self.length)))
        self.n_particles = int(n_particles)
        self.reset()

    def reset(self) -> None:
        self.count = 0
        self.lockin_m = np.zeros((self.n_segments, self.n_particles), complex)
        if self.inner is not None:
            self.inner.reset()

    def step(self, t: float, y: np.ndarray) -> np.ndarray:
        k = self.count - self.first
        self.count += 1
        if 0 <= k < self.length * self.n_segments:
            seg, j = divmod(k, self.length)
            value = np.nan_to_num(np.asarray(y, float)[:, self.axis] - self.reference)
            self.lockin_m[seg] += self.window[j] * np.exp(-1j * self.omega * t) * value
        force = np.zeros((self.n_particles, 3)) if self.inner is None else \
            np.array(self.inner.step(t, y), float)
        return force + self.force * np.cos(self.omega * (t + 0.5 * self.h))


@dataclass(frozen=True)
class LockinCheck:
    """Lock-in outputs against their prediction, each ratio with its 1-sigma statistical error.

    Attributes
    ----------
    amplitude_ratio, amplitude_ratio_sigma : float
        ``|mean Z| / |H_0 F0|`` (sigma from the spread of Z, per quadrature).
    phase_error_rad : float
        ``arg(mean Z / (H_0 F0))`` [rad] (its sigma is ``amplitude_ratio_sigma`` in rad).
    noise_ratio, noise_ratio_sigma : float
        Sample variance of Z over the predicted ``E|Z - E Z|^2``.
    snr_measured, snr_predicted : float
        ``|mean Z|^2 / var Z`` and ``|H_0 F0|^2 / E|Z - E Z|^2`` (one segment).
    snr_ratio, snr_ratio_sigma : float
        Their ratio.
    n_estimates : int
        Number of (particle, segment) outputs used.
    """

    amplitude_ratio: float
    amplitude_ratio_sigma: float
    phase_error_rad: float
    noise_ratio: float
    noise_ratio_sigma: float
    snr_measured: float
    snr_predicted: float
    snr_ratio: float
    snr_ratio_sigma: float
    n_estimates: int


def lockin_statistics(z, expected: complex, variance_m2: float) -> LockinCheck:
    """Compare lock-in outputs Z [m] with the predicted mean [m] and noise variance [m^2].

    Non-finite outputs (escaped particles) are left out.
    """
    z = np.asarray(z, complex).ravel()
    z = z[np.isfinite(z)]
    n = z.size
    if n < 2:
        raise SolverError("lock-in check: fewer than two finite outputs (particles escaped?)")
    mean = complex(np.mean(z))
    var = float(np.sum(np.abs(z - mean) ** 2) / (n - 1))
    amp = abs(mean) / abs(expected)
    amp_sigma = float(np.sqrt(var / (2 * n)) / abs(expected))
    noise = var / variance_m2
    noise_sigma = noise / np.sqrt(n - 1)  # |Z|^2 of a complex Gaussian: exponential
    snr_pred = abs(expected) ** 2 / variance_m2
    snr = abs(mean) ** 2 / var
    ratio = snr / snr_pred
    return LockinCheck(amplitude_ratio=amp, amplitude_ratio_sigma=amp_sigma,
                       phase_error_rad=float(np.angle(mean / expected)), noise_ratio=noise,
                       noise_ratio_sigma=float(noise_sigma), snr_measured=snr,
                       snr_predicted=snr_pred, snr_ratio=ratio,
                       snr_ratio_sigma=float(ratio * np.hypot(2 * amp_sigma / amp,
                                                              noise_sigma / noise)),
                       n_estimates=int(n))


def _stationary_samples(rng, covariance: np.ndarray, n: int, rate: float) -> np.ndarray:
    """Gaussian samples (n, dim) of a covariance of [positions, velocities] blocks (scaled eigh)."""
    dim = covariance.shape[0]
    d = np.ones(dim)
    for start in range(3, dim, 6):
        d[start:start + 3] = rate
    return gaussian_samples(covariance, n, seed=rng, scale=d)


def run_tone_check(model, omega, design, case, plant, f0, force_n, params, seed):
    """One simulated tone-injection ensemble (module docstring).

    Returns
    -------
    (ndarray (n_segments, n_particles) complex, float, float, int)
        Lock-in outputs Z [m] (NaN for escaped particles), surviving fraction, sample period [s]
        and samples per segment.
    """
    rng = np.random.default_rng(seed)
    n = params.n_particles
    eq = model.equilibrium_state[:3]
    chunk = max(1, round(1.0 / (params.sample_rate_hz * params.dt_s)))
    h = chunk * params.dt_s
    n_seg = round(params.segment_s / h)
    axis = AXES.index(params.check_axis)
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


# ------------------------------------------------------------------------------ compute
def compute(model, params: ForceSensitivityParams, ctx) -> xr.Dataset:
    omega = params.omega_ratio * model.omega_c_closed_form()
    design = design_lti_lqg(model, omega, input_weight=params.input_weight)
    designs = {"free": None, "feedback": design}
    freqs = np.geomspace(params.min_frequency_hz, params.max_frequency_hz, params.n_frequencies)
    span = (params.min_frequency_hz, params.max_frequency_hz)
    spectra, minima = {}, {}
    for case in ctx.progress(CASES, "force spectra"):
        spectra[case] = force_sensitivity(model, omega, freqs, design=designs[case])
        minima[case] = minimum_force_noise(model, omega, design=designs[case],
                                           frequency_range_hz=span)
    axis = AXES.index(params.check_axis)
    cases, plants = params.check_cases, params.check_plants
    stats = {key: np.full((len(cases), len(plants)), np.nan) for key in (
        "amplitude_ratio", "amplitude_ratio_sigma", "phase_error_rad", "noise_ratio",
        "noise_ratio_sigma", "snr_measured", "snr_predicted", "snr_ratio", "snr_ratio_sigma",
        "n_estimates", "survival_fraction")}
    tone_f, tone_force, snr_flat, resp, asd_f0 = (np.zeros(len(cases)) for _ in range(5))
    seeds = ctx.seed_sequence().spawn(len(cases) * len(plants))
    chunk = max(1, round(1.0 / (params.sample_rate_hz * params.dt_s)))
    h = chunk * params.dt_s
    n_seg = round(params.segment_s / h)
    for i, case in enumerate(cases):
        f0 = float(minima[case].frequency_hz[axis])
        if case == "free":
            f0 -= params.free_detuning_hz
        tone_f[i] = f0

        def psd(f, case=case):
            f = np.atleast_1d(np.asarray(f, float))
            return force_sensitivity(model, omega, f, design=designs[case]
                                     ).measured_total_psd_m2_per_hz[:, axis]

        variance, flat = lockin_noise_variance(psd, f0, sample_dt_s=h, n_samples=n_seg)
        at_f0 = force_sensitivity(model, omega, [f0], design=designs[case])
        h0 = complex(at_f0.response_m_per_N[0, axis])
        resp[i] = abs(h0)
        asd_f0[i] = float(at_f0.total_asd_N_per_sqrt_hz[0, axis])
        tone_force[i] = np.sqrt(params.tone_snr * variance) / abs(h0)
        snr_flat[i] = abs(h0 * tone_force[i]) ** 2 / flat
        for j, plant in enumerate(ctx.progress(plants, f"tone check ({case})")):
            seed = int(seeds[i * len(plants) + j].generate_state(1)[0])
            z, survived, _, _ = run_tone_check(model, omega, designs[case], case, plant, f0,
                                           tone_force[i], params, seed)
            found = lockin_statistics(z, h0 * tone_force[i], variance)
            for key in stats:
                if key != "survival_fraction":
                    stats[key][i, j] = getattr(found, key)
            stats["survival_fraction"][i, j] = survived
    return _dataset(model, params, omega, freqs, spectra, minima, stats,
                    (tone_f, tone_force, snr_flat, resp, asd_f0), h, n_seg)


def _dataset(model, params, omega, freqs, spectra, minima, stats, tones, h,
             n_seg) -> xr.Dataset:
    tone_f, tone_force, snr_flat, resp, asd_f0 = tones
    def per_case(fn):
        return np.stack([fn(spectra[c]) for c in CASES])

    contrib = per_case(lambda s: np.sqrt(s.contributions_N2_per_hz))
    sources = spectra["free"].sources
    check_dims = ("check_case", "check_plant")
    data = {
        "force_asd_N_per_sqrt_hz": (("case", "source", "frequency", "axis"), contrib, {
            "units": "N/sqrt(Hz)", "long_name": "one-sided force-referred noise ASD by source"}),
        "total_force_asd_N_per_sqrt_hz": (("case", "frequency", "axis"), per_case(
            lambda s: s.total_asd_N_per_sqrt_hz), {"units": "N/sqrt(Hz)",
                                                   "long_name": "one-sided total force noise"}),
        "response_magnitude_m_per_N": (("case", "frequency", "axis"), per_case(
            lambda s: np.abs(s.response_m_per_N)), {"units": "m/N",
                                                    "long_name": "|H_0,ii|, lab frame"}),
        "response_phase_rad": (("case", "frequency", "axis"), per_case(
            lambda s: np.angle(s.response_m_per_N)), {"units": "rad"}),
        "measured_position_psd_m2_per_hz": (("case", "frequency", "axis"), per_case(
            lambda s: s.measured_total_psd_m2_per_hz), {
            "units": "m^2/Hz", "long_name": "one-sided time-averaged PSD of the measured position"}),
        "sql_force_asd_N_per_sqrt_hz": (("case", "frequency", "axis"), per_case(
            lambda s: np.sqrt(standard_quantum_limit_N2_per_hz(s.response_m_per_N))), {
            "units": "N/sqrt(Hz)", "long_name": "standard quantum limit 2 hbar / |H_0|"}),
        "input_force_asd_N_per_sqrt_hz": (("source", "axis"), np.sqrt(np.stack([
            sources.thermal_N2_per_hz, sources.recoil_N2_per_hz, sources.backaction_N2_per_hz,
            np.zeros(3)])), {"units": "N/sqrt(Hz)", "long_name": "white input force ASD"}),
        "imprecision_asd_m_per_sqrt_hz": (("axis",), np.sqrt(sources.imprecision_m2_per_hz),
                                          {"units": "m/sqrt(Hz)"}),
        "detection_efficiency": (("axis",), sources.detection_efficiency, {"units": "1"}),
        "min_total_force_asd_N_per_sqrt_hz": (("case", "axis"), np.stack(
            [minima[c].total_asd_N_per_sqrt_hz for c in CASES]), {"units": "N/sqrt(Hz)"}),
        "frequency_at_min_hz": (("case", "axis"), np.stack([minima[c].frequency_hz
                                                            for c in CASES]), {"units": "Hz"}),
        "min_force_asd_by_source_N_per_sqrt_hz": (("case", "source", "axis"), np.sqrt(np.stack(
            [minima[c].contributions_N2_per_hz for c in CASES])), {"units": "N/sqrt(Hz)"}),
        "tone_frequency_hz": (("check_case",), tone_f, {"units": "Hz"}),
        "tone_force_N": (("check_case",), tone_force, {"units": "N"}),
        "tone_response_m_per_N": (("check_case",), resp, {"units": "m/N",
                                                          "long_name": "|H_0| at f0"}),
        "tone_force_asd_N_per_sqrt_hz": (("check_case",), asd_f0, {
            "units": "N/sqrt(Hz)", "long_name": "predicted total force ASD at f0"}),
        "snr_predicted_flat": (("check_case",), snr_flat, {
            "units": "1", "long_name": "F0^2 T / (2 S_F(f0) ENBW), one segment"}),
    }
    for key, value in stats.items():
        units = "rad" if key == "phase_error_rad" else "1"
        data[key] = (check_dims, value, {"units": units})
    return xr.Dataset(data, coords={
        "case": ("case", list(CASES), {"units": "1"}),
        "source": ("source", list(FORCE_NOISE_SOURCES), {"units": "1"}),
        "frequency": ("frequency", freqs, {"units": "Hz"}),
        "axis": ("axis", list(AXES), {"units": "1"}),
        "check_case": ("check_case", list(params.check_cases), {"units": "1"}),
        "check_plant": ("check_plant", list(params.check_plants), {"units": "1"})},
        attrs={"omega_rad_s": omega, "omega_ratio": params.omega_ratio,
               "pressure_Pa": model.setup.gas.pressure, "check_axis": params.check_axis,
               "segment_s": n_seg * h, "sample_dt_s": h, "n_segments": params.n_segments,
               "n_particles": params.n_particles, "input_weight": params.input_weight,
               "mass_kg": model.mass_kg, "damping_rate_per_s": model.damping_rate_per_s})


def summarize(ds: xr.Dataset) -> dict:
    def by_axis(values):
        return {a: float(v) for a, v in zip(AXES, np.asarray(values), strict=True)}

    thermal = ds["input_force_asd_N_per_sqrt_hz"].sel(source="thermal").values
    checks = {}
    for case in ds["check_case"].values:
        for plant in ds["check_plant"].values:
            sel = {"check_case": case, "check_plant": plant}
            checks[f"{case}/{plant}"] = {
                "tone_frequency_hz": float(ds["tone_frequency_hz"].sel(check_case=case)),
                "tone_force_N": float(ds["tone_force_N"].sel(check_case=case)),
                **{key: float(ds[key].sel(sel)) for key in (
                    "amplitude_ratio", "amplitude_ratio_sigma", "phase_error_rad", "noise_ratio",
                    "noise_ratio_sigma", "snr_predicted", "snr_measured", "snr_ratio",
                    "snr_ratio_sigma", "survival_fraction")},
                "snr_predicted_flat": float(ds["snr_predicted_flat"].sel(check_case=case))}
    return {
        "omega_rad_s": ds.attrs["omega_rad_s"],
        "thermal_force_asd_N_per_sqrt_hz": by_axis(thermal),
        # per lab axis: the trapped particle without feedback; both cases in the *_by_case keys
        "min_total_force_asd_N_per_sqrt_hz": by_axis(
            ds["min_total_force_asd_N_per_sqrt_hz"].sel(case="free").values),
        "frequency_at_min_hz": by_axis(ds["frequency_at_min_hz"].sel(case="free").values),
        "min_total_force_asd_N_per_sqrt_hz_by_case": {
            c: by_axis(ds["min_total_force_asd_N_per_sqrt_hz"].sel(case=c).values) for c in CASES},
        "frequency_at_min_hz_by_case": {c: by_axis(ds["frequency_at_min_hz"].sel(case=c).values)
                                        for c in CASES},
        "min_force_asd_by_source_N_per_sqrt_hz": {
            c: {src: by_axis(ds["min_force_asd_by_source_N_per_sqrt_hz"].sel(case=c, source=src))
                for src in ds["source"].values} for c in CASES},
        "injection_check": checks,
    }


def plot(ds: xr.Dataset) -> Figures:
    fig, axes = new_figure(figsize=(13, 7), nrows=2, ncols=3, sharex=True, sharey=True)
    f_khz = ds["frequency"].values / 1e3
    styles = {"thermal": "C0", "recoil": "C1", "backaction": "C2", "imprecision": "C3"}
    inputs = ds["input_force_asd_N_per_sqrt_hz"].values
    low = 0.3 * float(np.min(inputs[inputs > 0]))
    high = 1e4 * float(ds["min_total_force_asd_N_per_sqrt_hz"].max())
    for row, case in enumerate(CASES):
        for col, axis in enumerate(AXES):
            ax = axes[row, col]
            ax.loglog(f_khz, ds["total_force_asd_N_per_sqrt_hz"].sel(case=case, axis=axis),
                      "k", lw=2.0, alpha=0.5, label="total")
            for source, color in styles.items():
                ax.loglog(f_khz, ds["force_asd_N_per_sqrt_hz"].sel(case=case, source=source,
                                                                   axis=axis),
                          color=color, lw=0.8, ls="--", label=source)
            ax.loglog(f_khz, ds["sql_force_asd_N_per_sqrt_hz"].sel(case=case, axis=axis),
                      color="0.6", lw=0.8, ls=":", label=r"SQL $2\hbar/|H_0|$")
            ax.plot(ds["frequency_at_min_hz"].sel(case=case, axis=axis) / 1e3,
                    ds["min_total_force_asd_N_per_sqrt_hz"].sel(case=case, axis=axis), "kv",
                    ms=6, label="minimum")
            if axis == ds.attrs["check_axis"] and case in ds["check_case"].values:
                sel = ds.sel(check_case=case)
                for plant, marker in zip(ds["check_plant"].values, "os", strict=False):
                    # measured force noise at f0: S_F x (measured / predicted noise) / amplitude^2
                    asd = float(sel["tone_force_asd_N_per_sqrt_hz"])
                    ratio = float(sel["noise_ratio"].sel(check_plant=plant)) / float(
                        sel["amplitude_ratio"].sel(check_plant=plant)) ** 2
                    ax.plot(float(sel["tone_frequency_hz"]) / 1e3, asd * np.sqrt(ratio), marker,
                            mfc="none", color="m", ms=8, label=f"tone check ({plant})")
            ax.set_title(f"{case}, lab ${axis}$")
            ax.set_ylim(low, high)
            if col == 0:
                ax.set_ylabel(r"force ASD [N/$\sqrt{\mathrm{Hz}}$]")
            if row == 1:
                ax.set_xlabel("frequency [kHz]")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    return {"force_sensitivity": fig}


register(StudyKind("force_sensitivity", "one-sided force-noise ASD along lab x, y, z (thermal, "
                   "recoil, backaction, imprecision), free and with LQG feedback, checked by a "
                   "force tone on the simulator", ForceSensitivityParams, compute, summarize, plot,
                   check=check))
