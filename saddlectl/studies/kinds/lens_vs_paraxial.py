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

Forces: every point with the gradient force only (the equilibrium is the focus) and with the
scattering force (a weakly focusing lens may not hold the particle axially at all: status
"failed: no stable axial equilibrium"). The feasibility window of the lens
(:func:`saddlectl.physics.lens_window.lens_window`): the largest filling factor with a saddle and
the smallest with an axial equilibrium (with scattering), behind the setup's NA and the
``window_numerical_apertures``.

Monte Carlo check (``monte_carlo``): at a few (aperture, f0, polarisation, Omega / Omega_c)
cases the nonlinear plant with the vectorial field (its polynomial force surrogate, error stated
per case; :mod:`saddlectl.simulator.force_surrogate`) runs an ensemble started in the predicted
periodic state at theta = 0, and its lab variances are compared with the periodic Lyapunov
solution (:func:`~saddlectl.stability.noise_response.periodic_stationary_covariance`; sigma from
the spread of per-particle time averages), and its survival with the predicted mean-square growth
rate. The default cases include a rotation rate between the average-shape threshold and the
Floquet threshold of linear polarisation (unclipped paper beam): there x loses the particle and
circular keeps it.
"""

from __future__ import annotations

import functools
import itertools
import json
import math
from typing import Annotated, Literal

import numpy as np
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field, model_validator

from saddlectl.errors import PointStatus, SaddlectlError
from saddlectl.model import TrapModel
from saddlectl.physics import particle
from saddlectl.physics.field import beam_spec
from saddlectl.physics.focusing import lens_of
from saddlectl.physics.lens_window import lens_window
from saddlectl.simulator.core import simulate
from saddlectl.simulator.force_surrogate import fit_force_surrogate
from saddlectl.stability.lab_frame import lab_frame_system
from saddlectl.stability.noise_response import periodic_stationary_covariance
from saddlectl.stability.threshold import omega_c_floquet
from saddlectl.studies.executors import TaskFailure
from saddlectl.studies.figures import OMEGA_RATIO, RAD_S_PER_KHZ, Figures, new_figure
from saddlectl.studies.map_tasks import point_setup
from saddlectl.studies.param_checks import OmegaRatio, check_steps
from saddlectl.studies.registry import StudyKind, register

#: f0 = w_pupil / (f NA), as ``beam.focusing.filling_factor`` of the setup schema allows it
FillingFactor = Annotated[float, Field(gt=0, le=10.0, allow_inf_nan=False)]
#: the pupil polarisations the study compares (``laser.polarization`` by name)
PolarizationName = Literal["x", "y", "circular"]


def _case_label(case: dict) -> str:
    return (f"{'aperture' if case['aperture'] else 'unclipped'}/{case['polarization']}/"
            f"f0={case['filling_factor']:g}/{case['omega_ratio']:g}")


def _distinct(name: str, values, label=str) -> None:
    """Refuse repeated entries of ``values`` (they index the tasks and the dataset)."""
    labels = [label(v) for v in values]
    for i, text in enumerate(labels):
        if text in labels[:i]:
            raise ValueError(f"{name}.{i}: got {values[i]!r}, repeating an earlier entry; expected "
                             "distinct values")


class MonteCarloCase(BaseModel):
    """One Monte Carlo point of the nonlinear plant with the vectorial field."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    aperture: bool
    filling_factor: FillingFactor
    polarization: PolarizationName
    omega_ratio: OmegaRatio = Field(description="Omega / Omega_c of the average shape (closed form)")


