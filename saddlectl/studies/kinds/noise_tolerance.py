"""Study kind ``noise_tolerance``: how much laser noise the trap tolerates, per source and frequency.

For the setup's pressure at ``omega_ratio`` x Omega_c, from the linearised trap
(:mod:`saddlectl.stability.noise_response`):

* **white tolerances**: the largest white one-sided PSD of relative intensity noise [1/Hz],
  rotation phase noise [rad^2/Hz] and pointing noise [m^2/Hz per transverse axis, both axes] that
  keeps every normal mode's heating below ``target_heating_quanta_per_s`` at the reference state,
  and (multiplicative sources) below the mean-square stability limit: exact periodic results;
* **narrow-band tolerances**: the same for noise confined to one band of a log grid, against the
  band's centre frequency (second-order result, ideal trap; a line where the band holds a sum or
  difference of mode frequencies, for pointing the mode frequencies shifted by +-Omega), with the
  mean-square stability limit of that band for the multiplicative sources;
* the setup's own ``noise:`` spectra, if given, drawn on the figure with the heating they cause.

Heating is evaluated at the reference state: ``reference_occupation`` quanta in every mode (0: the
ground state, what a quantum experiment cools to) or, if omitted, the stationary state of the
setup without technical noise (gas and recoil only, no feedback). Multiplicative noise heats in
proportion to the state's energy, so the tolerance depends on that choice.

The optional check runs the simulator with white noise of each source at ``check_fraction`` of its
stationary-variance scale and compares the stationary lab-frame position variances with the
prediction (linear and full plant). The phase noise of the check is white up to 2.5 x the highest
transition frequency only (white up to the simulator's 1/(2 dt) its variance S / (2 dt) would
depend on the step), and predicted by the second-order result with that band's variance.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field, model_validator

from saddlectl.errors import ConfigError, SolverError
from saddlectl.physics.technical_noise import Spectrum, technical_noise
from saddlectl.quantum.gaussian_states import thermal_state
from saddlectl.quantum.normal_modes import MODE_NAMES, normal_modes
from saddlectl.stability import coloured_noise as cn
from saddlectl.stability import noise_model as nm
from saddlectl.stability import noise_response as nr
from saddlectl.stability.tolerance import band_tolerances, white_tolerances
from saddlectl.studies.executors import TaskFailure
from saddlectl.studies.figures import Figures, new_figure
from saddlectl.studies.map_tasks import StationaryNoiseRun, stationary_variances
from saddlectl.studies.param_checks import OMEGA_RATIO_MAX, Plant
from saddlectl.studies.registry import StudyKind, register

#: one-sided PSD units of the sources, for labels and summary keys
UNITS = {"relative_intensity": "1/Hz", "rotation_phase": "rad^2/Hz", "pointing": "m^2/Hz"}
#: the same units in the figures' math text
_SHOWN_UNITS = {"relative_intensity": "Hz$^{-1}$", "rotation_phase": "rad$^2$/Hz", "pointing": "m$^2$/Hz"}
SUMMARY_KEYS = {"relative_intensity": "rin_tolerance_per_hz",
                "rotation_phase": "phase_noise_tolerance_rad2_per_hz",
                "pointing": "pointing_tolerance_m2_per_hz"}


class NoiseToleranceParams(BaseModel):
    """Parameters of a ``noise_tolerance`` study."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    omega_ratio: float = Field(default=1.5, gt=1.0, le=OMEGA_RATIO_MAX,
                               description="Omega / Omega_c (closed form)")
    target_heating_quanta_per_s: float = Field(
        default=1.0e3, gt=0, description="largest accepted heating rate of any mode [quanta/s]")
    reference_occupation: float | None = Field(
        default=None, ge=0, description="occupation of every mode at which heating is evaluated; "
                                        "default: the stationary state without technical noise")
    min_frequency_hz: float = Field(default=1.0e3, gt=0, description="lowest band edge [Hz]")
    max_frequency_hz: float = Field(default=1.0e7, gt=0, description="highest band edge [Hz]")
    bands_per_decade: int = Field(default=100, ge=1, le=2000,
                                  description="narrow bands per decade (band width ~ f ln10 / n)")
    check: bool = Field(default=True, description="compare with the simulator (white noise)")
    check_fraction: float = Field(default=0.3, gt=0, lt=1,
                                  description="check at this fraction of the MS limit (RIN, phase) "
                                              "or of the level doubling <x^2> (pointing)")
    check_plants: tuple[Plant, ...] = Field(default=("linear", "full"), min_length=1)
    n_particles: int = Field(default=400, ge=2, le=100000)
    settle_s: float = Field(default=2.0e-4, gt=0, description="time before sampling [s]")
    sample_s: float = Field(default=4.0e-4, gt=0, description="sampled stretch [s]")
    n_samples: int = Field(default=40, ge=1, le=10000, description="saved times per particle")
    dt_s: float = Field(default=10.0e-9, gt=0, description="simulator step [s]")

    @model_validator(mode="after")
    def _ordered(self):
        if self.min_frequency_hz >= self.max_frequency_hz:
            raise ValueError(f"min_frequency_hz: got {self.min_frequency_hz:g}, expected a value "
                             f"below max_frequency_hz = {self.max_frequency_hz:g}")
        return self


