"""
Calibrate your trap from detector signals
==========================================

A lab records its detector voltages at a known pressure and temperature and fits the motional
spectra (:func:`saddlectl.calibration.fit_records`, the Python side of ``saddlectl fit``). Here
the "lab" is the simulator: a hidden truth -- 7 % less laser power and 20 % more gas than the
setup file says, detector gains and white floors nobody told the fit -- gives 12 ms of x, y, z
voltages at 5 MHz. The fit starts from the setup file and returns the power, the pressure, the
gains [V/m] and floors [V^2/Hz] with their standard errors, the degenerate combinations (none
here) and a per-band goodness of fit. The lab-frame spectra of the rotating trap have their peaks
at ``|Omega +- nu|``.
"""

# %%
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import saddlectl
from saddlectl.calibration import fit_records
from saddlectl.io.detector_data import check_record

ROOT = Path(__file__).resolve().parent.parent if "__file__" in globals() else Path.cwd().parent
SETUP = ROOT / "models" / "paper_feedback.yaml"
start = saddlectl.load_model(SETUP, {"gas.pressure": "10 mbar"})  # what the lab believes
truth = saddlectl.load_model(SETUP, {"gas.pressure": "12 mbar", "laser.power": "465 mW"})
omega = 1.5 * start.omega_c_closed_form()

# %%
# The measured record: the truth's motion through unknown detector gains, plus white floors
# ------------------------------------------------------------------------------------------
ds = saddlectl.simulate(truth, omega=omega, duration_s=12e-3, dt_s=10e-9, n_particles=1, seed=7,
                        save_every=20, plant="linear", measurement_noise=False)
position = ds["position"].values[200:, 0]
rate_hz = 1.0 / (10e-9 * 20)
gains = {"x": 2e5, "y": 3e5, "z": 1e5}  # V/m
floors = {"x": 1e-11, "y": 2e-11, "z": 5e-12}  # V^2/Hz, one-sided
rng = np.random.default_rng(1)
volts = {c: gains[c] * (position[:, k] - position[:, k].mean())
         + rng.normal(0.0, np.sqrt(floors[c] * rate_hz / 2), position.shape[0])
         for k, c in enumerate("xyz")}
record = check_record({"sample_rate_hz": rate_hz, **volts}, source="simulated record")

# %%
# The fit
# -------
fit = fit_records(start, [record], omega_rad_s=omega)
print("status:", fit.status)
for key, true in (("laser.power", 0.465), ("gas.pressure", 1200.0)):
    est = fit.parameters[key]
    print(f"{key}: {est.value:.5g} +- {est.stderr:.2g} (truth {true:g})")
for c in "xyz":
    g = fit.detector_gain_V_per_m[c]
    print(f"gain {c}: {g.value:.4g} +- {g.stderr:.2g} V/m (truth {gains[c]:g})")
print("damping rate:", fit.derived["damping_rate_per_s"].to_json(), "1/s")

# %%
# Data against the fitted spectra
# -------------------------------
p, model = fit.periodograms[0], fit.model_psd_V2_per_hz[0]
fig, axes = plt.subplots(3, 1, figsize=(7, 7), sharex=True, layout="constrained")
for ax, c in zip(axes, "xyz", strict=True):
    ax.semilogy(p.frequency_hz / 1e3, p.psd_V2_per_hz[c], lw=0.6, label="measured")
    ax.semilogy(p.frequency_hz / 1e3, model[c], "k", lw=1, label="fitted")
    ax.set_ylabel(f"$S_{{V,{c}}}$ [V$^2$/Hz]")
axes[0].legend()
axes[-1].set_xlabel("lab frequency [kHz]")
plt.show()
