"""Study kind ``field``: the paper's Figs. 2 and 3 (intensity at the focus and cuts along x', y', z).

Each saddle angle's map of the focal plane is a task (:class:`FieldMap`, :func:`field_map_task`)
sent through :meth:`~saddlectl.studies.registry.StudyContext.map` in chunks of :data:`CHUNK_SIZE`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated

import numpy as np
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field

from saddlectl.physics.field import NUMPY, intensity
from saddlectl.studies.executors import TaskFailure
from saddlectl.studies.figures import Figures, new_figure
from saddlectl.studies.payloads import model_of, setup_json
from saddlectl.studies.registry import StudyKind, register

#: maps sent to a worker at once
CHUNK_SIZE = 8

#: a saddle angle [rad]: one turn either way (the pattern repeats every pi)
Angle = Annotated[float, Field(ge=-2 * math.pi, le=2 * math.pi, allow_inf_nan=False)]


class FieldParams(BaseModel):
    """Parameters of a ``field`` study."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    thetas_rad: tuple[Angle, ...] = Field(default=(0.0, math.pi / 8, math.pi / 4, math.pi / 2),
                                          min_length=1, description="saddle angles [rad]")
    extent_waists: float = Field(default=2.5, gt=0, le=20,
                                 description="half-width of the maps [w0]")
    n_grid: int = Field(default=201, ge=11, le=2001, description="points per side of the maps")
    n_cut: int = Field(default=801, ge=11, le=20001, description="points of each 1D cut")
    z_extent_rayleigh: float = Field(default=3.0, gt=0, le=100,
                                     description="half-length of the z cut [z_R]")


@dataclass(frozen=True)
class FieldMap:
    """Task payload of :func:`field_map_task`.

    Attributes
    ----------
    setup_json : str
        The setup (JSON).
    theta_rad : float
        Saddle angle [rad].
    grid_m : tuple of float
        Coordinates of the square grid along x and y [m].
    """

    setup_json: str
    theta_rad: float
    grid_m: tuple[float, ...]


def field_map_task(task: FieldMap) -> np.ndarray:
    """Intensity [W/m^2] in the focal plane (lab frame), ``(y, x)`` on the grid (a task function)."""
    g = np.asarray(task.grid_m)
    xx, yy = np.meshgrid(g, g, indexing="xy")
    return intensity(model_of(task.setup_json).beam, xx, yy, 0.0, task.theta_rad, NUMPY)


def compute(model, params: FieldParams, ctx) -> xr.Dataset:
    beam = model.beam
    w0, zr = beam.waist_m, beam.rayleigh_range_m
    g = np.linspace(-params.extent_waists * w0, params.extent_waists * w0, params.n_grid)
    text = setup_json(model)
    tasks = {f"theta/{k}": FieldMap(text, float(th), tuple(g.tolist()))
             for k, th in enumerate(params.thetas_rad)}
    results = ctx.map(field_map_task, tasks, desc="field maps", chunk_size=CHUNK_SIZE)
    maps = np.array([np.full((g.size, g.size), np.nan) if isinstance(r, TaskFailure) else r
                     for r in results.values()])
    s = np.linspace(-params.extent_waists * w0, params.extent_waists * w0, params.n_cut)
    zs = np.linspace(-params.z_extent_rayleigh * zr, params.z_extent_rayleigh * zr, params.n_cut)
    zeros = np.zeros_like(s)
    peak_x, peak_y = model.peak_positions()
    ds = xr.Dataset(
        {
            "intensity_plane": (("theta", "y", "x"), maps, {"units": "W/m^2",
                                "long_name": "intensity in the focal plane (lab frame)"}),
            "intensity_xp": (("xp",), intensity(beam, s, zeros, 0.0, 0.0, NUMPY),
                             {"units": "W/m^2", "long_name": "intensity along x' (y'=0, z=0)"}),
            "intensity_yp": (("yp",), intensity(beam, zeros, s, 0.0, 0.0, NUMPY),
                             {"units": "W/m^2", "long_name": "intensity along y' (x'=0, z=0)"}),
            "intensity_z": (("z",), intensity(beam, 0.0 * zs, 0.0 * zs, zs, 0.0, NUMPY),
                            {"units": "W/m^2", "long_name": "intensity on the axis"}),
        },
        coords={
            "theta": ("theta", np.asarray(params.thetas_rad), {"units": "rad"}),
            "x": ("x", g, {"units": "m"}), "y": ("y", g, {"units": "m"}),
            "xp": ("xp", s, {"units": "m"}), "yp": ("yp", s, {"units": "m"}),
            "z": ("z", zs, {"units": "m"}),
        },
        attrs={"waist_m": w0, "rayleigh_range_m": zr, "peak_position_x_m": peak_x,
               "peak_position_y_m": peak_y},
    )
    return ds


def summarize(ds: xr.Dataset) -> dict:
    return {
        "waist_m": ds.attrs["waist_m"],
        "peak_separation_x_m": 2 * ds.attrs["peak_position_x_m"],
        "peak_separation_y_m": 2 * ds.attrs["peak_position_y_m"],
        "peak_separation_x_waists": 2 * ds.attrs["peak_position_x_m"] / ds.attrs["waist_m"],
        "peak_separation_y_waists": 2 * ds.attrs["peak_position_y_m"] / ds.attrs["waist_m"],
        "max_intensity_W_m2": float(ds["intensity_plane"].max()),
        "axis_intensity_W_m2": float(ds["intensity_z"].interp(z=0.0)),
    }


def plot(ds: xr.Dataset) -> Figures:
    peak = ds.attrs["peak_position_x_m"]
    top = float(ds["intensity_plane"].max())
    n = ds.sizes["theta"]
    focus, axes = new_figure(figsize=(3.2 * n, 3.2), nrows=1, ncols=n, squeeze=False)
    for ax, th in zip(axes[0], ds["theta"].values, strict=True):
        sel = ds["intensity_plane"].sel(theta=th)
        im = ax.pcolormesh(ds["x"] / peak, ds["y"] / peak, sel / top, shading="auto",
                           cmap="inferno", vmin=0, vmax=1)
        ax.set_aspect("equal")
        ax.set_title(rf"$\theta = {th / np.pi:.3g}\,\pi$")
        ax.set_xlabel(r"$x/x_\mathrm{peak}$")
    axes[0][0].set_ylabel(r"$y/x_\mathrm{peak}$")
    focus.colorbar(im, ax=axes[0].tolist(), label=r"$|E|^2/\max|E|^2$")

    cuts, (a1, a2) = new_figure(figsize=(9, 3.4), nrows=1, ncols=2)
    w0, zr = ds.attrs["waist_m"], ds.attrs["rayleigh_range_m"]
    a1.plot(ds["xp"] / w0, ds["intensity_xp"] / top, label="along $x'$")
    a1.plot(ds["yp"] / w0, ds["intensity_yp"] / top, label="along $y'$")
    a1.set_xlabel("transverse position / $w_0$")
    a1.set_ylabel(r"$|E|^2/\max|E|^2$")
    a1.legend()
    a2.plot(ds["z"] / zr, ds["intensity_z"] / top)
    a2.set_xlabel("$z/z_R$")
    a2.set_title("on the axis")
    return {"fig2_intensity_focus": focus, "fig3_intensity_cuts": cuts}


register(StudyKind("field", "intensity maps at the focus and cuts along x', y', z (paper Figs. 2, 3)",
                   FieldParams, compute, summarize, plot, needs_saddle=False))
