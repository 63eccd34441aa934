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

The optional check (:mod:`saddlectl.verification.noise_check`) runs the simulator with white
noise of each source at ``check_fraction`` of its stationary-variance scale and compares the
stationary lab-frame position variances with the prediction (linear and full plant). Per-source
results lie along a ``source`` dimension.
"""

from __future__ import annotations

import math

import numpy as np
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field, model_validator

from saddlectl.errors import ConfigError, SolverError
from saddlectl.physics.technical_noise import technical_noise
from saddlectl.quantum.gaussian_states import thermal_state
from saddlectl.quantum.normal_modes import MODE_NAMES, normal_modes
from saddlectl.stability import noise_model as nm
from saddlectl.stability import noise_response as nr
from saddlectl.stability.tolerance import band_tolerances, white_tolerances
from saddlectl.studies.executors import TaskFailure
from saddlectl.studies.figures import Figures, new_figure
from saddlectl.studies.param_checks import OMEGA_RATIO_MAX, Plant
from saddlectl.studies.registry import StudyKind, register
from saddlectl.verification.noise_check import UNITS, check_levels, noise_check_runs, stationary_variances

#: the one-sided PSD units along the ``source`` dimension
PSD_UNITS = ", ".join(f"{unit} ({source})" for source, unit in UNITS.items())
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
    base = nr.white_response(model, omega, nm.NoiseLevels(), reference_covariance=reference)
    centers = np.sqrt(edges[:-1] * edges[1:])
    sources = list(nm.SOURCES)
    data = {
        "white_heating_per_unit_psd": (("source", "mode"), [white[s].heating_per_unit_psd for s in sources], {
            "units": f"quanta/s per {PSD_UNITS}", "long_name": "heating of white noise of each source"}),
        "white_tolerance": (("source",), [white[s].tolerance for s in sources], {
            "units": PSD_UNITS, "long_name": "largest white one-sided PSD (heating target, MS stability)"}),
        "white_ms_limit": (("source",), [white[s].ms_limit for s in sources], {
            "units": PSD_UNITS, "long_name": "mean-square stability limit of white noise (inf: none)"}),
        "limited_by": (("source",), [white[s].limited_by for s in sources], {"units": "1"}),
        "reference_occupation": (("mode",), base.reference_occupations, {"units": "quanta"}),
        "mode_frequency_hz": (("mode",), base.modes.frequencies_hz, {"units": "Hz"}),
        "krein_sign": (("mode",), base.modes.krein_signs, {"units": "1"}),
    }
    if ideal:
        bands = band_tolerances(model, omega, edges, target_quanta_per_s=target,
                                reference_covariance=reference)
        data["band_tolerance"] = (("source", "band", "mode"), [bands[s].per_mode for s in sources], {
            "units": PSD_UNITS, "long_name": "narrow-band heating tolerance"})
        data["band_ms_limit"] = (("source", "band"), [bands[s].ms_limit for s in sources], {
            "units": PSD_UNITS, "long_name": "narrow-band mean-square stability limit"})
    attrs = {"omega_rad_s": omega, "omega_ratio": params.omega_ratio,
             "target_heating_quanta_per_s": target, "ideal": int(ideal),
             "reference": ("stationary without technical noise" if reference is None
                           else f"{params.reference_occupation:g} quanta per mode"),
             "band_method": "second-order cumulant (noise_response.heating_kernel)"}
    ds = xr.Dataset(data, coords={
        "source": ("source", sources, {"units": "1"}),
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


def plant_check(model, omega: float, params: NoiseToleranceParams, ctx, white: dict) -> xr.Dataset:
    """Stationary lab-frame position variances with white noise: simulator against prediction.

    Each particle starts from the predicted stationary covariance (at phase 0 of the drive;
    :func:`~saddlectl.verification.noise_check.noise_check_runs`): the ensemble is stationary; the
    variance is averaged over ``n_samples`` saved times after ``settle_s`` and over particles; its
    sigma is the spread of the per-particle time averages / sqrt(n_particles).
    """
    levels = check_levels(model, omega, white, fraction=params.check_fraction)
    sources, plants = list(nm.SOURCES), list(params.check_plants)
    tasks, predicted = noise_check_runs(
        model, omega, levels, plants=plants, n_particles=params.n_particles,
        duration_s=params.settle_s + params.sample_s, dt_s=params.dt_s, settle_s=params.settle_s,
        save_every=max(1, round(params.sample_s / params.n_samples / params.dt_s)),
        seed_sequence=ctx.seed_sequence())
    simulated = np.full((len(plants), len(sources), 3), np.nan)
    sigma = np.full_like(simulated, np.nan)
    survival = np.full((len(plants), len(sources)), np.nan)
    runs = [(i, j) for j in range(len(sources)) for i in range(len(plants))]
    results = ctx.map(stationary_variances, tasks, desc="plant check")
    for (i, j), key in zip(runs, tasks, strict=True):
        result = results[key]
        if isinstance(result, TaskFailure):
            raise SolverError(f"{key}: {result.message}")
        survival[i, j] = result["survival_fraction"]
        simulated[i, j], sigma[i, j] = result["variance_m2"], result["sigma_m2"]
    return xr.Dataset({
        "check_level": (("source",), [levels[s] for s in sources],
                        {"units": PSD_UNITS, "long_name": "white one-sided PSD of the check"}),
        "check_predicted_m2": (("source", "axis"), predicted, {"units": "m^2"}),
        "check_simulated_m2": (("check_plant", "source", "axis"), simulated, {"units": "m^2"}),
        "check_ratio": (("check_plant", "source", "axis"), simulated / predicted[None],
                        {"units": "1", "long_name": "simulated / predicted <r_i^2>"}),
        "check_ratio_sigma": (("check_plant", "source", "axis"), sigma / predicted[None],
                              {"units": "1"}),
        "check_survival": (("check_plant", "source"), survival, {"units": "1"}),
    }, coords={"check_plant": ("check_plant", plants, {"units": "1"}),
               "source": ("source", sources, {"units": "1"}),
               "axis": ("axis", ["x", "y", "z"], {"units": "1"})})


def _setup_noise(model, omega: float, ds: xr.Dataset, reference) -> None:
    """The setup's own spectra on the band grid and the heating they cause (if any)."""
    tn = technical_noise(model.setup)
    if not tn.active:
        return
    centers = ds["band_center_hz"].values
    channels = list(tn.spectra)
    ds["setup_psd"] = (("channel", "band"), [tn.spectra[c].psd(centers) for c in channels], {
        "units": ", ".join(f"{tn.spectra[c].unit} ({c})" for c in channels)})
    ds.coords["channel"] = ("channel", channels, {"units": "1"})
    if not ds.attrs["ideal"] and any(nm.white_level(s) is None for s in tn.spectra.values()):
        ds.attrs["setup_noise_method"] = "not computed: coloured noise on a non-ideal trap"
        return
    response = nr.setup_noise_response(model, omega, reference_covariance=reference)
    rates = response.heating_rates_quanta_per_s
    ds["setup_heating_quanta_per_s"] = (("source", "mode"), [rates[s] for s in ds["source"].values],
                                        {"units": "quanta/s"})
    ds["setup_position_variance_m2"] = (("axis",), response.position_variance_m2, {"units": "m^2"})
    ds.coords["axis"] = ("axis", ["x", "y", "z"], {"units": "1"})
    ds.attrs["setup_noise_method"] = response.method
    ds.attrs["setup_noise_ms_stable"] = int(response.ms_stable)


