"""Study kind ``lens_vs_paraxial``: the real lens (vectorial focus) against the paraxial LG model.

For each filling factor f0 = w_pupil / (f NA), behind the setup's NA (``aperture: true``) and
unclipped (``false``), in linear (the setup's) and circular polarisation, the vectorial model
(:mod:`saddlectl.physics.vectorial_field`) gives the aperture transmission, the
orientation-averaged focal frequencies omega_x (anti-trapping), omega_y, omega_z, the closed-form
Omega_c of that average shape, and for linear polarisation (whose focus changes shape as it turns:
a modulation at 2 Omega in the rotating frame) the exact Floquet threshold
(:func:`saddlectl.stability.threshold.omega_c_floquet`) and the Floquet growth rate over a range
of Omega / Omega_c (the stability map). The paraxial model of the same setup is the reference;
the saddle exists while omega_x^2 > 0, and the study reports the filling factor where it stops.

Forces: the gradient force only by default (``scattering: false``, as the issue's reference
numbers), so that the equilibrium is the focus; with the scattering force a weakly focusing lens
may not hold the particle axially at all. The simulator has no plant of the vectorial field yet,
so there is no Monte Carlo check (reported as such).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field

from saddlectl.errors import SaddlectlError
from saddlectl.model import TrapModel
from saddlectl.stability.lab_frame import lab_frame_system
from saddlectl.stability.threshold import omega_c_floquet
from saddlectl.studies.figures import save_figure
from saddlectl.studies.map_tasks import point_setup
from saddlectl.studies.registry import StudyKind, register

KHZ = 2 * math.pi * 1e3


class LensParams(BaseModel):
    """Parameters of a ``lens_vs_paraxial`` study."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    filling_factors: tuple[float, ...] = Field(
        default=(0.4, 0.5, 0.6, 0.7, 0.8, 1.0, 1.2, 1.5, 2.0), min_length=1,
        description="f0 = w_pupil / (f NA) of the pupil field")
    apertures: tuple[bool, ...] = Field(default=(True, False), min_length=1,
                                        description="clipped at the NA (true) and unclipped (false)")
    polarizations: tuple[str, ...] = Field(default=("x", "circular"), min_length=1)
    scattering: bool = Field(default=False, description="include the scattering force")
    floquet: bool = Field(default=True, description="Floquet threshold and map for linear polarisation")
    map_omega_ratios: tuple[float, ...] = Field(
        default=tuple(np.round(np.linspace(0.6, 2.0, 29), 4).tolist()),
        description="Omega / Omega_c (average shape) of the Floquet map")


def lens_point(item: dict) -> dict:
    """One (aperture, polarisation, f0) point (a task function): shape, thresholds, map row."""

    nan3 = [math.nan] * 3
    ratios = item["map_omega_ratios"]
    out = {"transmission": math.nan, "omega_rad_s": nan3, "omega_x2": math.nan,
           "omega_c_rad_s": math.nan, "omega_c_floquet_rad_s": math.nan,
           "growth_per_s": [math.nan] * len(ratios), "status": "ok"}
    try:
        model = TrapModel(point_setup(item["base_setup"], item["overrides"]))
        stiffness = model.focal_stiffness()
        out["transmission"] = model.beam.transmission
        out["omega_x2"] = float(stiffness[0])
        out["omega_rad_s"] = [math.copysign(math.sqrt(abs(w2)), w2) for w2 in stiffness]
        omega_c = model.omega_c_closed_form()
        out["omega_c_rad_s"] = omega_c
        if omega_c > 0 and item["floquet"] and not model.rigid:
            out["omega_c_floquet_rad_s"] = omega_c_floquet(model, rtol=1e-5)
            out["growth_per_s"] = [
                float(lab_frame_system(model, r * omega_c, frame="lab").floquet().growth_rate_per_s)
                for r in ratios]
        elif omega_c > 0:
            out["omega_c_floquet_rad_s"] = omega_c  # rigid (circular): the same shape at every angle
    except (SaddlectlError, ArithmeticError) as exc:
        out["status"] = f"failed: {str(exc).splitlines()[0]}"
    return out


