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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from saddlectl.control.lqg import RotatingLqgController
from saddlectl.control.tone_injection import ToneInjection
from saddlectl.frames import frame_transform
from saddlectl.linalg.gaussian_samples import gaussian_samples
from saddlectl.quantum.force_sensitivity import tone_steady_state
from saddlectl.simulator.core import simulate

__all__ = ["ToneCheckSettings", "run_tone_check"]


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
    chunk = max(1, round(1.0 / (params.sample_rate_hz * params.dt_s)))
    h = chunk * params.dt_s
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
