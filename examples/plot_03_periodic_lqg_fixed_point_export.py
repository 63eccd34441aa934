"""
A periodic LQG for an FPGA, in fixed point
==========================================

Design the sampled-data periodic LQG that an FPGA runs (N gain pairs per half-turn,
:func:`saddlectl.control.design_periodic_lqg`), quantise it to Q3.28
(:func:`saddlectl.io.quantize_design`), check the exact and the quantised closed loop
(:func:`saddlectl.control.check_design`), write a C header (:func:`saddlectl.io.export_gains`) and
run the design on the nonlinear simulator (:func:`saddlectl.verification.designs.simulate_designs`).

This is what ``saddlectl run studies/paper_fig9_lqg_cooling.yaml`` followed by
``saddlectl export-gains ... --format c-header --fixed-point Q3.28`` does from files.
"""

# %%
import math
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import saddlectl
from saddlectl.control import as_gain_design, check_design, design_periodic_lqg
from saddlectl.io import export_gains, quantize_design
from saddlectl.verification.designs import simulate_designs

# the repository (this script is in examples/, where the gallery runs it without __file__)
ROOT = Path(__file__).resolve().parent.parent if "__file__" in globals() else Path.cwd().parent
model = saddlectl.load_model(ROOT / "models" / "paper_feedback.yaml")  # has a `detection` section
omega = 1.5 * model.omega_c_closed_form()

# %%
# The design: 8 samples per half-turn
# -----------------------------------
# The sample rate must be commensurate with the rotation: pi fs / Omega = N, an integer.
n_per_half_turn = 8
fs = n_per_half_turn * omega / math.pi
design = design_periodic_lqg(model, omega, fs)
print(f"fs = {fs / 1e6:.3f} MHz, gains K {design.K.shape}, L {design.L.shape}")
print(f"largest closed-loop multiplier modulus: {np.abs(design.closed_loop_multipliers).max():.4f}")

# %%
# Quantise, check, export
# -----------------------
gains = as_gain_design(design)  # the exportable design (SI matrices, frames, units)
fixed = quantize_design(gains, "Q3.28")
check = check_design(gains, quantized=fixed.values)
fixed = fixed.with_closed_loop(check.exact, check.quantized)
print(f"checks ok: {check.ok}; slowest decay exact {check.exact_decay_rate_per_s:.4g} /s, "
      f"quantised {check.quantized_decay_rate_per_s:.4g} /s")
print(f"largest relative quantisation error: {fixed.report['max_rel_error']}")

with tempfile.TemporaryDirectory() as folder:
    paths = export_gains(gains, folder, "c-header", fixed_point=fixed,
                         source={"saddlectl_version": saddlectl.__version__},
                         verification=check.summary())
    header = paths[0].read_text()
    print([p.name for p in paths])
    print("\n".join(header.splitlines()[:6]))

# %%
# The closed loop on the nonlinear plant
# --------------------------------------
# 20 particles from the predicted stationary state, 50 us (the studies use hundreds of particles
# and longer runs). Occupations are per normal mode of the rotating-frame Hamiltonian.
sim = simulate_designs(model, {"periodic": design}, n_particles=20, duration_s=50e-6,
                       dt_s=1.0 / (10 * fs), seed=1, plant="full")["periodic"]
print("occupations simulated:", np.round(sim.simulated_mode_occupations, 1),
      " predicted:", np.round(sim.predicted_mode_occupations, 1))

# %%
# The figure
# ----------
fig, axes = plt.subplots(1, 3, figsize=(13, 4), constrained_layout=True)
k = np.arange(n_per_half_turn)
for row, col in ((0, 0), (0, 1), (1, 0), (1, 1)):
    axes[0].plot(k, design.K[:, row, col], "o-", ms=3, label=f"K[{'xy'[row]}, {'xy'[col]}]")
axes[0].set(xlabel="sample k within a half-turn", ylabel="position gain [N/m]",
            title="periodic state-feedback gains (lab frame)")
axes[0].legend(fontsize=7)
theta = np.linspace(0, 2 * np.pi, 200)
axes[1].plot(np.cos(theta), np.sin(theta), color="gray", lw=0.5)
for name, result, marker in (("exact", check.exact, "o"), ("Q3.28", check.quantized, "x")):
    mult = np.asarray(result["multipliers"])
    axes[1].plot(mult.real, mult.imag, marker, ls="none", label=name, mfc="none")
axes[1].set(xlabel="Re", ylabel="Im", title="closed-loop Floquet multipliers", aspect="equal")
axes[1].legend()
modes = ["slow\ntransverse", "fast\ntransverse", "axial"]
x = np.arange(3)
axes[2].bar(x - 0.2, sim.predicted_mode_occupations, 0.4, label="predicted")
axes[2].bar(x + 0.2, sim.simulated_mode_occupations, 0.4, label="simulated (20 particles)")
axes[2].set(xticks=x, xticklabels=modes, ylabel="occupation [quanta]", title="cooling on the full plant")
axes[2].legend()
plt.show()