def compute(model, params: LensParams, ctx) -> xr.Dataset:
    base_data = model.setup.model_dump(mode="json")
    base_data["forces"]["scattering"] = params.scattering
    base_data["beam"]["focusing"]["model"] = "vectorial"
    base = json.dumps(base_data)
    f0s, aps, pols = params.filling_factors, params.apertures, params.polarizations
    tasks = {}
    for a in aps:
        for p in pols:
            for f in f0s:
                tasks[f"{int(a)}/{p}/{f:g}"] = {
                    "base_setup": base, "map_omega_ratios": list(params.map_omega_ratios),
                    "floquet": params.floquet,
                    "overrides": {"beam.focusing.filling_factor": float(f), "beam.focusing.aperture": a,
                                  "laser.polarization": p}}
    results = ctx.map(lens_point, tasks, desc="lens points")
    shape = (len(aps), len(pols), len(f0s))
    n_map = len(params.map_omega_ratios)
    trans, wx2, omc, omf = (np.full(shape, np.nan) for _ in range(4))
    omega = np.full((*shape, 3), np.nan)
    growth = np.full((*shape, n_map), np.nan)
    status = np.empty(shape, dtype=object)
    for i, a in enumerate(aps):
        for j, p in enumerate(pols):
            for k, f in enumerate(f0s):
                r = results[f"{int(a)}/{p}/{f:g}"]
                if not isinstance(r, dict):  # a task failure object
                    status[i, j, k] = f"failed: {r}"
                    continue
                trans[i, j, k], wx2[i, j, k] = r["transmission"], r["omega_x2"]
                omega[i, j, k] = r["omega_rad_s"]
                omc[i, j, k], omf[i, j, k] = r["omega_c_rad_s"], r["omega_c_floquet_rad_s"]
                growth[i, j, k] = r["growth_per_s"]
                status[i, j, k] = r["status"]
    paraxial = _paraxial_reference(model, params.scattering)
    dims = ("aperture", "polarization", "filling_factor")
    return xr.Dataset(
        {
            "transmission": (dims, trans, {"units": "1", "long_name": "power at the focus / pupil"}),
            "omega_rad_s": ((*dims, "axis"), omega, {
                "units": "rad/s", "long_name": "orientation-averaged focal frequencies (x' negative: "
                                               "trapping, i.e. no saddle)"}),
            "omega_x2": (dims, wx2, {"units": "rad^2/s^2", "long_name": "anti-trapping curvature"}),
            "omega_c_rad_s": (dims, omc, {"units": "rad/s", "long_name": "closed form, average shape"}),
            "omega_c_floquet_rad_s": (dims, omf, {"units": "rad/s", "long_name": "Floquet threshold"}),
            "growth_per_s": ((*dims, "omega_ratio"), growth, {
                "units": "1/s", "long_name": "Floquet growth rate (linear polarisation)"}),
            "status": (dims, status.astype(str), {"units": "1"}),
        },
        coords={"aperture": ("aperture", np.array(aps, dtype=bool), {"units": "1"}),
                "polarization": ("polarization", list(pols), {"units": "1"}),
                "filling_factor": ("filling_factor", np.array(f0s, float), {"units": "1"}),
                "axis": ("axis", ["x", "y", "z"], {"units": "1"}),
                "omega_ratio": ("omega_ratio", np.array(params.map_omega_ratios), {"units": "1"})},
        attrs={"numerical_aperture": model.setup.laser.numerical_aperture,
               "scattering": int(params.scattering),
               "paraxial_omega_rad_s": paraxial[0], "paraxial_omega_c_rad_s": paraxial[1],
               "monte_carlo": "not available: the simulator has no plant of the vectorial field yet"},
    )


def _paraxial_reference(model, scattering: bool) -> tuple[list[float], float]:

    setup = point_setup(model.setup.model_dump_json(), {"forces.scattering": scattering,
                                                        "beam.focusing.model": "paraxial"})
    reference = TrapModel(setup)
    return ([math.sqrt(abs(w2)) for w2 in reference.focal_stiffness()],
            reference.omega_c_closed_form())


def saddle_limit(f0s: np.ndarray, wx2: np.ndarray) -> float:
    """Largest f0 [1] below which omega_x^2 > 0 (the saddle exists), interpolated; nan if none."""
    ok = np.isfinite(wx2)
    f, w = f0s[ok], wx2[ok]
    for i in range(1, f.size):
        if w[i - 1] > 0 >= w[i]:
            return float(f[i - 1] + (f[i] - f[i - 1]) * w[i - 1] / (w[i - 1] - w[i]))
    return math.inf if f.size and np.all(w > 0) else math.nan


