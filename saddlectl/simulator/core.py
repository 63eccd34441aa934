"""The nonlinear stochastic plant simulator: ensembles, Omega(t) schedules, feedback in the loop."""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import xarray as xr
from tqdm.auto import tqdm

from saddlectl.config.loading import show_value
from saddlectl.drive import Drive
from saddlectl.errors import ConfigError
from saddlectl.frames import lab_to_rotating
from saddlectl.physics.setup_noise import force_noise_psd, imprecision_psd
from saddlectl.simulator import kernels
from saddlectl.simulator.plant import plant_function, thermal_initial_states

MAX_SAVED_BYTES = 4e9
DEFAULT_CHUNK_STEPS = 4096


def simulate(model, *, omega, duration_s: float, dt_s: float, n_particles: int, seed: int,
             plant: str = "full", save_every: int = 1, initial=None, controller=None,
             escape_radius_m: float | None = None, integrator: str = "sra3",
             recoil: bool | None = None, sample_rate_hz: float | None = None,
             delay_samples: int = 0, force_limit_N=None, measurement_noise: bool = True,
             show_progress: bool = False) -> xr.Dataset:
    """Simulate an ensemble of independent particles in the lab frame.

    Parameters
    ----------
    model : TrapModel
        The setup (its symbolic model provides the forces).
    omega : float, (times, values), callable or Drive
        Rotation rate Omega(t) [rad/s]; theta(t) is its exact integral (see
        :class:`~saddlectl.drive.Drive`, built by :meth:`Drive.coerce`). The plant's laser power is
        constant: a drive with power modulation is refused.
    duration_s, dt_s : float
        Simulated time and integrator step [s].
    n_particles : int
        Ensemble size.
    seed : int
        Root seed; particle i uses the i-th spawned child, independent of thread count.
    plant : {"full", "linear"}
        Full nonlinear optical force, or its linearization about the equilibrium.
    save_every : int
        Store every n-th step (the initial state is always stored).
    initial : ndarray (n_particles, 6), optional
        Lab-frame initial states [m, m/s]; default: thermal state of the Gaussian tweezer of the same
        power at z_eq (:func:`~saddlectl.simulator.plant.thermal_initial_states`).
    controller : Controller, optional
        Called at ``sample_rate_hz`` with measured lab positions; returns lab forces [N].
    escape_radius_m : float, optional
        A particle farther than this from the equilibrium is flagged and no longer integrated
        (default 3 waists).
    integrator : {"sra3", "sra1"}
        Stochastic Runge–Kutta scheme for additive noise (see :mod:`saddlectl.simulator.kernels`).
    recoil : bool, optional
        Add photon-recoil force noise (default: the setup's ``forces.photon_recoil``).
    sample_rate_hz : float, optional
        Controller rate [Hz]; rounded to an integer number of integrator steps.
    delay_samples : int
        Forces computed at sample k are applied from sample k + delay_samples on.
    force_limit_N : float or 3 floats, optional
        Clip the controller's force per axis to +-limit [N].
    measurement_noise : bool
        Add white imprecision noise (from the setup's detection efficiencies) to y.
    show_progress : bool
        Draw a progress bar.

    Returns
    -------
    xarray.Dataset
        ``position``, ``velocity`` (time, particle, axis) [m, m/s] in the lab frame, NaN after an
        escape; ``survived`` (particle), ``escape_time`` (particle) [s], NaN if none; coordinates
        ``time`` [s], ``theta`` [rad], ``omega`` [rad/s] on the saved times; attribute
        ``schedule`` is the drive's description.

    Raises
    ------
    ConfigError
        Bad sizes, steps, plant or integrator, a bad ``omega``, or a drive with power modulation.
    """
    n_particles = _count("n_particles", n_particles, minimum=1)
    save_every = _count("save_every", save_every, minimum=1)
    seed = _count("seed", seed, minimum=0)
    for name, value in (("dt_s", dt_s), ("duration_s", duration_s)):
        if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer) \
                or not math.isfinite(value) or value <= 0:
            raise ConfigError(f"{name}: got {show_value(value)}, expected a finite time > 0 s")
    if duration_s < dt_s:
        raise ConfigError(f"duration_s: got {duration_s:.6g} s, shorter than one step dt_s = "
                          f"{dt_s:.6g} s; expected duration_s >= dt_s")
    if integrator not in kernels.TABLEAUS:
        raise ConfigError(f"integrator: got {integrator!r}, expected one of "
                          f"{', '.join(kernels.TABLEAUS)}")
    tableau = kernels.TABLEAUS[integrator]
    drive = Drive.coerce(omega)
    if drive.power_modulated:
        raise ConfigError(
            f"omega: the drive modulates the power ({drive.description}), but the simulator's "
            "plant has a constant laser power; pass a drive without power modulation "
            "(power_depth = 0)")
    _check_step(model, drive, dt_s, duration_s)
    n_steps = round(duration_s / dt_s)
    n_saved = n_steps // save_every + 1
    if n_saved * n_particles * 6 * 8 > MAX_SAVED_BYTES:
        raise ConfigError(f"save_every: storing {n_saved} x {n_particles} states needs more than "
                          f"{MAX_SAVED_BYTES / 1e9:.0f} GB; increase save_every")
    run_chunk = kernels.stepper(plant_function(model, plant), tableau)

    root = np.random.SeedSequence(seed)
    children = root.spawn(n_particles + 2)
    if initial is None:
        states = thermal_initial_states(model, np.random.default_rng(children[-1]), n_particles)
    else:
        states = np.array(initial, float, copy=True)
        if states.shape != (n_particles, 6):
            raise ConfigError(f"initial: expected shape ({n_particles}, 6), got {states.shape}")
    rng_states = kernels.seed_rng_states(children[:n_particles])
    measure_rng = np.random.default_rng(children[-2])

    diffusion = np.sqrt(force_noise_psd(model, recoil)) / model.mass_kg * np.ones(3)
    center = model.equilibrium_state[:3].copy()
    radius = 3.0 * model.beam.waist_m if escape_radius_m is None else float(escape_radius_m)
    saved = np.full((n_saved, n_particles, 6), np.nan)
    saved[0] = states
    alive = np.ones(n_particles, dtype=np.bool_)
    escape_step = np.full(n_particles, -1, dtype=np.int64)
    forces = np.zeros((n_particles, 3))
    c0 = np.asarray(tableau.c0)

    if controller is not None:
        if sample_rate_hz is None or sample_rate_hz <= 0:
            raise ConfigError("sample_rate_hz: a controller needs a positive sample rate")
        chunk = max(1, round(1.0 / (sample_rate_hz * dt_s)))
        sample_dt = chunk * dt_s
        noise_std = (np.sqrt(imprecision_psd(model) / sample_dt) if measurement_noise
                     and model.setup.detection is not None else np.zeros(3))
        limit = None if force_limit_N is None else np.broadcast_to(
            np.asarray(force_limit_N, float), (3,))
        pending: deque[np.ndarray] = deque([np.zeros((n_particles, 3))] * int(delay_samples))
        controller.reset()
    else:
        chunk = DEFAULT_CHUNK_STEPS

    step = 0
    bar = tqdm(total=n_steps, desc=f"simulate {plant}", disable=not show_progress, leave=False,
               unit="step", unit_scale=True)
    while step < n_steps and alive.any():
        if controller is not None:
            y = states[:, :3] + measure_rng.normal(size=(n_particles, 3)) * noise_std
            y[~alive] = np.nan
            command = np.asarray(controller.step(step * dt_s, y), float)
            if command.shape != (n_particles, 3):
                raise ConfigError(f"controller.step returned shape {command.shape}, expected "
                                  f"({n_particles}, 3)")
            if limit is not None:
                command = np.clip(command, -limit, limit)
            pending.append(command)
            forces = pending.popleft()
        n = min(chunk, n_steps - step)
        times = (step + np.arange(n)[:, None] + c0[None, :]) * dt_s
        thetas = drive.theta(times)
        run_chunk(states, alive, escape_step, step, n, dt_s, thetas, np.ascontiguousarray(forces),
                  diffusion, rng_states, center, radius**2, save_every, saved, 0, kernels.NO_NOISE)
        step += n
        bar.update(n)
    bar.close()

    times = np.arange(n_saved) * save_every * dt_s
    escape_time = np.where(escape_step >= 0, escape_step * dt_s, np.nan)
    return xr.Dataset(
        {
            "position": (("time", "particle", "axis"), saved[:, :, :3], {"units": "m",
                         "long_name": "lab-frame position"}),
            "velocity": (("time", "particle", "axis"), saved[:, :, 3:], {"units": "m/s",
                         "long_name": "lab-frame velocity"}),
            "survived": (("particle",), escape_step < 0, {"units": "1"}),
            "escape_time": (("particle",), escape_time, {"units": "s"}),
        },
        coords={
            "time": ("time", times, {"units": "s"}),
            "particle": ("particle", np.arange(n_particles), {"units": "1"}),
            "axis": ("axis", ["x", "y", "z"], {"units": "1"}),
            "theta": ("time", drive.theta(times), {"units": "rad"}),
            "omega": ("time", drive.omega(times), {"units": "rad/s"}),
        },
        attrs={"plant": plant, "integrator": integrator, "dt_s": dt_s, "seed": int(seed),
               "escape_radius_m": radius, "z_eq_m": float(center[2]),
               "schedule": drive.description, "save_every": int(save_every)},
    )


