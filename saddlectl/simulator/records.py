"""One particle's long record at a constant rotation rate, stepped as independent segments (lanes).

A single trajectory cannot use the stepper's vector loop over particles (one lane: about 8 times
the cost per step of a particle in an ensemble). A record of a trapped particle whose use is its
statistics -- a PSD, a calibration fit, a variance -- does not need to be one continuous path:
:func:`simulate_record` steps ``segments`` independent segments of ``duration_s / segments``
each, side by side as the lanes of one ensemble, each started from the stationary state of the
linearised motion (so no transient has to be discarded).

What is exact and what is not:

* every segment is an exact sample path of the simulated plant (the same stepper, step and
  noise as :func:`~saddlectl.simulator.core.simulate`), over the times [0, duration_s / segments]
  of the drive; segments are independent (one spawned seed each);
* a segmented record is **not** one continuous trajectory: there is no correlation across the
  segment boundaries, and all segments see the same stretch of the drive (for a constant rate,
  the same saddle angles). Statistics that average over time within a segment -- a Welch PSD
  with segments of at most ``duration_s / segments``, a variance -- have the same distribution
  as those of one continuous record of the stationary motion (the PSD estimate's mean is the
  same; its variance is that of Welch averaging without the windows that would straddle the
  boundaries). Anything longer than a segment (a spectral line narrower than
  segments / duration_s, a slow drift, an escape time) is not represented;
* the start is the stationary Gaussian state of the rotating-frame linearisation at the rate
  (Lyapunov equation; the x-y average of the white force noise), drawn per segment and turned
  to the lab frame at theta(0): exact for the linear plant of a round saddle, the linearised
  state for the full plant (its small nonlinear correction relaxes within the damping time).
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from saddlectl.checks import count
from saddlectl.drive import Drive
from saddlectl.errors import ConfigError, SolverError, show_value
from saddlectl.frames import frame_transform
from saddlectl.linalg.gaussian_samples import gaussian_samples
from saddlectl.linalg.lyapunov import stationary_covariance
from saddlectl.linear.gaussian import velocity_noise, white_force_psd
from saddlectl.simulator.core import auto_step, simulate

#: default number of segments: enough lanes for the stepper's vector loop (16 lanes: about 5 times
#: the record-steps/s of one trajectory, full plant, one thread)
DEFAULT_SEGMENTS = 16


def stationary_states(model, omega_rad_s: float, n: int, *, seed, recoil: bool | None = None
                      ) -> np.ndarray:
    """(n, 6) lab states [m, m/s] drawn from the stationary state of the linearised motion at theta = 0.

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Constant rotation rate [rad/s] at which the rotating-frame linearisation is stable.
    n : int
        Number of states.
    seed : int, Generator or SeedSequence
        Seed of the draw.
    recoil : bool, optional
        Photon-recoil noise as in :func:`~saddlectl.simulator.core.simulate`.

    Raises
    ------
    ConfigError
        When the linearised motion at ``omega_rad_s`` has no stationary state (not trapped).
    """
    a, _ = model.rotating_frame_matrices(omega_rad_s)
    psd = np.asarray(white_force_psd(model, recoil=recoil), float)
    psd = np.array([0.5 * (psd[0] + psd[1])] * 2 + [psd[2]])  # the rotating frame's time average
    try:
        covariance = stationary_covariance(a, velocity_noise(psd, model.mass_kg))
    except SolverError:
        raise ConfigError(f"omega: got {omega_rad_s:.6g} rad/s, where the linearised motion has no "
                          "stationary state; expected a rate at which the particle is trapped "
                          "(a record starts from its stationary state)") from None
    transform = frame_transform(0.0, omega_rad_s)
    lab = transform @ covariance @ transform.T
    mean = np.asarray(model.equilibrium_state, float)
    return gaussian_samples(0.5 * (lab + lab.T), n, seed=np.random.default_rng(seed), mean=mean)


def simulate_record(model, *, omega_rad_s: float, duration_s: float, dt_s: float | str, seed: int,
                    segments: int = DEFAULT_SEGMENTS, plant: str = "full", save_every: int = 1,
                    recoil: bool | None = None, **options) -> xr.Dataset:
    """A record of one particle at a constant rate, as ``segments`` independent segments.

    Parameters
    ----------
    model : TrapModel
    omega_rad_s : float
        Constant rotation rate [rad/s] (one at which the particle is trapped).
    duration_s : float
        Total record length [s]; each segment is ``duration_s / segments`` long.
    dt_s : float or "auto"
        Integrator step [s] (``"auto"``: :func:`~saddlectl.simulator.core.auto_step` for one
        segment).
    seed : int
        Root seed (segment k uses the k-th spawned child, as particle k of
        :func:`~saddlectl.simulator.core.simulate`; the starts the child after all of those).
    segments : int
        Number of segments (1: one continuous trajectory).
    plant, save_every, recoil
        As in :func:`~saddlectl.simulator.core.simulate`; each segment holds a whole number of
        saved samples.
    **options
        Further keyword options of :func:`~saddlectl.simulator.core.simulate` (not ``initial``,
        ``n_particles``, ``omega``, ``controller``).

    Returns
    -------
    xarray.Dataset
        :func:`~saddlectl.simulator.core.simulate`'s dataset of the segments, dimension
        ``segment`` instead of ``particle``, ``time`` [s] within a segment; attributes
        ``segments``, ``segment_s`` [s] and ``record`` (what the record is: see the module
        docstring).

    Raises
    ------
    ConfigError
        A rate that is not a finite number or at which the linearised motion is not stable, a
        bad ``segments``, a segment shorter than a step or not a whole number of saved samples,
        or options that :func:`~saddlectl.simulator.core.simulate` refuses.
    """
    if isinstance(omega_rad_s, bool) or not isinstance(omega_rad_s, int | float | np.floating) \
            or not math.isfinite(omega_rad_s):
        raise ConfigError(f"omega_rad_s: got {show_value(omega_rad_s)}, expected a finite constant "
                          "rate [rad/s]")
    segments = count("segments", segments, minimum=1)
    save_every = count("save_every", save_every, minimum=1)
    for name in ("initial", "n_particles", "omega", "controller"):
        if name in options:
            raise ConfigError(f"{name}: not an option of simulate_record (a record starts from the "
                              "stationary state of one particle at a constant rate)")
    if isinstance(duration_s, bool) or not isinstance(duration_s, int | float | np.floating) \
            or not math.isfinite(duration_s) or duration_s <= 0:
        raise ConfigError(f"duration_s: got {show_value(duration_s)}, expected a finite time > 0 s")
    segment_s = duration_s / segments
    if isinstance(dt_s, str) and dt_s == "auto":
        dt_s = auto_step(model, Drive.coerce(float(omega_rad_s)), segment_s)
    if isinstance(dt_s, int | float | np.floating) and not isinstance(dt_s, bool) and dt_s > 0:
        samples = segment_s / (dt_s * save_every)
        if not abs(samples - round(samples)) <= 1e-6 * max(1.0, samples) or round(samples) < 1:
            raise ConfigError(f"segments: got {segments}, giving segments of {segment_s:.6g} s, "
                              f"{samples:.6g} saved samples of dt_s * save_every = "
                              f"{dt_s * save_every:.6g} s; expected a whole number >= 1 of them")
    seed = count("seed", seed, minimum=0)
    # the starts' seed: the child after all that simulate spawns (particles, initial state,
    # measurement noise, technical noise)
    starts = stationary_states(model, float(omega_rad_s), segments, recoil=recoil,
                               seed=np.random.SeedSequence(seed, spawn_key=(2 * segments + 2,)))
    ds = simulate(model, omega=float(omega_rad_s), duration_s=segment_s, dt_s=dt_s,
                  n_particles=segments, seed=seed, plant=plant, save_every=save_every,
                  initial=starts, recoil=recoil, **options)
    ds = ds.rename({"particle": "segment"})
    ds.attrs.update(segments=segments, segment_s=segment_s, record=(
        f"{segments} independent segments of {segment_s:.6g} s (not one continuous trajectory), "
        "each from the stationary state of the linearised motion"))
    return ds