class MonteCarloParams(BaseModel):
    """The Monte Carlo check: cases, ensemble, duration and step."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    cases: tuple[MonteCarloCase, ...] = Field(min_length=1, default=(
        MonteCarloCase(aperture=False, filling_factor=1.0, polarization="x", omega_ratio=1.5),
        MonteCarloCase(aperture=False, filling_factor=1.0, polarization="x", omega_ratio=1.075),
        MonteCarloCase(aperture=False, filling_factor=1.0, polarization="circular", omega_ratio=1.075),
        MonteCarloCase(aperture=True, filling_factor=0.6, polarization="x", omega_ratio=1.5)))
    n_particles: int = Field(default=300, ge=2)
    duration_s: float = Field(default=3e-4, gt=0)
    dt_s: float = Field(default=5e-9, gt=0)
    save_every: int = Field(default=20, ge=1)

    @model_validator(mode="after")
    def _cases(self):
        _distinct("cases", self.cases, lambda c: _case_label(c.model_dump()))
        check_steps("duration_s", self.duration_s, "dt_s * save_every", self.dt_s * self.save_every)
        return self


class LensParams(BaseModel):
    """Parameters of a ``lens_vs_paraxial`` study."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    filling_factors: tuple[FillingFactor, ...] = Field(
        default=(0.4, 0.5, 0.6, 0.7, 0.8, 1.0, 1.2, 1.5, 2.0), min_length=1,
        description="f0 = w_pupil / (f NA) of the pupil field")
    apertures: tuple[bool, ...] = Field(default=(True, False), min_length=1,
                                        description="clipped at the NA (true) and unclipped (false)")
    polarizations: tuple[PolarizationName, ...] = Field(default=("x", "circular"), min_length=1)
    window_numerical_apertures: tuple[float, ...] = Field(
        default=(0.5, 0.6, 0.7, 0.8, 0.9), min_length=1,
        description="NAs of the feasibility-window figure (the setup's NA is always included)")
    floquet: bool = Field(default=True, description="Floquet threshold and map for linear polarisation")
    map_omega_ratios: tuple[OmegaRatio, ...] = Field(
        default=tuple(np.round(np.linspace(0.6, 2.0, 29), 4).tolist()), min_length=1,
        description="Omega / Omega_c (average shape) of the Floquet map")
    monte_carlo: MonteCarloParams | None = Field(
        default=MonteCarloParams(), description="the check on the nonlinear plant (null: none)")

    @model_validator(mode="after")
    def _grids(self):
        _distinct("filling_factors", self.filling_factors, lambda f: f"{f:g}")
        _distinct("apertures", self.apertures)
        _distinct("polarizations", self.polarizations)
        _distinct("map_omega_ratios", self.map_omega_ratios)
        _distinct("window_numerical_apertures", self.window_numerical_apertures, lambda a: f"{a:g}")
        for i, na in enumerate(self.window_numerical_apertures):
            if not 0 < na < 1:
                raise ValueError(f"window_numerical_apertures.{i}: got {na!r}, expected a number in (0, 1)")
        return self


#: the force models of every point: gradient only, and with the scattering force
FORCES = ("gradient", "with_scattering")


def window_point(item: dict) -> dict:
    """The lens window at one NA (a task function): f0_max (saddle), f0_min (axial equilibrium)."""
    setup = point_setup(item["base_setup"], {"laser.numerical_aperture": item["numerical_aperture"],
                                             "beam.focusing.aperture": True})
    p = setup.particle
    n = complex(p.refractive_index, p.extinction_coefficient)
    alpha = particle.POLARIZABILITIES[p.polarizability](p.radius, n, setup.laser.wavelength)
    window = lens_window(beam_spec(setup), lens_of(setup), re_alpha=alpha.real,
                         sigma_ext_m2=particle.extinction_cross_section(alpha, setup.laser.wavelength))
    return {"saddle_filling_factor_max": window.saddle_filling_factor_max,
            "axial_equilibrium_filling_factor_min": window.axial_equilibrium_filling_factor_min}


@functools.lru_cache(maxsize=4)
def _case_model(base_setup: str, filling_factor: float, aperture: bool, polarization: str) -> TrapModel:
    """The model of a Monte Carlo case (cases at other rates of the same lens share it, and with it
    the force surrogate's fit)."""
    return TrapModel(point_setup(base_setup, {"beam.focusing.filling_factor": filling_factor,
                                              "beam.focusing.aperture": aperture,
                                              "laser.polarization": polarization}))


