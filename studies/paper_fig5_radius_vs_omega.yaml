# The paper's Fig. 5: mean radial position over the last 1 ms of 10 ms runs against Omega/Omega_c,
# 20 runs per point, linear and full plants (Table I, 10 mbar).
name: paper_fig5_radius_vs_omega
kind: radius_vs_omega
description: Regimes of motion against the rotation rate - side lobe, escape, dynamically trapped
model: ../models/paper_table1.yaml
seed: 5
params:
  omega_ratios: [0.05, 0.1, 0.2, 0.3, 0.5, 0.7, 0.8, 0.85, 0.9, 0.95, 1.0, 1.1, 1.3, 1.6, 2.0]
  plants: [linear, full]
  n_runs: 20
  duration_s: 10.0e-3
  dt_s: auto  # 17-49 ns over the rates (simulate's accuracy-chosen step, see step_convergence)
  average_last_s: 1.0e-3
  save_every: 100
smoke:
  omega_ratios: [0.1, 0.5, 1.2]
  n_runs: 3
  duration_s: 0.1e-3
  average_last_s: 0.05e-3