def _reference(model, omega: float, occupation: float | None):
    if occupation is None:
        return None
    modes = normal_modes(model, omega)
    return thermal_state(modes, occupations=np.full(3, occupation)).state_covariance(frame="rotating")


def compute(model, params: NoiseToleranceParams, ctx) -> xr.Dataset:
    omega = params.omega_ratio * model.omega_c_closed_form()
    reference = _reference(model, omega, params.reference_occupation)
    target = params.target_heating_quanta_per_s
    white = white_tolerances(model, omega, target_quanta_per_s=target, reference_covariance=reference)
    decades = math.log10(params.max_frequency_hz / params.min_frequency_hz)
    n_bands = max(1, math.ceil(params.bands_per_decade * decades))
    edges = np.geomspace(params.min_frequency_hz, params.max_frequency_hz, n_bands + 1)
    ideal = (model.setup.beam.ellipticity == 0 and model.setup.modulation.rotation_depth == 0
             and model.setup.modulation.power_depth == 0)
    bands = (band_tolerances(model, omega, edges, target_quanta_per_s=target, reference_covariance=reference)
             if ideal else None)
    base = nr.white_response(model, omega, nm.NoiseLevels(), reference_covariance=reference)
    centers = np.sqrt(edges[:-1] * edges[1:])
    data = {}
    for source in nm.SOURCES:
        w = white[source]
        data[f"{source}_white_heating_per_unit_psd"] = (
            ("mode",), w.heating_per_unit_psd,
            {"units": f"quanta/s per {UNITS[source]}", "long_name": f"heating of white {source} noise"})
        if bands is not None:
            b = bands[source]
            data[f"{source}_band_tolerance"] = (
                ("band", "mode"), b.per_mode, {"units": UNITS[source],
                                                  "long_name": "narrow-band heating tolerance"})
            data[f"{source}_band_ms_limit"] = (("band",), b.ms_limit, {"units": UNITS[source]})
    data["reference_occupation"] = (("mode",), base.reference_occupations, {"units": "quanta"})
    data["mode_frequency_hz"] = (("mode",), base.modes.frequencies_hz, {"units": "Hz"})
    data["krein_sign"] = (("mode",), base.modes.krein_signs, {"units": "1"})
    attrs = {"omega_rad_s": omega, "omega_ratio": params.omega_ratio,
             "target_heating_quanta_per_s": target, "ideal": int(ideal),
             "reference": ("stationary without technical noise" if reference is None
                           else f"{params.reference_occupation:g} quanta per mode"),
             "band_method": "second-order cumulant (noise_response.heating_kernel)"}
    for source in nm.SOURCES:
        attrs[f"{source}_tolerance"] = white[source].tolerance
        attrs[f"{source}_ms_limit"] = white[source].ms_limit
        attrs[f"{source}_limited_by"] = white[source].limited_by
    ds = xr.Dataset(data, coords={
        "mode": ("mode", list(MODE_NAMES), {"units": "1"}),
        "band": ("band", np.arange(centers.size), {"units": "1"}),
        "band_center_hz": ("band", centers, {"units": "Hz"}),
        "band_low_hz": ("band", edges[:-1], {"units": "Hz"}),
        "band_high_hz": ("band", edges[1:], {"units": "Hz"}),
    }, attrs=attrs)
    _setup_noise(model, omega, ds, reference)
    if params.check:
        ds = ds.merge(plant_check(model, omega, params, ctx, white))
    return ds