def summarize(ds: xr.Dataset) -> dict:
    out = {"numerical_aperture": ds.attrs["numerical_aperture"],
           "paraxial": {"omega_hz": [w / (2 * math.pi) for w in ds.attrs["paraxial_omega_rad_s"]],
                        "omega_c_hz": ds.attrs["paraxial_omega_c_rad_s"] / (2 * math.pi)},
           "monte_carlo": ds.attrs["monte_carlo"], "cases": {}}
    f0s = ds["filling_factor"].values
    for a in ds["aperture"].values:
        for p in ds["polarization"].values:
            sel = ds.sel(aperture=a, polarization=p)
            key = f"{'aperture' if a else 'unclipped'}/{p}"
            out["cases"][key] = {
                "saddle_limit_filling_factor": saddle_limit(f0s, sel["omega_x2"].values),
                "by_filling_factor": {
                    f"{f:g}": {"transmission": float(sel["transmission"].values[k]),
                               "omega_hz": (sel["omega_rad_s"].values[k] / (2 * math.pi)).tolist(),
                               "omega_c_hz": float(sel["omega_c_rad_s"].values[k]) / (2 * math.pi),
                               "omega_c_floquet_hz": float(sel["omega_c_floquet_rad_s"].values[k])
                               / (2 * math.pi),
                               "status": str(sel["status"].values[k])}
                    for k, f in enumerate(f0s)}}
    return out


def plot(ds: xr.Dataset, out: Path) -> list[Path]:
    import matplotlib.pyplot as plt

    f0s = ds["filling_factor"].values
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), constrained_layout=True)
    styles = {True: "-", False: "--"}
    for a in ds["aperture"].values:
        for j, p in enumerate(ds["polarization"].values):
            sel = ds.sel(aperture=a, polarization=p)
            label = f"{'NA ' + format(ds.attrs['numerical_aperture'], 'g') if a else 'unclipped'}, {p}"
            for k, name in enumerate(("x' (anti-trapping)", "y'", "z")):
                axes[0].plot(f0s, sel["omega_rad_s"].values[:, k] / KHZ, styles[bool(a)], marker=".",
                             color=f"C{k}", alpha=1.0 if j == 0 else 0.5,
                             label=f"{name}: {label}" if j == 0 or k == 0 else None)
            closed = np.where(sel["omega_c_rad_s"].values > 0, sel["omega_c_rad_s"].values, np.nan)
            axes[1].plot(f0s, closed / KHZ, styles[bool(a)], marker=".",
                         color=f"C{j}", label=f"closed form, {label}")
            if p != "circular":
                axes[1].plot(f0s, sel["omega_c_floquet_rad_s"].values / KHZ, styles[bool(a)],
                             marker="x", color="C3", label=f"Floquet, {label}")
    for k in range(3):
        axes[0].axhline(ds.attrs["paraxial_omega_rad_s"][k] / KHZ, color=f"C{k}", ls=":", lw=1)
    axes[1].axhline(ds.attrs["paraxial_omega_c_rad_s"] / KHZ, color="k", ls=":", lw=1,
                    label="paraxial model")
    axes[0].axhline(0, color="k", lw=0.6)
    axes[0].set(xlabel="filling factor f0", ylabel="orientation-averaged frequency [kHz]",
                title="focal frequencies (dotted: paraxial)")
    axes[1].set(xlabel="filling factor f0", ylabel="Omega_c / 2 pi [kHz]",
                title="rotation threshold (none: no saddle)")
    axes[0].legend(fontsize=6)
    axes[1].legend(fontsize=6)
    linear = [p for p in ds["polarization"].values if p != "circular"]
    if linear:
        sel = ds.sel(aperture=ds["aperture"].values[0], polarization=linear[0])
        growth = sel["growth_per_s"].values.T
        mesh = axes[2].pcolormesh(f0s, ds["omega_ratio"].values, np.sign(growth) * np.log10(
            1 + np.abs(growth)), cmap="RdBu_r", shading="nearest")
        fig.colorbar(mesh, ax=axes[2], label="sign x log10(1 + |growth| s)")
        axes[2].set(xlabel="filling factor f0", ylabel="Omega / Omega_c (average shape)",
                    title=f"Floquet growth, polarisation {linear[0]}")
    return [save_figure(fig, out / "lens_vs_paraxial.png")]


register(StudyKind("lens_vs_paraxial", "vectorial lens (Richards-Wolf) against the paraxial model: "
                   "focal frequencies, Omega_c and the Floquet threshold against the filling factor",
                   LensParams, compute, summarize, plot))
