"""Study kind ``stability``: Omega_c and the eigenvalue real parts against Omega / Omega_c.

Each rotation rate is a task (:class:`EigenvaluePoint`, :func:`eigenvalue_task`) sent through
:meth:`~saddlectl.studies.registry.StudyContext.map` in chunks of :data:`CHUNK_SIZE`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field, model_validator

from saddlectl.studies.executors import TaskFailure
from saddlectl.studies.figures import OMEGA_RATIO, Figures, new_figure
from saddlectl.studies.param_checks import OmegaRatio, OmegaRatioOrZero
from saddlectl.studies.payloads import model_of, setup_json
from saddlectl.studies.registry import StudyKind, register

#: rotation rates sent to a worker at once (each is microseconds of work)
CHUNK_SIZE = 64


class StabilityParams(BaseModel):
    """Parameters of a ``stability`` study."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    omega_ratio_min: OmegaRatioOrZero = Field(default=0.0, description="lowest Omega / Omega_c")
    omega_ratio_max: OmegaRatio = Field(default=3.0, description="highest Omega / Omega_c")
    n_omega: int = Field(default=301, ge=2, le=100000, description="number of rotation rates")

    @model_validator(mode="after")
    def _ordered(self):
        if self.omega_ratio_min >= self.omega_ratio_max:
            raise ValueError(f"omega_ratio_min: got {self.omega_ratio_min:g}, expected a value below "
                             f"omega_ratio_max = {self.omega_ratio_max:g}")
        return self


@dataclass(frozen=True)
class EigenvaluePoint:
    """Task payload of :func:`eigenvalue_task`: the setup (JSON) and one rotation rate [rad/s]."""

    setup_json: str
    omega_rad_s: float


def eigenvalue_task(point: EigenvaluePoint) -> np.ndarray:
    """The 6 eigenvalues [1/s] of the rotating-frame matrix at one rate, by decreasing real part
    (ties by increasing imaginary part) (a task function)."""
    values = np.linalg.eigvals(model_of(point.setup_json).rotating_frame_matrices(point.omega_rad_s)[0])
    return values[np.lexsort((values.imag, -values.real))]


def compute(model, params: StabilityParams, ctx) -> xr.Dataset:
    omega_c = model.omega_c_closed_form()
    ratios = np.linspace(params.omega_ratio_min, params.omega_ratio_max, params.n_omega)
    text = setup_json(model)
    tasks = {f"omega/{i}": EigenvaluePoint(text, float(ratio * omega_c)) for i, ratio in enumerate(ratios)}
    results = ctx.map(eigenvalue_task, tasks, desc="eigenvalues", chunk_size=CHUNK_SIZE)
    eig = np.full((ratios.size, 6), np.nan, dtype=complex)
    for i, result in enumerate(results.values()):
        if not isinstance(result, TaskFailure):
            eig[i] = result
    omega_lin = model.omega_c_numerical()
    return xr.Dataset(
        {
            "eigenvalue_real": (("omega_ratio", "mode"), eig.real, {"units": "1/s"}),
            "eigenvalue_imag": (("omega_ratio", "mode"), eig.imag, {"units": "rad/s"}),
            "max_real_part": (("omega_ratio",), eig.real.max(axis=1), {"units": "1/s"}),
            "stable": (("omega_ratio",), eig.real.max(axis=1) < 0, {"units": "1"}),
        },
        coords={"omega_ratio": ("omega_ratio", ratios, {"units": "1"}),
                "omega_rad_s": ("omega_ratio", ratios * omega_c, {"units": "rad/s"}),
                "mode": ("mode", np.arange(6), {"units": "1"})},
        attrs={"omega_c_rad_s": omega_c, "omega_c_linearised_rad_s": omega_lin,
               "damping_rate_per_s": model.damping_rate_per_s, "z_eq_m": model.z_eq_m},
    )


def summarize(ds: xr.Dataset) -> dict:
    stable = ds["stable"].values
    ratios = ds["omega_ratio"].values
    first = ratios[np.argmax(stable)] if stable.any() else None
    return {
        "omega_c_rad_s": ds.attrs["omega_c_rad_s"],
        "omega_c_hz": ds.attrs["omega_c_rad_s"] / (2 * np.pi),
        "omega_c_linearised_rad_s": ds.attrs["omega_c_linearised_rad_s"],
        "omega_c_linearised_ratio": ds.attrs["omega_c_linearised_rad_s"] / ds.attrs["omega_c_rad_s"],
        "first_stable_omega_ratio_on_grid": None if first is None else float(first),
        "z_eq_m": ds.attrs["z_eq_m"],
    }


def plot(ds: xr.Dataset) -> Figures:
    fig, ax = new_figure(figsize=(6, 4))
    for mode in ds["mode"].values:
        ax.plot(ds["omega_ratio"], ds["eigenvalue_real"].sel(mode=mode), ".", ms=2, color="C0")
    ax.axhline(0, color="k", lw=0.8)
    ax.axvline(1, color="C3", ls="--", label=r"closed-form $\Omega_c$ (focal plane)")
    ax.axvline(ds.attrs["omega_c_linearised_rad_s"] / ds.attrs["omega_c_rad_s"], color="C2",
               ls=":", label=r"boundary of the linearization at $z_\mathrm{eq}$")
    ax.set_yscale("symlog", linthresh=max(ds.attrs["damping_rate_per_s"], 1.0))
    ax.set_xlabel(OMEGA_RATIO)
    ax.set_ylabel(r"Re $\lambda$ [s$^{-1}$]")
    ax.legend(fontsize=8)
    return {"eigenvalues_vs_omega": fig}


register(StudyKind("stability", "Omega_c and eigenvalue real parts against Omega / Omega_c",
                   StabilityParams, compute, summarize, plot))