def check_levels(model, omega: float, white: dict, fraction: float) -> dict[str, float]:
    """White levels of the plant check: ``fraction`` of the MS limit (RIN, phase) or of the
    pointing level that doubles the transverse position variance."""
    base = nr.white_response(model, omega, nm.NoiseLevels()).position_variance_m2[0]
    probe = 1e-24
    added = nr.white_response(model, omega, nm.NoiseLevels.only("pointing", probe)).position_variance_m2[0]
    return {"relative_intensity": fraction * white["relative_intensity"].ms_limit,
            "rotation_phase": fraction * white["rotation_phase"].ms_limit,
            "pointing": fraction * base * probe / (added - base)}


def plant_check(model, omega: float, params: NoiseToleranceParams, ctx, white: dict) -> xr.Dataset:
    """Stationary lab-frame position variances with white noise: simulator against prediction.

    Each particle starts from the predicted stationary covariance (at phase 0 of the drive), so
    the ensemble is stationary from the start; the variance is averaged over ``n_samples`` saved
    times after ``settle_s`` and over particles; its sigma is the spread of the per-particle
    time averages / sqrt(n_particles).
    """
    levels = check_levels(model, omega, white, params.check_fraction)
    phase_cut = 2.5 * 2.0 * float(np.max(normal_modes(model, omega).frequencies_hz))
    duration = params.settle_s + params.sample_s
    save_every = max(1, round(params.sample_s / params.n_samples / params.dt_s))
    children = ctx.seed_sequence().spawn(len(nm.SOURCES) * len(params.check_plants) + 1)
    sources, plants = list(nm.SOURCES), list(params.check_plants)
    predicted = np.empty((len(sources), 3))
    simulated = np.full((len(plants), len(sources), 3), np.nan)
    sigma = np.full_like(simulated, np.nan)
    survival = np.full((len(plants), len(sources)), np.nan)
    runs = [(i, j) for j in range(len(sources)) for i in range(len(plants))]
    tasks = {}
    for i, j in runs:
        source = sources[j]
        if source == "rotation_phase":
            # white phase noise up to 1/(2 dt) would have the dt-dependent variance S / (2 dt):
            # band-limited to 2.5 x the highest transition frequency, predicted to second order
            spectrum = Spectrum(unit=UNITS[source], level=levels[source], band_hz=(1e3, phase_cut))
            response = cn.coloured_response(model, omega, {source: spectrum})
        else:
            spectrum = Spectrum(unit=UNITS[source], level=levels[source])
            response = nr.white_response(model, omega, nm.NoiseLevels.only(source, levels[source]))
        channels = ({"pointing_x": spectrum, "pointing_y": spectrum} if source == "pointing"
                    else {source: spectrum})
        predicted[j] = response.position_variance_m2
        rng = np.random.default_rng(children[-1].spawn(1)[0])
        initial = model.equilibrium_state + rng.multivariate_normal(
            np.zeros(6), response.covariance_lab_t0, size=params.n_particles, method="eigh")
        seed = int(children[i * len(sources) + j].generate_state(1)[0] % (2**31))
        tasks[f"plant_check/{plants[i]}/{source}"] = StationaryNoiseRun(
            model, omega, duration, params.dt_s, params.settle_s, save_every, params.n_particles, seed,
            plants[i], initial, channels)
    results = ctx.map(stationary_variances, tasks, desc="plant check")
    for (i, j), key in zip(runs, tasks, strict=True):
        result = results[key]
        if isinstance(result, TaskFailure):
            raise SolverError(f"{key}: {result.message}")
        survival[i, j] = result["survival_fraction"]
        simulated[i, j], sigma[i, j] = result["variance_m2"], result["sigma_m2"]
    return xr.Dataset({
        "check_level": (("check_source",), [levels[s] for s in sources],
                        {"units": ", ".join(f"{UNITS[s]} ({s})" for s in sources),
                         "long_name": "white one-sided PSD of the check"}),
        "check_predicted_m2": (("check_source", "axis"), predicted, {"units": "m^2"}),
        "check_simulated_m2": (("check_plant", "check_source", "axis"), simulated, {"units": "m^2"}),
        "check_ratio": (("check_plant", "check_source", "axis"), simulated / predicted[None],
                        {"units": "1", "long_name": "simulated / predicted <r_i^2>"}),
        "check_ratio_sigma": (("check_plant", "check_source", "axis"), sigma / predicted[None],
                              {"units": "1"}),
        "check_survival": (("check_plant", "check_source"), survival, {"units": "1"}),
    }, coords={"check_plant": ("check_plant", plants, {"units": "1"}),
               "check_source": ("check_source", sources, {"units": "1"}),
               "axis": ("axis", ["x", "y", "z"], {"units": "1"})})


