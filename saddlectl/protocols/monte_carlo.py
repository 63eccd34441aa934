"""Monte Carlo verification of a protocol on the nonlinear simulator against its linear prediction.

The ensemble starts from N(s_eq, P0) (the same P0 as the prediction), runs the protocol (and
optionally an extension at its final Omega) and is compared with the predicted lab-frame position
spreads at every snapshot. The standard deviation of a Gaussian sample of n has a relative
standard error of 1/sqrt(2 (n - 1)); the linear prediction is declared to fail at the first
snapshot where a lab axis deviates by more than ``sigmas`` of that error (and 5 %, so that
sub-percent nonlinear corrections of very large ensembles are not flagged). A released protocol
(``light_off_s``) is simulated with the light off from then on (its drive carries the light-off
time; see :func:`saddlectl.simulator.simulate`); pass its prediction from
:meth:`~saddlectl.linear.gaussian.LinearGaussianModel.propagate`, which releases it too.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr

from saddlectl.linear.gaussian import LinearGaussianModel
from saddlectl.protocols.gaussian import peak_separation_m
from saddlectl.protocols.protocol import Protocol
from saddlectl.simulator import simulate

AXES = ("x", "y", "z")


def verify(lgm: LinearGaussianModel, protocol: Protocol, covariance0: np.ndarray,
           predicted_cov, *, n_particles: int, seed: int, dt_s: float, plant: str = "full",
           extend_s: float = 0.0, n_snapshots: int = 60, linear_fraction: float = 0.1,
           sigmas: float = 3.0, controller=None, sample_rate_hz: float | None = None,
           show_progress: bool = False) -> xr.Dataset:
    """Simulate the protocol and compare the position spreads with the prediction.

    Parameters
    ----------
    predicted_cov : callable
        ``predicted_cov(times_s) -> (n, 6, 6)`` lab covariances of the linear prediction.
    n_particles, seed, dt_s, plant : see :func:`saddlectl.simulator.simulate`
    extend_s : float
        Time [s] simulated beyond T (Omega held at its final value) to find where the linear
        prediction fails.
    n_snapshots : int
        Number of compared times (evenly spaced in the number of integrator steps).
    linear_fraction : float
        Radius of the linear region in units of the peak separation (for the escape fraction).
    controller, sample_rate_hz : optional
        Feedback in the loop (see :func:`saddlectl.simulator.simulate`).

    Returns
    -------
    xarray.Dataset
        ``simulated_std``, ``predicted_std``, ``std_ratio``, ``std_ratio_sigma`` (time, axis) [m,
        m, 1, 1], ``alive_fraction`` (time), ``outside_linear_fraction`` (time, from the particles
        alive) and attributes ``survival_fraction`` (at T), ``linear_failure_time_s`` (NaN if the
        prediction holds throughout) and the protocol's T.
    """
    total = protocol.duration_s + extend_s
    n_steps = round(total / dt_s)
    save_every = max(1, n_steps // n_snapshots)
    if sample_rate_hz is not None:  # snapshots on controller samples (where feedback predictions live)
        chunk = max(1, round(1.0 / (sample_rate_hz * dt_s)))
        save_every = max(chunk, save_every // chunk * chunk)
    initial = lgm.sample_initial_states(covariance0, n_particles,
                                        np.random.SeedSequence(seed).spawn(1)[0])
    ds = simulate(lgm.model, omega=protocol.schedule, duration_s=total, dt_s=dt_s,
                  n_particles=n_particles, seed=seed, plant=plant, save_every=save_every,
                  initial=initial, controller=controller, sample_rate_hz=sample_rate_hz,
                  force_limit_N=protocol.force_limit_N if controller is not None else None,
                  show_progress=show_progress)
    times = ds.time.values
    dev = ds.position.values - lgm.equilibrium[:3]
    alive = np.isfinite(dev[:, :, 0])
    count = alive.sum(axis=1)
    sim_std = np.sqrt(np.nanmean(dev**2, axis=1))  # about the equilibrium (zero-mean prediction)
    pred = np.sqrt(np.einsum("tii->ti", np.asarray(predicted_cov(times))[:, :3, :3]))
    ratio = sim_std / pred
    rel_sigma = 1.0 / np.sqrt(2.0 * np.maximum(count - 1, 1))[:, None] * np.ones((1, 3))
    bad = (np.abs(ratio - 1.0) > np.maximum(sigmas * rel_sigma, 0.05)) | (count[:, None] < 2)
    failing = np.nonzero(bad.any(axis=1))[0]
    radius = linear_fraction * peak_separation_m(lgm.model)
    outside = (np.where(alive, np.hypot(dev[:, :, 0], dev[:, :, 1]) > radius, False).sum(1)
               / np.maximum(count, 1))
    i_t = int(np.argmin(np.abs(times - protocol.duration_s)))
    return xr.Dataset(
        {"simulated_std": (("time", "axis"), sim_std, {"units": "m"}),
         "predicted_std": (("time", "axis"), pred, {"units": "m"}),
         "std_ratio": (("time", "axis"), ratio, {"units": "1"}),
         "std_ratio_sigma": (("time", "axis"), rel_sigma, {"units": "1"}),
         "alive_fraction": (("time",), count / n_particles, {"units": "1"}),
         "outside_linear_fraction": (("time",), outside, {"units": "1"})},
        coords={"time": ("time", times, {"units": "s"}),
                "axis": ("axis", list(AXES), {"units": "1"})},
        attrs={"survival_fraction": float(count[i_t] / n_particles),
               "index_at_T": i_t, "time_at_T_s": float(times[i_t]),
               "linear_failure_time_s": float(times[failing[0]]) if failing.size else math.nan,
               "linear_radius_m": radius, "n_particles": n_particles, "plant": plant,
               "sigmas": sigmas},
    )