def monte_carlo_point(item: dict) -> dict:
    """One Monte Carlo case (a task function): simulated and predicted lab variances, survival."""
    case, mc = item["case"], item["monte_carlo"]
    nan3 = [math.nan] * 3
    out = {"omega_rad_s": math.nan, "predicted_growth_per_s": math.nan, "survival": math.nan,
           "simulated_var_m2": nan3, "sigma_var_m2": nan3, "predicted_var_m2": nan3,
           "surrogate_error": math.nan, "surrogate": "", "status": PointStatus.OK.describe()}
    try:
        model = _case_model(item["base_setup"], case["filling_factor"], case["aperture"],
                            case["polarization"])
        omega = case["omega_ratio"] * model.omega_c_closed_form()
        surrogate = fit_force_surrogate(model)
        mean, start, growth = periodic_stationary_covariance(model, omega)
        out.update(omega_rad_s=omega, predicted_growth_per_s=growth, predicted_var_m2=np.diag(
            mean)[:3].tolist(), surrogate_error=surrogate.max_error, surrogate=surrogate.describe())
        n = mc["n_particles"]
        rng = np.random.default_rng(item["seed"])
        initial = (rng.multivariate_normal(model.equilibrium_state, start, size=n)
                   if np.all(np.isfinite(start)) else None)  # unstable: the default thermal start
        ds = simulate(model, omega=omega, duration_s=mc["duration_s"], dt_s=mc["dt_s"],
                      n_particles=n, seed=item["seed"], save_every=mc["save_every"], initial=initial,
                      surrogate=surrogate)
        out["survival"] = float(ds.survived.mean())
        kept = ds.survived.values
        if kept.sum() >= 2:
            d = ds.position.values[:, kept] - model.equilibrium_state[:3]
            per_particle = (d**2).mean(axis=0)
            out["simulated_var_m2"] = per_particle.mean(axis=0).tolist()
            out["sigma_var_m2"] = (per_particle.std(axis=0, ddof=1) / math.sqrt(kept.sum())).tolist()
    except (SaddlectlError, ArithmeticError) as exc:
        out["status"] = PointStatus.FAILED.describe(str(exc).splitlines()[0])
    return out


def lens_point(item: dict) -> dict:
    """One (aperture, polarisation, f0) point (a task function): shape, thresholds, map row."""

    nan3 = [math.nan] * 3
    ratios = item["map_omega_ratios"]
    out = {"transmission": math.nan, "omega_rad_s": nan3, "omega_x2": math.nan, "z_eq_m": math.nan,
           "omega_c_rad_s": math.nan, "omega_c_floquet_rad_s": math.nan,
           "growth_per_s": [math.nan] * len(ratios), "status": PointStatus.OK.describe()}
    try:
        model = TrapModel(point_setup(item["base_setup"], item["overrides"]))
        stiffness = model.focal_stiffness()
        out["transmission"] = model.beam.transmission
        out["omega_x2"] = float(stiffness[0])
        out["omega_rad_s"] = [math.copysign(math.sqrt(abs(w2)), w2) for w2 in stiffness]
        omega_c = model.omega_c_closed_form()
        out["omega_c_rad_s"] = omega_c
        problem = model.axial_equilibrium_problem()
        if problem is not None:
            out["status"] = f"failed: no axial equilibrium: {problem}"
            return out
        out["z_eq_m"] = model.z_eq_m
        if omega_c > 0 and item["floquet"] and not model.rigid:
            out["omega_c_floquet_rad_s"] = omega_c_floquet(model, rtol=1e-5)
            out["growth_per_s"] = [
                float(lab_frame_system(model, r * omega_c, frame="lab").floquet().growth_rate_per_s)
                for r in ratios]
        elif omega_c > 0:
            out["omega_c_floquet_rad_s"] = omega_c  # rigid (circular): the same shape at every angle
    except (SaddlectlError, ArithmeticError) as exc:
        out["status"] = PointStatus.FAILED.describe(str(exc).splitlines()[0])
    return out