def _setup_noise(model, omega: float, ds: xr.Dataset, reference) -> None:
    """The setup's own spectra on the band grid and the heating they cause (if any)."""
    tn = technical_noise(model.setup)
    if not tn.active:
        return
    centers = ds["band_center_hz"].values
    for channel, spectrum in tn.spectra.items():
        ds[f"setup_psd_{channel}"] = (("band",), spectrum.psd(centers), {"units": spectrum.unit})
    if not ds.attrs["ideal"] and any(nm.white_level(s) is None for s in tn.spectra.values()):
        ds.attrs["setup_noise_method"] = "not computed: coloured noise on a non-ideal trap"
        return
    response = nr.setup_noise_response(model, omega, reference_covariance=reference)
    for source, rate in response.heating_rates_quanta_per_s.items():
        ds[f"setup_heating_{source}"] = (("mode",), rate, {"units": "quanta/s"})
    ds["setup_position_variance_m2"] = (("axis",), response.position_variance_m2, {"units": "m^2"})
    ds.coords["axis"] = ("axis", ["x", "y", "z"], {"units": "1"})
    ds.attrs["setup_noise_method"] = response.method
    ds.attrs["setup_noise_ms_stable"] = int(response.ms_stable)


def summarize(ds: xr.Dataset) -> dict:
    out = {key: ds.attrs[f"{source}_tolerance"] for source, key in SUMMARY_KEYS.items()}
    out["rin_ms_stability_limit_per_hz"] = ds.attrs["relative_intensity_ms_limit"]
    out["phase_noise_ms_stability_limit_rad2_per_hz"] = ds.attrs["rotation_phase_ms_limit"]
    out["limited_by"] = {source: ds.attrs[f"{source}_limited_by"] for source in nm.SOURCES}
    out["target_heating_quanta_per_s"] = ds.attrs["target_heating_quanta_per_s"]
    out["reference"] = ds.attrs["reference"]
    out["reference_occupations"] = dict(zip(MODE_NAMES, ds["reference_occupation"].values.tolist(),
                                            strict=True))
    out["white_heating_per_unit_psd"] = {
        source: dict(zip(MODE_NAMES, ds[f"{source}_white_heating_per_unit_psd"].values.tolist(),
                         strict=True)) for source in nm.SOURCES}
    if ds.attrs["ideal"]:
        out["narrow_band_minimum_tolerance"] = {}
        for source in nm.SOURCES:
            tol = np.minimum(ds[f"{source}_band_tolerance"].values.min(axis=1),
                             ds[f"{source}_band_ms_limit"].values)
            b = int(np.argmin(tol))
            out["narrow_band_minimum_tolerance"][source] = {
                "psd": float(tol[b]), "band_center_hz": float(ds["band_center_hz"].values[b])}
    if "setup_noise_ms_stable" in ds.attrs:
        out["setup_noise"] = {
            "method": ds.attrs["setup_noise_method"], "ms_stable": bool(ds.attrs["setup_noise_ms_stable"]),
            "heating_quanta_per_s": {source: dict(zip(MODE_NAMES, ds[f"setup_heating_{source}"].values
                                                      .tolist(), strict=True))
                                     for source in nm.SOURCES},
            "position_variance_m2": ds["setup_position_variance_m2"].values.tolist()}
    if "check_plant" in ds.coords:
        out["check"] = _check_summary(ds)
    return out