def summarize(ds: xr.Dataset) -> dict:
    at = {source: ds.sel(source=source) for source in nm.SOURCES}
    out = {key: float(at[source]["white_tolerance"]) for source, key in SUMMARY_KEYS.items()}
    out["rin_ms_stability_limit_per_hz"] = float(at["relative_intensity"]["white_ms_limit"])
    out["phase_noise_ms_stability_limit_rad2_per_hz"] = float(at["rotation_phase"]["white_ms_limit"])
    out["limited_by"] = {source: str(at[source]["limited_by"].values) for source in nm.SOURCES}
    out["target_heating_quanta_per_s"] = ds.attrs["target_heating_quanta_per_s"]
    out["reference"] = ds.attrs["reference"]
    out["reference_occupations"] = _per_mode(ds["reference_occupation"])
    out["white_heating_per_unit_psd"] = {source: _per_mode(at[source]["white_heating_per_unit_psd"])
                                         for source in nm.SOURCES}
    if ds.attrs["ideal"]:
        out["narrow_band_minimum_tolerance"] = {}
        for source in nm.SOURCES:
            tol = np.minimum(at[source]["band_tolerance"].values.min(axis=1),
                             at[source]["band_ms_limit"].values)
            b = int(np.argmin(tol))
            out["narrow_band_minimum_tolerance"][source] = {
                "psd": float(tol[b]), "band_center_hz": float(ds["band_center_hz"].values[b])}
    if "setup_noise_ms_stable" in ds.attrs:
        out["setup_noise"] = {
            "method": ds.attrs["setup_noise_method"], "ms_stable": bool(ds.attrs["setup_noise_ms_stable"]),
            "heating_quanta_per_s": {source: _per_mode(at[source]["setup_heating_quanta_per_s"])
                                     for source in nm.SOURCES},
            "position_variance_m2": ds["setup_position_variance_m2"].values.tolist()}
    if "check_plant" in ds.coords:
        out["check"] = _check_summary(ds)
    return out


def _per_mode(values: xr.DataArray) -> dict[str, float]:
    return dict(zip(MODE_NAMES, values.values.tolist(), strict=True))


def _check_summary(ds: xr.Dataset) -> dict:
    out = {}
    for plant in ds["check_plant"].values:
        for source in ds["source"].values:
            sel = dict(check_plant=plant, source=source)
            out[f"{plant}/{source}"] = {
                "level": float(ds["check_level"].sel(source=source)),
                "predicted_position_variance_m2": ds["check_predicted_m2"].sel(source=source)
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
        at = ds.sel(source=source)
        if ds.attrs["ideal"]:
            for k, mode in enumerate(MODE_NAMES):
                ax.loglog(f, at["band_tolerance"].values[:, k], lw=1,
                          label=f"{mode} ({ds['mode_frequency_hz'].values[k] / 1e3:.0f} kHz)")
            limit = at["band_ms_limit"].values
            if np.any(np.isfinite(limit)):
                ax.loglog(f, limit, "k:", lw=1, label="mean-square stability (band)")
        white_tol = float(at["white_tolerance"])
        ax.axhline(white_tol, color="C3", ls="--", label=f"white tolerance {white_tol:.2g}")
        for channel in channels[source]:
            if "channel" in ds.coords and channel in ds["channel"].values:
                ax.loglog(f, ds["setup_psd"].sel(channel=channel).values, color="C4", lw=2,
                          label=f"setup {channel}")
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