def compute(model, params: LensParams, ctx) -> xr.Dataset:
    base_data = model.setup.model_dump(mode="json")
    base_data["beam"]["focusing"]["model"] = "vectorial"
    base_data["forces"]["scattering"] = False  # the Monte Carlo cases: gradient force only
    base = json.dumps(base_data)
    f0s, aps, pols = params.filling_factors, params.apertures, params.polarizations
    tasks = {}
    for s, force in enumerate(FORCES):
        for a in aps:
            for p in pols:
                for f in f0s:
                    tasks[f"{force}/{int(a)}/{p}/{f:g}"] = {
                        "base_setup": base, "map_omega_ratios": list(params.map_omega_ratios),
                        "floquet": params.floquet,
                        "overrides": {"beam.focusing.filling_factor": float(f),
                                      "beam.focusing.aperture": a, "laser.polarization": p,
                                      "forces.scattering": bool(s)}}
    results = ctx.map(lens_point, tasks, desc="lens points")
    shape = (len(FORCES), len(aps), len(pols), len(f0s))
    n_map = len(params.map_omega_ratios)
    trans, wx2, zeq, omc, omf = (np.full(shape, np.nan) for _ in range(5))
    omega = np.full((*shape, 3), np.nan)
    growth = np.full((*shape, n_map), np.nan)
    status = np.empty(shape, dtype=object)
    for index in np.ndindex(shape):
        s, i, j, k = index
        r = results[f"{FORCES[s]}/{int(aps[i])}/{pols[j]}/{f0s[k]:g}"]
        if isinstance(r, TaskFailure):
            status[index] = PointStatus.FAILED.describe(f"task {r.message}")
            continue
        trans[index], wx2[index], zeq[index] = r["transmission"], r["omega_x2"], r["z_eq_m"]
        omega[index] = r["omega_rad_s"]
        omc[index], omf[index] = r["omega_c_rad_s"], r["omega_c_floquet_rad_s"]
        growth[index] = r["growth_per_s"]
        status[index] = r["status"]
    paraxial = _paraxial_reference(model)
    window_vars, window_coords = _window(model, params, base, ctx)
    dims = ("force", "aperture", "polarization", "filling_factor")
    mc_vars, mc_coords = _monte_carlo(params, base, ctx)
    return xr.Dataset(
        {
            "transmission": (dims, trans, {"units": "1", "long_name": "power at the focus / pupil"}),
            "omega_rad_s": ((*dims, "axis"), omega, {
                "units": "rad/s", "long_name": "orientation-averaged focal frequencies (x' negative: "
                                               "trapping, i.e. no saddle)"}),
            "omega_x2": (dims, wx2, {"units": "rad^2/s^2", "long_name": "anti-trapping curvature"}),
            "z_eq_m": (dims, zeq, {"units": "m", "long_name": "axial equilibrium"}),
            "omega_c_rad_s": (dims, omc, {"units": "rad/s", "long_name": "closed form, average shape"}),
            "omega_c_floquet_rad_s": (dims, omf, {"units": "rad/s", "long_name": "Floquet threshold"}),
            "growth_per_s": ((*dims, "omega_ratio"), growth, {
                "units": "1/s", "long_name": "Floquet growth rate (linear polarisation)"}),
            "status": (dims, status.astype(str), {"units": "1"}),
            **mc_vars, **window_vars,
        },
        coords={"force": ("force", list(FORCES), {"units": "1"}),
                "aperture": ("aperture", np.array(aps, dtype=bool), {"units": "1"}),
                "polarization": ("polarization", list(pols), {"units": "1"}),
                "filling_factor": ("filling_factor", np.array(f0s, float), {"units": "1"}),
                "axis": ("axis", ["x", "y", "z"], {"units": "1"}),
                "omega_ratio": ("omega_ratio", np.array(params.map_omega_ratios), {"units": "1"}),
                **mc_coords, **window_coords},
        attrs={"numerical_aperture": model.setup.laser.numerical_aperture,
               "paraxial_omega_rad_s": paraxial[0], "paraxial_omega_c_rad_s": paraxial[1],
               "monte_carlo": "none" if params.monte_carlo is None else (
                   f"{params.monte_carlo.n_particles} particles, {params.monte_carlo.duration_s:g} s, "
                   f"dt {params.monte_carlo.dt_s:g} s, full plant with the vectorial force surrogate, "
                   "started in the predicted state; variances averaged over the run")},
    )