def _check_summary(ds: xr.Dataset) -> dict:
    out = {}
    for plant in ds["check_plant"].values:
        for source in ds["check_source"].values:
            sel = dict(check_plant=plant, check_source=source)
            out[f"{plant}/{source}"] = {
                "level": float(ds["check_level"].sel(check_source=source)),
                "predicted_position_variance_m2": ds["check_predicted_m2"].sel(check_source=source)
                .values.tolist(),
                "simulated_position_variance_m2": ds["check_simulated_m2"].sel(**sel).values.tolist(),
                "ratio": ds["check_ratio"].sel(**sel).values.tolist(),
                "ratio_sigma": ds["check_ratio_sigma"].sel(**sel).values.tolist(),
                "survival_fraction": float(ds["check_survival"].sel(**sel))}
    return out


def plot(ds: xr.Dataset) -> Figures:
    fig, axes = new_figure(figsize=(14, 4.2), nrows=1, ncols=3)
    f = ds["band_center_hz"].values / 1e3
    channels = {"relative_intensity": ("relative_intensity",), "rotation_phase": ("rotation_phase",),
                "pointing": ("pointing_x", "pointing_y")}
    for ax, source in zip(axes, nm.SOURCES, strict=True):
        if ds.attrs["ideal"]:
            for k, mode in enumerate(MODE_NAMES):
                ax.loglog(f, ds[f"{source}_band_tolerance"].values[:, k], lw=1,
                          label=f"{mode} ({ds['mode_frequency_hz'].values[k] / 1e3:.0f} kHz)")
            limit = ds[f"{source}_band_ms_limit"].values
            if np.any(np.isfinite(limit)):
                ax.loglog(f, limit, "k:", lw=1, label="mean-square stability (band)")
        ax.axhline(ds.attrs[f"{source}_tolerance"], color="C3", ls="--",
                   label=f"white tolerance {ds.attrs[f'{source}_tolerance']:.2g}")
        for channel in channels[source]:
            if f"setup_psd_{channel}" in ds:
                ax.loglog(f, ds[f"setup_psd_{channel}"].values, color="C4", lw=2,
                          label=f"setup {channel}")
        white_tol = ds.attrs[f"{source}_tolerance"]
        if math.isfinite(white_tol) and white_tol > 0:
            ax.set_ylim(white_tol / 30.0, white_tol * 1e9)
        ax.set_xlabel("frequency of a narrow band [kHz]")
        ax.set_ylabel(f"largest one-sided PSD [{_SHOWN_UNITS[source]}]")
        ax.set_title(source.replace("_", " "))
        ax.legend(fontsize=7)
    fig.suptitle(rf"noise tolerance at $\Omega = {ds.attrs['omega_ratio']:g}\,\Omega_c$: heating < "
                 f"{ds.attrs['target_heating_quanta_per_s']:.3g} quanta/s per mode "
                 f"({ds.attrs['reference']})", fontsize=9)
    return {"noise_tolerance": fig}


def _check(params: NoiseToleranceParams, setup_data: dict) -> None:
    if params.check and params.settle_s + params.sample_s < 10 * params.dt_s:
        raise ConfigError(f"params.sample_s: got {params.sample_s:g} s, expected a check longer "
                          f"than 10 steps dt_s = {params.dt_s:g} s")


register(StudyKind("noise_tolerance", "largest laser intensity, rotation-phase and pointing noise "
                   "(white and per narrow band) that keeps each mode's heating below a target and "
                   "the trap mean-square stable", NoiseToleranceParams, compute, summarize, plot,
                   check=_check))
