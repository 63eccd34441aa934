# The paper's Fig. 7 (and Fig. 10c,d): lab-frame x PSD at Omega/Omega_c = 2 and 1.1, simulated
# ensemble (linear and full plants) against the analytic PSD of the linear model.
name: paper_fig7_psd
kind: psd
description: Lab-frame PSD peaks against the analytic rotating-frame susceptibility prediction
model: ../models/paper_table1.yaml
seed: 7
params:
  omega_ratios: [2.0, 1.1]
  plants: [linear, full]
  n_particles: 200
  duration_s: 4.0e-3
  discard_s: 0.5e-3
  dt_s: 1.6666666666666667e-08  # 1/6 of the 100 ns sampling, below dt_s auto at 2 Omega_c (17.0 ns)
  save_every: 6  # 100 ns
  segment_s: 0.5e-3
smoke:
  n_particles: 6
  duration_s: 0.5e-3
  discard_s: 0.1e-3
  segment_s: 0.1e-3