def _monte_carlo(params: LensParams, base: str, ctx) -> tuple[dict, dict]:
    """The Monte Carlo cases' data variables and coordinate (empty without ``monte_carlo``)."""
    mc = params.monte_carlo
    if mc is None:
        return {}, {}
    tasks = {_case_label(c.model_dump()): {"base_setup": base, "case": c.model_dump(),
                                           "monte_carlo": mc.model_dump(), "seed": 1500 + i}
             for i, c in enumerate(mc.cases)}
    results = ctx.map(monte_carlo_point, tasks, desc="Monte Carlo cases")
    labels = list(tasks)
    ok = [None if isinstance(r, TaskFailure) else r for r in (results[k] for k in labels)]

    def column(key):
        return np.array([r[key] if r is not None else np.nan for r in ok], float)

    def rows(key):
        return np.array([r[key] if r is not None else [np.nan] * 3 for r in ok], float)

    dim = ("mc_case",)
    axis = ("mc_case", "axis")
    data = {
        "mc_omega_rad_s": (dim, column("omega_rad_s"), {"units": "rad/s"}),
        "mc_predicted_growth_per_s": (dim, column("predicted_growth_per_s"), {
            "units": "1/s", "long_name": "mean-square growth rate of the periodic linearisation"}),
        "mc_survival": (dim, column("survival"), {"units": "1"}),
        "mc_simulated_var_m2": (axis, rows("simulated_var_m2"), {"units": "m^2"}),
        "mc_sigma_var_m2": (axis, rows("sigma_var_m2"), {"units": "m^2"}),
        "mc_predicted_var_m2": (axis, rows("predicted_var_m2"), {"units": "m^2"}),
        "mc_surrogate_error": (dim, column("surrogate_error"), {
            "units": "1", "long_name": "largest surrogate force error / largest force in its region"}),
        "mc_surrogate": (dim, [r["surrogate"] if r is not None else "" for r in ok], {"units": "1"}),
        "mc_status": (dim, [r["status"] if r is not None
                            else PointStatus.FAILED.describe(f"task {results[k].message}")
                            for r, k in zip(ok, labels, strict=True)], {"units": "1"}),
    }
    return data, {"mc_case": ("mc_case", labels, {"units": "1"})}


def _window(model, params: LensParams, base: str, ctx) -> tuple[dict, dict]:
    """The window's data variables over NA (the setup's NA included)."""
    nas = sorted({*params.window_numerical_apertures, model.setup.laser.numerical_aperture})
    tasks = {f"{na:g}": {"base_setup": base, "numerical_aperture": na} for na in nas}
    results = ctx.map(window_point, tasks, desc="lens windows")

    def column(key):
        return np.array([np.nan if isinstance(r, TaskFailure) else r[key]
                         for r in (results[f"{na:g}"] for na in nas)], float)

    dim = ("window_na",)
    return ({"saddle_filling_factor_max": (dim, column("saddle_filling_factor_max"), {
                "units": "1", "long_name": "largest f0 with a saddle (behind the aperture)"}),
             "axial_equilibrium_filling_factor_min": (dim, column("axial_equilibrium_filling_factor_min"), {
                 "units": "1", "long_name": "smallest f0 with an axial equilibrium (scattering; "
                                            "NaN: no window)"})},
            {"window_na": ("window_na", np.array(nas, float), {"units": "1"})})


