"""Study kind ``psd``: the paper's Fig. 7, lab-frame x PSD, simulated ensemble against the analytic one."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field, model_validator
from scipy.signal import find_peaks

from saddlectl.simulator.analysis import lab_psd_from_rotating, natural_frequencies
from saddlectl.studies.executors import TaskFailure
from saddlectl.studies.figures import OMEGA_RATIO, Figures, new_figure
from saddlectl.studies.param_checks import OmegaRatio, Plant, check_before, check_steps
from saddlectl.studies.payloads import model_of, setup_json
from saddlectl.studies.registry import StudyKind, register
from saddlectl.verification.ensemble_runs import psd_point


class PsdParams(BaseModel):
    """Parameters of a ``psd`` study."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    omega_ratios: tuple[OmegaRatio, ...] = Field(default=(2.0, 1.1), min_length=1)
    plants: tuple[Plant, ...] = Field(default=("linear", "full"), min_length=1)
    axis: str = Field(default="x", pattern="^[xyz]$")
    n_particles: int = Field(default=200, ge=1)
    duration_s: float = Field(default=4e-3, gt=0, description="simulated time [s]")
    discard_s: float = Field(default=0.5e-3, ge=0, description="initial transient dropped [s]")
    dt_s: float = Field(default=10e-9, gt=0, description="integrator step [s]")
    save_every: int = Field(default=10, ge=1, description="sampling: every n-th step")
    segment_s: float = Field(default=0.5e-3, gt=0, description="Welch segment length [s]")
    max_frequency_hz: float = Field(default=1.5e6, gt=0)

    @model_validator(mode="after")
    def _windows(self):
        sample_dt = self.dt_s * self.save_every
        check_steps("duration_s", self.duration_s, "dt_s * save_every", sample_dt)
        check_before("discard_s", self.discard_s, "duration_s", self.duration_s)
        kept = self.duration_s - self.discard_s
        nperseg = max(16, round(self.segment_s / sample_dt))
        if nperseg * sample_dt > kept * (1 + 1e-9):
            raise ValueError(f"segment_s: got {self.segment_s:g} s, expected at most the kept record "
                             f"duration_s - discard_s = {kept:g} s (and at least 16 samples of "
                             f"dt_s * save_every = {sample_dt:g} s fit in it)")
        if self.max_frequency_hz < 1.0 / (nperseg * sample_dt):
            raise ValueError(f"max_frequency_hz: got {self.max_frequency_hz:g} Hz, expected at least "
                             f"the resolution 1/segment_s = {1.0 / (nperseg * sample_dt):g} Hz")
        return self


@dataclass(frozen=True)
class PsdPoint:
    """Task payload of ``psd``: one (plant, Omega) ensemble."""

    setup_json: str
    omega_rad_s: float
    plant: str
    n_particles: int
    duration_s: float
    discard_s: float
    dt_s: float
    save_every: int
    axis: str
    nperseg: int
    seed: int


def psd_task(point: PsdPoint) -> dict:
    """``survival``, the ensemble's Welch ``psd`` [m^2/Hz] and its ``frequency`` [Hz] (None
    without survivors) (a task)."""
    survival, frequency, psd = psd_point(model_of(point.setup_json), omega_rad_s=point.omega_rad_s,
                              plant=point.plant, n_particles=point.n_particles,
                              duration_s=point.duration_s, discard_s=point.discard_s,
                              dt_s=point.dt_s, save_every=point.save_every, axis=point.axis,
                              nperseg=point.nperseg, seed=point.seed)
    return {"survival": survival, "frequency": frequency, "psd": psd}


