"""The nonlinear stochastic plant simulator: ensembles, Omega(t) schedules, feedback in the loop.

Release. A drive with a light-off time (``Drive.power_off_s``, e.g. a
:class:`~saddlectl.protocols.protocol.Protocol` with ``light_off_s``) is simulated as free flight
from then on: the power factor, which scales the optical force of every plant (full, linear,
vectorial surrogate), is 0, and the force noise is the gas's alone (no photon recoil). The
light-off time is rounded to the integrator's step grid: the steps from ``round(t_off / dt_s)`` on
are dark at every stage, the integration is split there (the diffusion is constant per call of
the stepper) and the gas-only diffusion is used after it.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections import deque

import numpy as np
import xarray as xr
from tqdm.auto import tqdm

from saddlectl.checks import count, finite_array, positive_number
from saddlectl.drive import Drive
from saddlectl.errors import ConfigError, ConfigWarning, show_value
from saddlectl.frames import lab_to_rotating
from saddlectl.linear.gaussian import white_force_psd
from saddlectl.physics.technical_noise import technical_noise as setup_technical_noise
from saddlectl.simulator import kernels
from saddlectl.simulator.plant import plant_function, thermal_initial_states

MAX_SAVED_BYTES = 4e9
#: the most integrator steps one run may take (1e12: more than a day at 1e7 steps/s)
MAX_STEPS = 1e12
#: the most particles of one ensemble
MAX_PARTICLES = 10**9
#: the largest escape radius [m] (beyond it "escaped" means nothing for a micrometre trap)
MAX_ESCAPE_RADIUS_M = 1.0
DEFAULT_CHUNK_STEPS = 4096
#: At most this many technical-noise values (4 per particle and step) are drawn at a time.
MAX_NOISE_VALUES = 2**21


def simulate(model, *, omega, duration_s: float, dt_s: float | str, n_particles: int, seed: int,
             plant: str = "full", save_every: int = 1, initial=None, controller=None,
             escape_radius_m: float | None = None, integrator: str = "sra3",
             recoil: bool | None = None, sample_rate_hz: float | None = None,
             delay_samples: int = 0, force_limit_N=None, measurement_noise: bool = True,
             ellipticity: float | None = None, technical_noise=True, surrogate=None,
             show_progress: bool = False) -> xr.Dataset:
    """Simulate an ensemble of independent particles in the lab frame.

    Parameters
    ----------
    model : TrapModel
        The setup (its symbolic model provides the forces).
    omega : float, (times, values), callable or Drive
        Rotation rate Omega(t) [rad/s]; theta(t) is its exact integral (see
        :class:`~saddlectl.drive.Drive`, built by :meth:`Drive.coerce`); a drive's power factor
        p(t) = P(t) / P (:meth:`Drive.power_scale`) scales the optical force. A drive's light-off
        time ``power_off_s`` is rounded to the step grid, ``k_off = round(power_off_s / dt_s)``:
        the steps from k_off on have no optical force (p = 0 at every stage) and no recoil noise
        (gas noise only); the steps before it are lit throughout. (A power modulation scales the
        optical force only: the recoil noise stays that of the mean power while the light is on.)
    duration_s : float
        Simulated time [s].
    dt_s : float or "auto"
        Integrator step [s]; ``"auto"``: the largest step of :func:`auto_step` (verified by the
        ``step_convergence`` study to reproduce survival, escape times and second moments within
        2 % in the paper's regimes), rounded so that it divides the run (and the controller's
        sample period).
    n_particles : int
        Ensemble size.
    seed : int
        Root seed; particle i uses the i-th spawned child, independent of thread count.
    plant : {"full", "linear"}
        Full nonlinear optical force, or its linearization about the equilibrium.
    save_every : int
        Store every n-th step (the initial state is always stored).
    initial : ndarray (n_particles, 6), optional
        Lab-frame initial states [m, m/s], finite; default: thermal state of the Gaussian tweezer of the same
        power at z_eq (:func:`~saddlectl.simulator.plant.thermal_initial_states`).
    controller : Controller, optional
        Called at ``sample_rate_hz`` with measured lab positions; returns lab forces [N].
    escape_radius_m : float, optional
        A particle farther than this (a finite radius > 0) from the equilibrium is flagged and no
        longer integrated (default 3 waists). With the vectorial field a particle also escapes
        when it leaves the region of the force surrogate (an ellipsoid; with ``escape_radius_m``
        its semi-axes are capped at that radius).
    integrator : {"sra3", "sra1"}
        Stochastic Runge–Kutta scheme for additive noise (see :mod:`saddlectl.simulator.kernels`).
    recoil : bool, optional
        Add photon-recoil force noise while the light is on (default: the setup's
        ``forces.photon_recoil``).
    sample_rate_hz : float, optional
        Controller rate [Hz], finite and > 0: a sample every whole number ``1 / (sample_rate_hz
        dt_s)`` of integrator steps (within :data:`SAMPLE_RATE_RTOL`; anything else, a rate above
        ``1 / dt_s`` included, is refused rather than rounded).
    delay_samples : int
        Forces computed at sample k are applied from sample k + delay_samples on (an integer >= 0).
    force_limit_N : float or 3 floats, optional
        Clip the controller's force per axis to +-limit [N] (finite, > 0).
    measurement_noise : bool
        Add white imprecision noise (from the setup's detection efficiencies) to y.
    ellipticity : float, optional
        Lab-fixed ellipticity e = (w0x - w0y) / (w0x + w0y) of the focal spot [1], in (-1, 1)
        (default: the setup's ``beam.ellipticity``); the force is that of
        :func:`~saddlectl.symbolic.casadi_model.perturbed_optical_force`.
    technical_noise : bool or TechnicalNoise
        Per-particle laser phase noise, relative intensity noise and pointing (beam offsets):
        ``True`` applies the setup's (:func:`saddlectl.physics.technical_noise.technical_noise`)
        when it is active, ``False`` none; or an object with ``active`` and
        ``generator(dt_s=, duration_s=, seed_sequences=)`` whose ``draw(n_steps)`` returns
        (n_steps, n_particles, 4) values per step: phase [rad] added to theta, relative intensity
        eps [1] (power factor p(t) (1 + eps)), dx, dy [m]. Its streams are seeded from
        ``n_particles`` further children of the root seed (spawned after those of the particles,
        so the other random numbers do not change). With technical noise the stepper evaluates
        the time-dependent part of the force per particle (slower; see
        :mod:`saddlectl.simulator.kernels`).
    surrogate : ForceSurrogate, optional
        For the vectorial field (``beam.focusing.model: vectorial``): the polynomial surrogate of
        its force the full plant integrates (default: degree 8 in the default region, see
        :mod:`saddlectl.simulator.force_surrogate`); the linear plant uses the exact first-order
        expansion in the same region.
    show_progress : bool
        Draw a progress bar.

    Returns
    -------
    xarray.Dataset
        ``position``, ``velocity`` (time, particle, axis) [m, m/s] in the lab frame, NaN after an
        escape; ``survived`` (particle), ``escape_time`` (particle) [s], NaN if none; coordinates
        ``time`` [s], ``theta`` [rad], ``omega`` [rad/s], ``power_scale`` [1] on the saved times
        (0 from the rounded light-off time on); attributes ``schedule`` (the drive's description,
        power modulation and rounded light-off time included), ``light_off_s`` (the light-off time
        on the step grid [s], NaN when the light stays on),
        ``ellipticity``, ``technical_noise`` (its description, or ``"none"``), ``force_model``
        (the exact field, or the surrogate's description with its stated error) and
        ``escape_semi_axes_m`` (the escape region: a sphere's radius three times, or the
        surrogate's ellipsoid).

    Raises
    ------
    ConfigError
        Bad sizes, steps, plant, integrator or ellipticity, a bad ``omega`` (a bool included), a
        non-finite ``initial`` or one of another shape, an ``escape_radius_m``, ``force_limit_N`` or
        ``sample_rate_hz`` that is not finite and > 0, a sample period that is not a whole number
        of steps, a negative ``delay_samples``, or a technical-noise source that is not one or
        draws arrays of the wrong shape.
    """
    n_particles = count("n_particles", n_particles, minimum=1, maximum=MAX_PARTICLES)
    save_every = count("save_every", save_every, minimum=1, maximum=int(MAX_STEPS))
    seed = count("seed", seed, minimum=0)
    delay_samples = count("delay_samples", delay_samples, minimum=0)
    drive = Drive.coerce(omega)
    if sample_rate_hz is not None:
        sample_rate_hz = positive_number("sample_rate_hz", sample_rate_hz, unit="Hz")
    if escape_radius_m is not None:
        escape_radius_m = positive_number("escape_radius_m", escape_radius_m, unit="m")
        if escape_radius_m > MAX_ESCAPE_RADIUS_M:
            raise ConfigError(f"escape_radius_m: got {escape_radius_m:.3g} m, expected at most "
                              f"{MAX_ESCAPE_RADIUS_M:g} m (a trap is micrometres wide)")
    limit = None if force_limit_N is None else _force_limit(force_limit_N)
    if isinstance(dt_s, str) and dt_s == "auto":
        dt_s = auto_step(model, drive, duration_s, sample_rate_hz=sample_rate_hz)
    for name, value in (("dt_s", dt_s), ("duration_s", duration_s)):
        if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer) \
                or not math.isfinite(value) or value <= 0:
            also = ' or "auto"' if name == "dt_s" else ""
            raise ConfigError(f"{name}: got {show_value(value)}, expected a finite time > 0 s{also}")
    if sample_rate_hz is not None:
        check_sample_rate(sample_rate_hz, dt_s)
    if duration_s < dt_s:
        raise ConfigError(f"duration_s: got {duration_s:.6g} s, shorter than one step dt_s = "
                          f"{dt_s:.6g} s; expected duration_s >= dt_s")
    if not duration_s / dt_s <= MAX_STEPS:
        raise ConfigError(f"duration_s: got {duration_s:.6g} s with dt_s = {dt_s:.6g} s, "
                          f"{duration_s / dt_s:.3g} steps; expected at most {MAX_STEPS:.0e} steps")
    if integrator not in kernels.TABLEAUS:
        raise ConfigError(f"integrator: got {integrator!r}, expected one of "
                          f"{', '.join(kernels.TABLEAUS)}")
    tableau = kernels.TABLEAUS[integrator]
    noise_source = _technical_noise_source(model, technical_noise)
    if noise_source is not None:
        _warn_noise(noise_source, dt_s, duration_s)
    _check_step(model, drive, dt_s, duration_s)
    n_steps = round(duration_s / dt_s)
    # the light-off time on the step grid: steps >= off_step are dark (no force, no recoil)
    off_step = None if drive.power_off_s is None else round(drive.power_off_s / dt_s)
    lit = drive.with_power_off(None)  # the power factor while the light is on
    if off_step is not None:
        drive = drive.with_power_off(off_step * dt_s)
    n_saved = n_steps // save_every + 1
    if n_saved * n_particles * 6 * 8 > MAX_SAVED_BYTES:
        raise ConfigError(f"save_every: storing {n_saved:.3g} x {n_particles:.3g} states needs more than "
                          f"{MAX_SAVED_BYTES / 1e9:.0f} GB; increase save_every")
    e = model.setup.beam.ellipticity if ellipticity is None else ellipticity
    plant_rhs = plant_function(model, plant, ellipticity=e, surrogate=surrogate)
    e = plant_rhs.ellipticity
    run_chunk = kernels.stepper(plant_rhs, tableau, per_particle=noise_source is not None)

    # the root seed's children: one per particle (its stream), then those of the measurement
    # and of the initial states; the technical noise's streams are spawned after them
    root = np.random.SeedSequence(seed, n_children_spawned=n_particles + 2)
    if noise_source is not None:
        noise_stream = noise_source.generator(dt_s=dt_s, duration_s=duration_s,
                                              seed_sequences=root.spawn(n_particles))
        max_run = max(1, MAX_NOISE_VALUES // (kernels.N_INPUTS * n_particles))
    else:
        max_run = n_steps
    if initial is None:
        states = thermal_initial_states(
            model, np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(n_particles + 1,))),
            n_particles)
    else:
        states = finite_array("initial", initial, shape=(n_particles, 6), unit="m, m/s")
    rng_states = kernels.spawned_rng_states(seed, n_particles)
    measure_rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(n_particles,)))

    diffusion = np.sqrt(white_force_psd(model, recoil=recoil)) / model.mass_kg
    dark_diffusion = np.sqrt(white_force_psd(model, recoil=False)) / model.mass_kg
    center = model.equilibrium_state[:3].copy()
    radius = 3.0 * model.beam.waist_m if escape_radius_m is None else escape_radius_m
    semi_axes = np.full(3, radius)
    escape = {"escape_r2": radius**2, "escape_scale": None}  # a sphere
    if plant_rhs.surrogate is not None:
        semi_axes = plant_rhs.surrogate.semi_axes_m if escape_radius_m is None else np.minimum(
            plant_rhs.surrogate.semi_axes_m, radius)
        force_model = f"vectorial field: {plant_rhs.surrogate.describe()}"
        escape = {"escape_r2": 1.0, "escape_scale": 1.0 / semi_axes}  # the surrogate's ellipsoid
    else:
        force_model = "exact (paraxial field)"
    saved = np.full((n_saved, n_particles, 6), np.nan)
    saved[0] = states
    alive = np.ones(n_particles, dtype=np.bool_)
    escape_step = np.full(n_particles, -1, dtype=np.int64)
    forces = np.zeros((n_particles, 3))
    c0 = np.asarray(tableau.c0)

    if controller is not None:
        if sample_rate_hz is None:
            raise ConfigError("sample_rate_hz: got None, a controller needs a sample rate > 0 Hz")
        chunk = round(1.0 / (sample_rate_hz * dt_s))
        sample_dt = chunk * dt_s
        noise_std = (np.sqrt(model.imprecision_psd_two_sided / sample_dt) if measurement_noise
                     and model.setup.detection is not None else np.zeros(3))
        pending: deque[np.ndarray] = deque([np.zeros((n_particles, 3))] * delay_samples)
        controller.reset()
    else:
        chunk = DEFAULT_CHUNK_STEPS

    step = 0
    # (a disabled tqdm bar still costs a millisecond of serial work per call)
    bar = tqdm(total=n_steps, desc=f"simulate {plant}", leave=False, unit="step",
               unit_scale=True) if show_progress else None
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
        applied = np.ascontiguousarray(forces)
        for lo, m in _pieces(n, max_run, None if off_step is None else off_step - step):
            k = step + lo + np.arange(m)  # the steps of this piece: all lit or all dark
            times = (k[:, None] + c0[None, :]) * dt_s
            dark = off_step is not None and k[0] >= off_step
            power = np.zeros_like(times) if dark else lit.power_scale(times)
            drives = kernels.drive_inputs(drive.theta(times), power)
            extra = {} if noise_source is None else {
                "technical_noise": _draw(noise_stream, m, n_particles)}
            run_chunk(states, alive, escape_step, step + lo, m, dt_s, drives, applied,
                      dark_diffusion if dark else diffusion, rng_states, center,
                      escape["escape_r2"], save_every, saved, 0,
                      escape_scale=escape["escape_scale"], **extra)
        step += n
        if bar is not None:
            bar.update(n)
    if bar is not None:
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
            "power_scale": ("time", drive.power_scale(times), {"units": "1"}),
        },
        attrs={"plant": plant, "integrator": integrator, "dt_s": dt_s, "seed": int(seed),
               "escape_radius_m": float(semi_axes.min()), "escape_semi_axes_m": semi_axes.tolist(),
               "force_model": force_model, "z_eq_m": float(center[2]),
               "schedule": drive.description, "save_every": int(save_every),
               "light_off_s": math.nan if off_step is None else off_step * dt_s,
               "ellipticity": e, "technical_noise": _describe(noise_source)},
    )


#: at least this many integrator steps per half-turn pi/Omega of the saddle
MIN_STEPS_PER_HALF_TURN = 8
#: largest dt x (fastest rate of the linearised motion) the integrator is used at
MAX_STEP_RATE = 0.5


def _pieces(n: int, max_run: int, split: int | None):
    """(offset, length) of the stepper calls over ``n`` steps: at most ``max_run`` long, and split
    at step ``split`` of the chunk (the light-off) when it falls inside."""
    edges = set(range(0, n, max_run)) | {n}
    if split is not None and 0 < split < n:
        edges.add(split)
    edges = sorted(edges)
    return list(zip(edges[:-1], np.diff(edges).tolist(), strict=True))


#: a controller's sample period may differ from a whole number of integrator steps by this fraction
SAMPLE_RATE_RTOL = 1e-6


def check_sample_rate(sample_rate_hz: float, dt_s: float, *, rate_name: str = "sample_rate_hz",
                      dt_name: str = "dt_s") -> None:
    """A controller acts once every whole number of steps: 1 / (sample_rate_hz dt_s) an integer >= 1.

    Parameters
    ----------
    sample_rate_hz : float
        The controller's sample rate [Hz].
    dt_s : float
        The integrator's step [s].
    rate_name, dt_name : str
        The names of the two values in the message (e.g. the study parameters ``mpc.sample_rate_hz``).

    Raises
    ------
    ConfigError
        A rate above the step rate, or a sample period that is not a whole number of steps (within
        ``SAMPLE_RATE_RTOL``), with a rate and a step that would do.
    """
    with np.errstate(all="ignore"):
        steps = float(np.float64(1.0) / (np.float64(sample_rate_hz) * np.float64(dt_s)))
    if not (math.isfinite(steps) and steps <= MAX_STEPS):
        raise ConfigError(f"{rate_name}: got {sample_rate_hz:.6g} Hz with {dt_name} = {dt_s:.6g} s, a "
                          f"sample period of {steps:.3g} steps; expected between 1 and "
                          f"{MAX_STEPS:.0e} steps")
    n = max(1, round(steps))
    if abs(steps - n) > SAMPLE_RATE_RTOL * n:
        above = steps < 1
        raise ConfigError(
            f"{rate_name}: got {sample_rate_hz:.6g} Hz with {dt_name} = {dt_s:.6g} s, "
            + (f"above the step rate 1/{dt_name} = {1 / dt_s:.6g} Hz; expected at most one sample per "
               "step" if above else
               f"a sample period of {steps:.6g} steps; expected a whole number of steps")
            + f" (e.g. {rate_name} = {1 / (n * dt_s):.6g} Hz, or {dt_name} = "
              f"{1 / (max(1, math.ceil(steps)) * sample_rate_hz):.6g} s)")


def _force_limit(value) -> np.ndarray:
    """The per-axis force bound [N]: one number or three, each finite and > 0."""
    limit = finite_array("force_limit_N", value, unit="N")
    if limit.ndim > 1 or limit.size not in (1, 3):
        raise ConfigError(f"force_limit_N: got shape {limit.shape}, expected one bound or one per "
                          "lab axis (3) [N]")
    if np.any(limit <= 0):
        raise ConfigError(f"force_limit_N: got {show_value(float(limit.min()))} N, expected bounds "
                          "> 0 N (or None: no limit)")
    return np.broadcast_to(limit.reshape(-1), (3,))


def _technical_noise_source(model, technical_noise):
    """The active technical-noise source of a run, or None (see ``simulate(technical_noise=)``)."""
    if technical_noise is False or technical_noise is None:
        return None
    if technical_noise is True:
        technical_noise = setup_technical_noise(model.setup)
    if isinstance(technical_noise, bool | int | float | str) or not hasattr(technical_noise, "active") \
            or not callable(getattr(technical_noise, "generator", None)):
        raise ConfigError(f"technical_noise: got {show_value(technical_noise)}, expected True, "
                          "False or a TechnicalNoise (with .active and .generator(...))")
    return technical_noise if technical_noise.active else None


#: warn when the rotation-phase noise's variance over the simulated band exceeds this [rad^2]
PHASE_VARIANCE_WARNING_RAD2 = 0.025


#: warn when a drawn noise process misses its spectrum by more than this (relative) below 0.05 / dt
NOISE_SPECTRUM_WARNING = 0.05


def _warn_noise(noise_source, dt_s: float, duration_s: float) -> None:
    """One warning line per problem of the drawn technical noise (see ``_warn_phase_variance``)."""
    errors = getattr(noise_source, "discretization_errors", None)
    if callable(errors):
        for channel, error in errors(dt_s=dt_s, duration_s=duration_s).items():
            if error > NOISE_SPECTRUM_WARNING:
                warnings.warn(
                    f"technical_noise: the drawn {channel} noise misses its spectrum by up to "
                    f"{100 * error:.0f} % below {0.05 / dt_s:.3g} Hz (a spectrum rising up to "
                    "1/(2 dt_s) aliases into the steps, or a sharp feature); reduce dt_s or give "
                    "the spectrum a band", ConfigWarning, stacklevel=3)
    _warn_phase_variance(noise_source, dt_s, duration_s)


def _warn_phase_variance(noise_source, dt_s: float, duration_s: float) -> None:
    """One warning line when phase noise averages the saddle over angle (dt-dependent if white)."""
    spectrum = getattr(noise_source, "spectra", {}).get("rotation_phase")
    if spectrum is None:
        return
    low, high = 1.0 / duration_s, 0.5 / dt_s
    variance = float(spectrum.band_power(low, high))
    if variance > PHASE_VARIANCE_WARNING_RAD2:
        warnings.warn(
            f"technical_noise: the rotation-phase noise has a variance of {variance:.3g} rad^2 over "
            f"the simulated band [{low:.3g}, {high:.3g}] Hz; it averages the saddle over angle "
            f"(harmonic 2 by exp(-2 sigma^2) = {math.exp(-2 * variance):.3g}) and, for a spectrum "
            "that extends to the band's upper edge 1/(2 dt_s), depends on dt_s; give "
            "noise.rotation_phase a band (linear predictions need (2 sigma)^2 << 1)",
            ConfigWarning, stacklevel=4)


def _draw(stream, n_steps: int, n_particles: int) -> np.ndarray:
    """The next ``n_steps`` technical-noise values of every particle, checked."""
    values = np.ascontiguousarray(np.asarray(stream.draw(n_steps), dtype=float))
    expected = (n_steps, n_particles, kernels.N_INPUTS)
    if values.shape != expected:
        raise ConfigError(f"technical_noise: draw({n_steps}) returned shape {values.shape}, "
                          f"expected {expected} (phase, rin, dx, dy per step and particle)")
    if not np.all(np.isfinite(values)):
        raise ConfigError("technical_noise: draw returned non-finite values")
    return values


def _describe(noise_source) -> str:
    """One line naming the technical noise applied (its channels' spectra), or ``"none"``."""
    if noise_source is None:
        return "none"
    text = getattr(noise_source, "description", None)
    spectra = getattr(noise_source, "spectra", None)
    if text is None and isinstance(spectra, dict):
        text = "; ".join(f"{name}: {getattr(spectrum, 'description', spectrum)}"
                         for name, spectrum in spectra.items())
    return str(text or type(noise_source).__name__)


#: ``dt_s="auto"``: step x (largest drive rate + largest focal curvature): 20 ns for Table I at
#: 1.6 Omega_c, 46 ns at 0.1 Omega_c; the ``step_convergence`` study verifies these steps (2 %).
AUTO_STEP_RATE = 0.09


def _fastest_rates(model, drive: Drive, duration_s: float) -> tuple[float, float]:
    """(largest |Omega| of the drive over the run, largest focal curvature) [rad/s]."""
    times = np.linspace(0.0, float(duration_s), 1025)
    omega_max = float(np.max(np.abs(drive.omega(times))))
    if not math.isfinite(omega_max):
        raise ConfigError(f"omega: the drive gives {omega_max} rad/s, expected finite rates")
    return omega_max, _focal_curvature(model)


@functools.lru_cache(maxsize=32)
def _focal_curvature(model) -> float:
    """Largest focal curvature sqrt(max |omega_i^2|) [rad/s] of a model (30 ms for a vectorial
    focus: computed once per model object)."""
    return math.sqrt(max(abs(w2) for w2 in model.focal_stiffness()))


def auto_step(model, drive, duration_s: float, *, sample_rate_hz: float | None = None) -> float:
    """The step ``dt_s="auto"`` [s]: :data:`AUTO_STEP_RATE` / (max |Omega| + max curvature).

    Also at most 1/16 of a half-turn pi/Omega; then shortened so that an integer number of steps
    fills ``duration_s`` and, with a controller at ``sample_rate_hz``, its sample period.
    """
    if isinstance(duration_s, bool) or not isinstance(duration_s, int | float | np.floating) \
            or not math.isfinite(duration_s) or duration_s <= 0:
        raise ConfigError(f"duration_s: got {show_value(duration_s)}, expected a finite time > 0 s")
    omega_max, curvature = _fastest_rates(model, Drive.coerce(drive), duration_s)
    step = AUTO_STEP_RATE / (omega_max + curvature)
    if omega_max > 0:
        step = min(step, math.pi / omega_max / (2 * MIN_STEPS_PER_HALF_TURN))
    if sample_rate_hz:
        return 1.0 / (sample_rate_hz * math.ceil(1.0 / (sample_rate_hz * step)))
    return duration_s / math.ceil(duration_s / step)


def _check_step(model, drive: Drive, dt_s: float, duration_s: float) -> None:
    """Refuse a step that is not small against a half-turn pi/Omega and the fastest mode.

    The fastest rate of the motion about the saddle is bounded by ``|Omega| + max_i |omega_i|``
    (the focal curvatures, rotating-frame modes seen from the lab); ``|Omega|`` is the largest rate
    of the drive over the run (sampled for a callable).
    """
    omega_max, curvature = _fastest_rates(model, drive, duration_s)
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


