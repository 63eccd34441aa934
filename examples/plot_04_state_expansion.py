"""
Plan and verify a state expansion
=================================

Stop the rotation so that the particle, cooled in the rotating trap, ends on the inverted potential
along lab x and its state expands there. The plan: the optimal switching times of a bang-bang
Omega sequence (:func:`saddlectl.protocols.optimal_switching`, CasADi + IPOPT) for the
linear-Gaussian model of the lab-frame motion
(:class:`saddlectl.linear.LinearGaussianModel`). The check: a small Monte Carlo of the same
protocol on the nonlinear simulator (:func:`saddlectl.verification.protocols.verify`).

The sizes here (a coarse grid, 10 IPOPT iterations, 24 particles) are those of the
``expansion_switching`` study's smoke mode; the study itself
(``studies/expansion_switching.yaml``) uses 500 particles and several level sequences.
"""

# %%
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import saddlectl
from saddlectl.linear import LinearGaussianModel
from saddlectl.protocols import (
    ExpansionObjective,
    ProblemSetup,
    initial_covariance,
    optimal_switching,
)
from saddlectl.verification.protocols import verify

# the repository (this script is in examples/, where the gallery runs it without __file__)
ROOT = Path(__file__).resolve().parent.parent if "__file__" in globals() else Path.cwd().parent
model = saddlectl.load_model(ROOT / "models" / "paper_feedback.yaml")
omega_c = model.omega_c_closed_form()
omega0 = 1.5 * omega_c

# %%
# The problem
# -----------
# Start: the LQG-cooled state at 1.5 Omega_c (input weight 100, as in the study files). Stop
# within T = 15 us with ``|dOmega/dt| <= 1e12 rad/s^2`` and Omega <= 2 Omega_c; the objective
# (:class:`~saddlectl.protocols.ExpansionObjective`, defaults) rewards the spread along lab x and
# penalises the spread across it and along z.
lgm = LinearGaussianModel(model)
p0 = initial_covariance(lgm, omega0, theta_rad=0.0, kind="lqg", input_weight=100.0)
problem = ProblemSetup(omega0, 15e-6, 2.0 * omega_c, 1e12, p0, ExpansionObjective(), 0.0)

# %%
# The plan: one stop, optimal dwell times
# ---------------------------------------
result = optimal_switching(lgm, problem, [omega0, 0.0], grid_points=6, starts=1, max_iter=10)
protocol = result.protocol
print(f"solver: {result.status}")
print(f"predicted expansion factor along x: {result.metrics['expansion_factor']:.0f}, "
      f"escape probability {result.metrics['escape_probability']:.1e}")

# %%
# The check on the nonlinear plant
# --------------------------------
# The prediction is the lab-frame covariance of the linear-Gaussian model
# (:meth:`~saddlectl.linear.LinearGaussianModel.propagate`); ``verify`` simulates 24 particles
# drawn from the same initial state, 1 us beyond T.
check = verify(lgm, protocol, p0, lambda ts: lgm.propagate(protocol, ts, p0)[1], n_particles=24,
               seed=1, dt_s=1e-9, extend_s=1e-6, n_snapshots=40)
print(f"survival at T: {check.attrs['survival_fraction']:.2f}; linear prediction fails from "
      f"{check.attrs['linear_failure_time_s'] * 1e6:.1f} us")

# %%
# The figure
# ----------
t_us = np.linspace(0.0, protocol.duration_s, 400)
fig, axes = plt.subplots(1, 3, figsize=(13, 4), constrained_layout=True)
axes[0].plot(t_us * 1e6, protocol.omega(t_us) / omega_c)
axes[0].axhline(1.0, color="gray", lw=0.5)
axes[0].set(xlabel="time [us]", ylabel=r"$\Omega / \Omega_c$", title=protocol.label)
time = check.time * 1e6
for axis, style in (("x", "-"), ("y", "--")):
    axes[1].semilogy(time, check.simulated_std.sel(axis=axis), style, label=f"simulated {axis}")
    axes[1].semilogy(time, check.predicted_std.sel(axis=axis), style, color="k", lw=0.7,
                     label=f"predicted {axis}")
    axes[2].plot(time, check.std_ratio.sel(axis=axis), style, label=axis)
for ax in axes[1:]:
    ax.axvline(protocol.duration_s * 1e6, color="gray", lw=0.5)
axes[1].set(xlabel="time [us]", ylabel="lab position std [m]", title="spread: simulator vs prediction")
axes[1].legend(fontsize=7)
axes[2].axhline(1.0, color="k", lw=0.5)
axes[2].set(xlabel="time [us]", ylabel="simulated / predicted std", ylim=(0, 2),
            title="24 particles, full plant")
axes[2].legend()
plt.show()

# %%
# The AOM waveforms of the protocol (the l = +-2 components shifted by +-Omega / pi) are one call
# away: ``protocol.export_waveform("stop.csv")``.
