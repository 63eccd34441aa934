"""
Omega_c and the stability map of your setup
===========================================

Load a setup, read its critical rotation rate (closed form and the full linearisation at the
equilibrium z_eq that the scattering force sets), and map the lab-frame Floquet stability of the
saddle over the rotation rate and a second parameter: here the ellipticity of the focal spot, at
two pressures.

Start from your own setup: copy ``models/paper_table1.yaml``, change the particle, the laser and
the gas, and point ``SETUP`` at it (or override single values, as done below for the pressure).
"""

# %%
# The setup and its critical rotation rate
# ----------------------------------------
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import saddlectl
from saddlectl.stability import floquet_batch, lab_frame_system

# the repository (this script is in examples/, where the gallery runs it without __file__)
ROOT = Path(__file__).resolve().parent.parent if "__file__" in globals() else Path.cwd().parent
SETUP = ROOT / "models" / "paper_table1.yaml"

model = saddlectl.load_model(SETUP)
derived = model.derived()  # the same keys as `saddlectl info --json`
omega_c = model.omega_c_closed_form()  # rad/s, focal plane, with gas damping
print(f"w0 = {derived['waist_m'] * 1e9:.0f} nm, z_eq = {derived['z_eq_m'] * 1e9:.0f} nm")
print("omega_x, omega_y, omega_z / 2 pi = "
      + ", ".join(f"{derived[f'omega_{a}_rad_s'] / (2 * np.pi) / 1e3:.0f}" for a in "xyz") + " kHz")
print(f"Omega_c / 2 pi = {omega_c / (2 * np.pi) / 1e3:.1f} kHz (closed form)")
print(f"boundary of the full linearisation at z_eq: {model.omega_c_numerical() / omega_c:.3f} Omega_c")

# %%
# Rotating-frame eigenvalues against Omega
# ----------------------------------------
# The saddle is stable where every eigenvalue of the rotating-frame linearisation has a negative
# real part (:meth:`~saddlectl.TrapModel.max_real_eigenvalue`).
ratios = np.linspace(0.0, 2.0, 101)
growth = np.array([model.max_real_eigenvalue(r * omega_c) for r in ratios])

# %%
# A Floquet map: Omega against the ellipticity of the focus
# ----------------------------------------------------------
# A lab-fixed ellipticity makes the problem periodic in the lab frame (period pi / Omega): the
# Floquet multipliers of :func:`~saddlectl.stability.lab_frame_system` decide. One column of the
# map is one call of :func:`~saddlectl.stability.floquet_batch`. ``stability_map`` studies
# (``studies/map_ellipticity.yaml``) do the same on a process pool or a Dask cluster.
omega_ratios = np.linspace(0.8, 1.5, 36)
ellipticities = np.linspace(0.0, 0.5, 11)
maps = {}
for pressure in ("10 mbar", "1e-5 mbar"):
    m = saddlectl.load_model(SETUP, {"gas.pressure": pressure})
    growth_map = np.empty((ellipticities.size, omega_ratios.size))
    for i, e in enumerate(ellipticities):
        systems = [lab_frame_system(m, r * omega_c, ellipticity=e) for r in omega_ratios]
        growth_map[i] = floquet_batch(systems).growth_rate_per_s
    maps[pressure] = growth_map

# %%
# The figure
# ----------
fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), constrained_layout=True)
axes[0].plot(ratios, growth)
axes[0].axhline(0.0, color="k", lw=0.5)
axes[0].axvline(1.0, color="gray", ls="--", lw=0.8, label="closed-form $\\Omega_c$")
axes[0].set(xlabel=r"$\Omega / \Omega_c$", ylabel="largest Re(eigenvalue) [1/s]",
            title="rotating frame, z = z_eq", yscale="symlog")
axes[0].legend()
for ax, (pressure, growth_map) in zip(axes[1:], maps.items(), strict=True):
    image = ax.pcolormesh(omega_ratios, ellipticities, np.sign(growth_map) * np.log10(1 + np.abs(growth_map)),
                          cmap="RdBu_r", vmin=-6, vmax=6, shading="nearest")
    ax.contour(omega_ratios, ellipticities, growth_map, levels=[0.0], colors="k")
    ax.set(xlabel=r"$\Omega / \Omega_c$", ylabel="ellipticity e", title=f"lab-frame Floquet, {pressure}")
fig.colorbar(image, ax=axes[1:], label="sign(g) log10(1 + |g| s)")
plt.show()