def _paraxial_reference(model) -> tuple[list[float], float]:

    setup = point_setup(model.setup.model_dump_json(), {"forces.scattering": False,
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
           "monte_carlo": {"method": ds.attrs["monte_carlo"], "cases": _monte_carlo_summary(ds)},
           "cases": {}}
    na = ds.attrs["numerical_aperture"]
    at_na = ds.sel(window_na=na)
    out["saddle_filling_factor_max"] = float(at_na["saddle_filling_factor_max"])
    out["axial_equilibrium_filling_factor_min"] = float(at_na["axial_equilibrium_filling_factor_min"])
    out["window"] = {f"{v:g}": {"saddle_filling_factor_max": float(ds["saddle_filling_factor_max"][i]),
                                "axial_equilibrium_filling_factor_min": float(
                                    ds["axial_equilibrium_filling_factor_min"][i])}
                     for i, v in enumerate(ds["window_na"].values)}
    f0s = ds["filling_factor"].values
    for force, a, p in itertools.product(ds["force"].values, ds["aperture"].values,
                                         ds["polarization"].values):
        sel = ds.sel(force=force, aperture=a, polarization=p)
        key = f"{'aperture' if a else 'unclipped'}/{p}" + ("" if force == "gradient" else f"/{force}")
        out["cases"][key] = {
            "saddle_limit_filling_factor": saddle_limit(f0s, sel["omega_x2"].values),
            "by_filling_factor": {
                f"{f:g}": {"transmission": float(sel["transmission"].values[k]),
                           "omega_hz": (sel["omega_rad_s"].values[k] / (2 * math.pi)).tolist(),
                           "omega_c_hz": float(sel["omega_c_rad_s"].values[k]) / (2 * math.pi),
                           "z_eq_m": float(sel["z_eq_m"].values[k]),
                           "omega_c_floquet_hz": float(sel["omega_c_floquet_rad_s"].values[k])
                           / (2 * math.pi),
                           "status": str(sel["status"].values[k])}
                for k, f in enumerate(f0s)}}
    return out


def _monte_carlo_summary(ds: xr.Dataset) -> dict:
    """Per Monte Carlo case: survival against the predicted growth, simulated / predicted variances."""
    if "mc_case" not in ds.coords:
        return {}
    out = {}
    for label in ds["mc_case"].values:
        sel = ds.sel(mc_case=label)
        pred, sim = sel["mc_predicted_var_m2"].values, sel["mc_simulated_var_m2"].values
        growth = float(sel["mc_predicted_growth_per_s"])
        out[str(label)] = {
            "omega_hz": float(sel["mc_omega_rad_s"]) / (2 * math.pi),
            "predicted_growth_per_s": growth,
            "predicted_stable": bool(growth < 0),
            "survival_fraction": float(sel["mc_survival"]),
            "simulated_variance_m2": sim.tolist(), "predicted_variance_m2": pred.tolist(),
            "simulated_over_predicted": (sim / pred).tolist(),
            "sigma_of_ratio": (sel["mc_sigma_var_m2"].values / pred).tolist(),
            "surrogate_error": float(sel["mc_surrogate_error"]),
            "status": str(sel["mc_status"].values)}
    return out


def plot(ds: xr.Dataset) -> Figures:
    f0s = ds["filling_factor"].values
    n_panels = 5 if "mc_case" in ds.coords else 4
    fig, axes = new_figure(figsize=(4.7 * n_panels, 4.2), nrows=1, ncols=n_panels)
    styles = {True: "-", False: "--"}
    gradient = ds.sel(force="gradient")
    for a in ds["aperture"].values:
        for j, p in enumerate(ds["polarization"].values):
            sel = gradient.sel(aperture=a, polarization=p)
            label = f"{'NA ' + format(ds.attrs['numerical_aperture'], 'g') if a else 'unclipped'}, {p}"
            for k, name in enumerate(("$x'$ (anti-trapping)", "$y'$", "$z$")):
                axes[0].plot(f0s, sel["omega_rad_s"].values[:, k] / RAD_S_PER_KHZ, styles[bool(a)],
                             marker=".", color=f"C{k}", alpha=1.0 if j == 0 else 0.5,
                             label=f"{name}: {label}" if j == 0 or k == 0 else None)
            closed = np.where(sel["omega_c_rad_s"].values > 0, sel["omega_c_rad_s"].values, np.nan)
            axes[1].plot(f0s, closed / RAD_S_PER_KHZ, styles[bool(a)], marker=".",
                         color=f"C{j}", label=f"closed form, {label}")
            if p != "circular":
                axes[1].plot(f0s, sel["omega_c_floquet_rad_s"].values / RAD_S_PER_KHZ, styles[bool(a)],
                             marker="x", color="C3", label=f"Floquet, {label}")
    for k in range(3):
        axes[0].axhline(ds.attrs["paraxial_omega_rad_s"][k] / RAD_S_PER_KHZ, color=f"C{k}", ls=":", lw=1)
    axes[1].axhline(ds.attrs["paraxial_omega_c_rad_s"] / RAD_S_PER_KHZ, color="k", ls=":", lw=1,
                    label="paraxial model")
    axes[0].axhline(0, color="k", lw=0.6)
    axes[0].set(xlabel="filling factor $f_0$",
                ylabel=r"orientation-averaged $\omega/2\pi$ [kHz]",
                title="focal frequencies (dotted: paraxial)")
    axes[1].set(xlabel="filling factor $f_0$", ylabel=r"$\Omega_c/2\pi$ [kHz]",
                title="rotation threshold (none: no saddle)")
    axes[0].legend(fontsize=6)
    axes[1].legend(fontsize=6)
    linear = [p for p in ds["polarization"].values if p != "circular"]
    if linear:
        sel = gradient.sel(aperture=ds["aperture"].values[0], polarization=linear[0])
        growth = sel["growth_per_s"].values.T
        mesh = axes[2].pcolormesh(f0s, ds["omega_ratio"].values, np.sign(growth) * np.log10(
            1 + np.abs(growth)), cmap="RdBu_r", shading="nearest")
        fig.colorbar(mesh, ax=axes[2], label=r"$\mathrm{sign}(g)\,\log_{10}(1 + |g| \cdot 1\,\mathrm{s})$")
        axes[2].set(xlabel="filling factor $f_0$", ylabel=f"{OMEGA_RATIO} (average shape)",
                    title=f"Floquet growth rate $g$, polarisation {linear[0]}")
    _plot_window(axes[3], ds)
    if n_panels == 5:
        _plot_monte_carlo(axes[4], ds)
    return {"lens_vs_paraxial": fig}


def _plot_window(ax, ds: xr.Dataset) -> None:
    """The feasibility window over NA: a saddle below f0_max, an axial equilibrium above f0_min."""
    nas = ds["window_na"].values
    f_max = ds["saddle_filling_factor_max"].values
    f_min = ds["axial_equilibrium_filling_factor_min"].values
    ax.plot(nas, f_max, "o-", color="C0", label=r"saddle below $f_{0,\max}$")
    ax.plot(nas, f_min, "s-", color="C3", label=r"axial equilibrium above $f_{0,\min}$ (scattering)")
    ax.fill_between(nas, f_min, f_max, where=np.isfinite(f_min), color="C2", alpha=0.3, label="window")
    ax.set(xlabel="numerical aperture (clipped)", ylabel="filling factor $f_0$",
           title="feasibility window of the lens")
    ax.legend(fontsize=6)


def _plot_monte_carlo(ax, ds: xr.Dataset) -> None:
    """Simulated / predicted lab variances per case (with sigma), survival and predicted stability."""
    labels = [str(v) for v in ds["mc_case"].values]
    ratio = ds["mc_simulated_var_m2"].values / ds["mc_predicted_var_m2"].values
    sigma = ds["mc_sigma_var_m2"].values / ds["mc_predicted_var_m2"].values
    for k, name in enumerate("xyz"):
        ax.errorbar(np.arange(len(labels)) + 0.1 * (k - 1), ratio[:, k], yerr=sigma[:, k], fmt="o",
                    color=f"C{k}", label=rf"$\langle {name}^2\rangle$")
    ax.axhline(1.0, color="k", lw=0.6)
    ticks = [f"{label}\nsurvival {s:.2f}, {'stable' if g < 0 else 'unstable'}" for label, s, g in zip(
        labels, ds["mc_survival"].values, ds["mc_predicted_growth_per_s"].values, strict=True)]
    ax.set_xticks(np.arange(len(labels)), ticks, fontsize=5.5, rotation=20, ha="right")
    ax.set(ylabel="simulated / predicted variance", ylim=(0.8, 1.2),
           title="nonlinear plant (vectorial field) vs periodic theory")
    ax.legend(fontsize=7)


register(StudyKind("lens_vs_paraxial", "vectorial lens (Richards-Wolf) against the paraxial model: "
                   "focal frequencies, Omega_c and the Floquet threshold against the filling factor",
                   LensParams, compute, summarize, plot))
