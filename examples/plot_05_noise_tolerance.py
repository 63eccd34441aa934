"""
How much laser noise does the trap tolerate?
============================================

From the linearised trap (:mod:`saddlectl.stability.noise_response`): the heating of each normal
mode per unit white PSD of relative intensity noise (RIN), rotation phase noise and pointing noise,
the largest white level that keeps every mode's heating below a target for a particle in the ground
state, the mean-square stability limit of the multiplicative sources, and the narrow-band
heating kernel of RIN against frequency (:func:`saddlectl.stability.coloured_noise.heating_kernel`).
Then the heating your laser causes, from a ``noise:`` section given as overrides.

PSDs are one-sided per Hz. The ``noise_tolerance`` study (``studies/noise_tolerance.yaml``) does
the same with a simulator check.
"""

# %%
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import saddlectl
from saddlectl.quantum import MODE_NAMES, normal_modes, thermal_state
from saddlectl.stability import coloured_noise
from saddlectl.stability import noise_model as nm
from saddlectl.stability import noise_response as nr

# the repository (this script is in examples/, where the gallery runs it without __file__)
ROOT = Path(__file__).resolve().parent.parent if "__file__" in globals() else Path.cwd().parent
SETUP = ROOT / "models" / "paper_table1.yaml"
model = saddlectl.load_model(SETUP)
omega = 1.5 * model.omega_c_closed_form()
target = 1e4  # largest accepted heating of any mode [quanta/s]

# %%
# The reference state: the ground state of every mode
# ---------------------------------------------------
# Multiplicative noise heats in proportion to the energy, so the tolerance depends on the state it
# is evaluated at.
modes = normal_modes(model, omega)
ground = thermal_state(modes, occupations=np.zeros(3)).state_covariance(frame="rotating")
print("mode frequencies [kHz]:", np.round(modes.frequencies_hz / 1e3, 1), "Krein signs:", modes.krein_signs)

# %%
# White tolerances
# ----------------
units = {"relative_intensity": "1/Hz", "rotation_phase": "rad^2/Hz", "pointing": "m^2/Hz"}
heating_per_unit = {}
for source in nm.SOURCES:
    unit = nr.white_response(model, omega, nm.NoiseLevels.only(source, 1.0), reference_covariance=ground)
    heating_per_unit[source] = unit.heating_rates_quanta_per_s[source]  # linear in the level
    tolerance = target / heating_per_unit[source].max()
    limit = nr.ms_stability_limit(model, omega, source=source) if source in nm.MULTIPLICATIVE else np.inf
    print(f"{source:20s} tolerance {tolerance:.2g} {units[source]}, mean-square stability limit "
          f"{limit:.3g} {units[source]}")

# %%
# Narrow bands of RIN
# -------------------
# Heating per unit PSD in each band of a log grid (second order, ideal trap): the parametric
# lines at twice the mode frequencies stand out.
edges = np.geomspace(1e3, 1e7, 121)
kernel = coloured_noise.heating_kernel(model, omega, source="relative_intensity", edges_hz=edges,
                                       reference_covariance=ground)
centers = np.sqrt(edges[:-1] * edges[1:])

# %%
# Your laser
# ----------
# A white RIN of 1e-12 /Hz, written as a setup override of the ``noise:`` section (the same key
# works with ``--set`` on every command).
laser = saddlectl.load_model(SETUP, {"noise.relative_intensity.psd": "1e-12 1/Hz"})
response = nr.setup_noise_response(laser, omega, reference_covariance=ground)
rates = response.heating_rates_quanta_per_s["relative_intensity"]
print("heating by this laser's RIN [quanta/s]:", np.round(rates, 3))

# %%
# The figure
# ----------
fig, axes = plt.subplots(1, 2, figsize=(12, 4), constrained_layout=True)
x = np.arange(3)
for i, source in enumerate(nm.SOURCES):
    with np.errstate(divide="ignore"):
        per_mode = np.where(heating_per_unit[source] > 0, target / heating_per_unit[source], np.nan)
    axes[0].bar(x + (i - 1) * 0.27, per_mode / np.nanmin(per_mode), 0.27,
                label=f"{source} (min {np.nanmin(per_mode):.2g} {units[source]})")
axes[0].set(xticks=x, xticklabels=[n.replace("_", "\n") for n in MODE_NAMES], yscale="log",
            ylabel="tolerance / smallest tolerance", title=f"white tolerance per mode ({target:g} quanta/s)")
axes[0].legend(fontsize=7)
for k, name in enumerate(MODE_NAMES):
    with np.errstate(divide="ignore"):
        axes[1].loglog(centers, np.where(kernel[:, k] > 0, target / kernel[:, k], np.nan), label=name)
for f in modes.frequencies_hz:
    axes[1].axvline(2 * f, color="gray", lw=0.5, ls=":")
axes[1].set(xlabel="band centre [Hz]", ylabel="narrow-band RIN tolerance [1/Hz]",
            title="RIN in one narrow band (dotted: 2 x mode frequencies)")
axes[1].legend(fontsize=7)
plt.show()