#: at least this many integrator steps per half-turn pi/Omega of the saddle
MIN_STEPS_PER_HALF_TURN = 8
#: largest dt x (fastest rate of the linearised motion) the integrator is used at
MAX_STEP_RATE = 0.5


def _count(name: str, value, *, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ConfigError(f"{name}: got {show_value(value)}, expected an integer >= {minimum}")
    return int(value)


def _check_step(model, drive: Drive, dt_s: float, duration_s: float) -> None:
    """Refuse a step that is not small against a half-turn pi/Omega and the fastest mode.

    The fastest rate of the motion about the saddle is bounded by ``|Omega| + max_i |omega_i|``
    (the focal curvatures, rotating-frame modes seen from the lab); ``|Omega|`` is the largest rate
    of the drive over the run (sampled for a callable).
    """
    times = np.linspace(0.0, duration_s, 1025)
    omega_max = float(np.max(np.abs(drive.omega(times))))
    if not math.isfinite(omega_max):
        raise ConfigError(f"omega: the drive gives {omega_max} rad/s, expected finite rates")
    curvature = math.sqrt(max(abs(w2) for w2 in model.focal_stiffness()))
    limits = [(MAX_STEP_RATE / (omega_max + curvature), "the fastest mode")]
    if omega_max > 0:
        limits.append((math.pi / omega_max / MIN_STEPS_PER_HALF_TURN,
                       f"{MIN_STEPS_PER_HALF_TURN} steps per half-turn pi/Omega"))
    limit, reason = min(limits)
    if dt_s > limit:
        raise ConfigError(f"dt_s: got {dt_s:.3g} s, too large for this motion (Omega up to "
                          f"{omega_max:.3g} rad/s, focal curvature {curvature:.3g} rad/s): "
                          f"{reason} needs dt_s <= {limit:.3g} s")


def to_rotating_frame(ds: xr.Dataset) -> xr.Dataset:
    """Positions and velocities in the frame co-rotating with the saddle (x' = x cos theta + y sin theta).

    v' = R^T v - Omega z_hat x r', with theta and Omega taken from the dataset's coordinates.
    """
    r_rot, v_rot = lab_to_rotating(ds["position"].values, ds["velocity"].values,
                                   ds["theta"].values[:, None], ds["omega"].values[:, None])
    out = ds.copy()
    out["position"] = (ds["position"].dims, r_rot,
                       {"units": "m", "long_name": "rotating-frame position"})
    out["velocity"] = (ds["velocity"].dims, v_rot,
                       {"units": "m/s", "long_name": "rotating-frame velocity"})
    out["axis"] = ("axis", ["xp", "yp", "z"], {"units": "1"})
    out.attrs["frame"] = "rotating"
    return out


def radial_distance(ds: xr.Dataset) -> xr.DataArray:
    """Transverse distance sqrt(x^2 + y^2) [m] from the axis."""
    pos = ds["position"]
    r = np.hypot(pos.sel(axis="x"), pos.sel(axis="y"))
    r.attrs["units"] = "m"
    return r