def compute(model, params: PsdParams, ctx) -> xr.Dataset:
    omega_c = model.omega_c_closed_form()
    sample_dt = params.dt_s * params.save_every
    nperseg = max(16, round(params.segment_s / sample_dt))
    n_omega = len(params.omega_ratios)
    seeds = ctx.seed_sequence().spawn(len(params.plants) * n_omega)
    simulated = np.full((len(params.plants), n_omega, nperseg // 2 + 1), np.nan)
    survival = np.zeros((len(params.plants), n_omega))
    text, freqs = setup_json(model), None
    tasks = {f"point/{i}/{j}": PsdPoint(
        text, params.omega_ratios[j] * omega_c, params.plants[i], params.n_particles,
        params.duration_s, params.discard_s, params.dt_s, params.save_every, params.axis, nperseg,
        int(seeds[i * n_omega + j].generate_state(1)[0]))
        for i in range(len(params.plants)) for j in range(n_omega)}
    for k, result in enumerate(ctx.map(psd_task, tasks, desc="PSD ensembles").values()):
        if not isinstance(result, TaskFailure):
            survival[divmod(k, n_omega)] = result["survival"]
            if result["psd"] is not None:
                freqs, simulated[divmod(k, n_omega)] = result["frequency"], result["psd"]
    if freqs is None:
        freqs = np.fft.rfftfreq(nperseg, sample_dt)
    freqs = np.asarray(freqs, float)
    analytic = np.empty((len(params.omega_ratios), freqs.size))
    natural = np.empty((len(params.omega_ratios), 4))
    for j, ratio in enumerate(params.omega_ratios):
        a, b = model.rotating_frame_matrices(ratio * omega_c)
        analytic[j] = lab_psd_from_rotating(a, b, model.force_psd_two_sided, ratio * omega_c,
                                            freqs)[params.axis]
        natural[j] = natural_frequencies(a, ratio * omega_c)["lab"] / (2 * np.pi)
    keep = freqs <= params.max_frequency_hz
    return xr.Dataset(
        {"psd_simulated": (("plant", "omega_ratio", "frequency"), simulated[..., keep],
                           {"units": "m^2/Hz", "long_name": f"one-sided lab {params.axis} PSD"}),
         "psd_analytic": (("omega_ratio", "frequency"), analytic[:, keep], {"units": "m^2/Hz"}),
         "natural_frequency_hz": (("omega_ratio", "mode"), natural, {"units": "Hz"}),
         "survival_fraction": (("plant", "omega_ratio"), survival, {"units": "1"})},
        coords={"plant": ("plant", list(params.plants), {"units": "1"}),
                "omega_ratio": ("omega_ratio", np.asarray(params.omega_ratios), {"units": "1"}),
                "frequency": ("frequency", freqs[keep], {"units": "Hz"}),
                "mode": ("mode", np.arange(1, 5), {"units": "1"})},
        attrs={"omega_c_rad_s": omega_c, "axis": params.axis, "n_particles": params.n_particles},
    )


def peaks(freqs: np.ndarray, analytic: np.ndarray, simulated: np.ndarray) -> dict:
    """Analytic PSD peaks (prominent local maxima of log S) and the simulated maxima near each."""
    found, _ = find_peaks(np.log(analytic), prominence=0.5)
    df = freqs[1] - freqs[0]
    sim = []
    for k in found:
        half = max(3, round(0.03 * freqs[k] / df))
        lo, hi = max(k - half, 0), min(k + half + 1, freqs.size)
        window = simulated[lo:hi]
        sim.append(float(freqs[lo + int(np.nanargmax(window))]) if np.isfinite(window).any()
                   else None)
    return {"analytic": freqs[found].tolist(), "simulated": sim}


def summarize(ds: xr.Dataset) -> dict:
    result = {}
    freqs = ds["frequency"].values
    for j, ratio in enumerate(ds["omega_ratio"].values):
        entry = {"natural_hz": ds["natural_frequency_hz"].values[j].tolist()}
        for plant in ds["plant"].values:
            found = peaks(freqs, ds["psd_analytic"].values[j],
                          ds["psd_simulated"].sel(plant=plant).values[j])
            entry["analytic"] = found["analytic"]
            entry[f"simulated_{plant}"] = found["simulated"]
        result[f"{ratio:g}"] = entry
    return {"omega_c_rad_s": ds.attrs["omega_c_rad_s"], "psd_peaks_hz": result,
            "survival_fraction": ds["survival_fraction"].values.tolist()}


def plot(ds: xr.Dataset) -> Figures:
    n = ds.sizes["omega_ratio"]
    axis = ds.attrs["axis"]
    fig, axes = new_figure(figsize=(7, 3 * n), nrows=n, ncols=1, squeeze=False)
    f_khz = ds["frequency"] / 1e3
    for ax, ratio in zip(axes[:, 0], ds["omega_ratio"].values, strict=True):
        for plant in ds["plant"].values:
            ax.semilogy(f_khz, ds["psd_simulated"].sel(plant=plant, omega_ratio=ratio),
                        label=f"simulated, {plant} plant", lw=0.8)
        ax.semilogy(f_khz, ds["psd_analytic"].sel(omega_ratio=ratio), "k--", lw=1,
                    label="analytic (linear)")
        ax.set_title(f"{OMEGA_RATIO} = {ratio:g}")
        ax.set_ylabel(f"$S_{{{axis}{axis}}}$ [m$^2$/Hz]")
        ax.legend(fontsize=8)
    axes[-1, 0].set_xlabel("frequency [kHz]")
    return {"fig7_psd": fig}


register(StudyKind("psd", "lab-frame PSD: simulated ensemble against the analytic linear PSD "
                   "(paper Fig. 7)", PsdParams, compute, summarize, plot))
