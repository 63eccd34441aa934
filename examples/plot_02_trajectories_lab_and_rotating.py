"""
Trajectories in the lab and the rotating frame
==============================================

Simulate a small ensemble on the nonlinear stochastic plant (:func:`saddlectl.simulate`: the
CasADi lab-frame dynamics as numba kernels, a stochastic Runge–Kutta scheme for the thermal
noise) at 1.5 Omega_c, where the saddle traps, and at 0.5 Omega_c, where the particle escapes; then
look at the same motion in the frame that turns with the saddle
(:func:`saddlectl.simulator.to_rotating_frame`).
"""

# %%
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import saddlectl
from saddlectl.simulator import radial_distance, to_rotating_frame

# the repository (this script is in examples/, where the gallery runs it without __file__)
ROOT = Path(__file__).resolve().parent.parent if "__file__" in globals() else Path.cwd().parent
model = saddlectl.load_model(ROOT / "models" / "paper_table1.yaml")
omega_c = model.omega_c_closed_form()
w0 = model.beam.waist_m

# %%
# Two rotation rates, 8 particles each, 60 us
# -------------------------------------------
# ``dt_s="auto"`` picks the largest step verified by the ``step_convergence`` study; initial
# states are thermal (the Gaussian tweezer of the same power at z_eq).
runs = {}
for ratio in (1.5, 0.5):
    runs[ratio] = saddlectl.simulate(model, omega=ratio * omega_c, duration_s=60e-6, dt_s="auto",
                                     n_particles=8, seed=1, save_every=2)
    ds = runs[ratio]
    print(f"Omega = {ratio} Omega_c: step {ds.attrs['dt_s'] * 1e9:.0f} ns, "
          f"survived {int(ds.survived.sum())} of {ds.sizes['particle']}")

# %%
# Lab frame and rotating frame
# ----------------------------
# The same three trapped particles seen from the lab and from the frame turning with the saddle
# (x' = x cos theta + y sin theta), where the potential is static; the lab-frame frequencies are
# the rotating-frame ones shifted by +-Omega.
trapped = runs[1.5]
rotating = to_rotating_frame(trapped)
fig, axes = plt.subplots(1, 3, figsize=(13, 4), constrained_layout=True)
for p in range(3):
    lab = trapped.position.isel(particle=p)
    rot = rotating.position.isel(particle=p)
    axes[0].plot(lab.sel(axis="x") / w0, lab.sel(axis="y") / w0, lw=0.6)
    axes[1].plot(rot.sel(axis="xp") / w0, rot.sel(axis="yp") / w0, lw=0.6)
axes[0].set(xlabel="x / w0", ylabel="y / w0", title=r"lab frame, $\Omega = 1.5\,\Omega_c$", aspect="equal")
axes[1].set(xlabel="x' / w0", ylabel="y' / w0", title="rotating frame (same particles)", aspect="equal")
for ratio, ds in runs.items():
    r = radial_distance(ds) / w0
    t_us = ds.time * 1e6
    axes[2].plot(t_us, r.median("particle"), label=rf"$\Omega = {ratio}\,\Omega_c$ (median)")
    axes[2].fill_between(t_us, r.min("particle"), r.max("particle"), alpha=0.2)
axes[2].set(xlabel="time [us]", ylabel=r"$\sqrt{x^2 + y^2}$ / w0", yscale="log",
            title="radial distance (NaN after an escape)")
axes[2].legend()
plt.show()

# %%
# The dataset carries units and the run's description
print({k: trapped.attrs[k] for k in ("plant", "integrator", "force_model", "schedule")})
print(f"escape times at 0.5 Omega_c [us]: {np.round(runs[0.5].escape_time.values * 1e6, 1)}")
