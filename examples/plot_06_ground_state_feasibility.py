"""
Can your setup reach the ground state?
======================================

For a grid of gas pressures and total detection efficiencies, design the sampled periodic LQG
(:func:`saddlectl.control.design_periodic_lqg`) with a state weight that counts quanta
(:func:`saddlectl.quantum.occupation_weight`), predict the occupation of each normal mode of the
rotating-frame Hamiltonian from its closed-loop covariance, and compare with the conditional-state
floor that no feedback goes below (:func:`saddlectl.quantum.conditional_occupations`).

The ``ground_state`` study (``studies/ground_state_feasibility.yaml``) does this on a finer grid,
with several designs per point, the recoil comparison and a Monte Carlo check.
"""

# %%
import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from scipy import constants

import saddlectl
from saddlectl.control import design_periodic_lqg
from saddlectl.frames import inverse_frame_transform
from saddlectl.quantum import MODE_NAMES, conditional_occupations, normal_modes, occupation_weight

# the repository (this script is in examples/, where the gallery runs it without __file__)
ROOT = Path(__file__).resolve().parent.parent if "__file__" in globals() else Path.cwd().parent
SETUP = ROOT / "models" / "paper_feedback.yaml"
base = saddlectl.load_model(SETUP)
omega = 1.5 * base.omega_c_closed_form()
fs = 12 * omega / math.pi  # 12 samples per half-turn
pressures_mbar = np.logspace(-9, -3, 7)
efficiencies = np.logspace(-2, 0, 5)


def occupations(pressure_mbar, eta):
    """Predicted occupations (LQG) and the conditional floor of the three normal modes."""
    overrides = {"gas.pressure": f"{pressure_mbar} mbar",
                 **{f"detection.efficiency.{axis}": eta for axis in "xyz"}}
    model = saddlectl.load_model(SETUP, overrides)
    modes = normal_modes(model, omega)
    q = constants.hbar * omega * occupation_weight(modes)  # [J] per quantum of each mode
    r = 1e-3 * np.eye(3) / (model.mass_kg * omega**2)  # cheap control
    design = design_periodic_lqg(model, omega, fs, Q=q, R=r)
    # the predicted lab-frame covariance at the samples, turned into the rotating frame
    t_inv = inverse_frame_transform(design.plant.thetas_rad, design.plant.omega_rad_s)
    covariance = (t_inv @ design.state_covariance @ np.swapaxes(t_inv, 1, 2)).mean(axis=0)
    a, _ = model.rotating_frame_matrices(omega)
    floor = conditional_occupations(modes, force_psd_N2_s=model.force_psd_two_sided,
                                    imprecision_psd_m2_s=model.imprecision_psd_two_sided,
                                    state_matrix=a)
    return modes.occupations(covariance), floor.occupations


# %%
# The grid
# --------
n = np.empty((pressures_mbar.size, efficiencies.size, 3))
n_floor = np.empty_like(n)
for i, p in enumerate(pressures_mbar):
    for j, eta in enumerate(efficiencies):
        n[i, j], n_floor[i, j] = occupations(p, eta)
best = n[0, -1]
print(f"at {pressures_mbar[0]:g} mbar and efficiency 1: n = " + ", ".join(
    f"{name} {v:.2f}" for name, v in zip(MODE_NAMES, best, strict=True)))

# %%
# The figure: occupation maps with the n = 1 contour, and a cut at efficiency 1
# ------------------------------------------------------------------------------
fig, axes = plt.subplots(1, 4, figsize=(15, 3.8), constrained_layout=True)
for k, name in enumerate(MODE_NAMES):
    ax = axes[k]
    image = ax.pcolormesh(efficiencies, pressures_mbar, np.log10(n[:, :, k]), vmin=-2, vmax=3,
                          cmap="viridis", shading="nearest")
    ax.contour(efficiencies, pressures_mbar, n[:, :, k], levels=[1.0], colors="w")
    ax.set(xscale="log", yscale="log", xlabel="detection efficiency", title=name.replace("_", " "))
axes[0].set_ylabel("pressure [mbar]")
fig.colorbar(image, ax=axes[:3], label="log10 occupation (white: n = 1)")
for k, name in enumerate(MODE_NAMES):
    line, = axes[3].loglog(pressures_mbar, n[:, -1, k], "o-", ms=3, label=name.replace("_", " "))
    axes[3].loglog(pressures_mbar, n_floor[:, -1, k], ":", color=line.get_color())
axes[3].axhline(1.0, color="k", lw=0.5)
axes[3].set(xlabel="pressure [mbar]", ylabel="occupation", title="efficiency 1 (dotted: floor)")
axes[3].legend(fontsize=7)
plt.show()
