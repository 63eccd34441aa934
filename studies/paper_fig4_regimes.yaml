# The paper's Fig. 4: lab-frame trajectories at Omega/Omega_c = 0.1 (follows a side lobe),
# 0.5 (escapes) and 1.0 (dynamically trapped), drawn over the intensity map.
name: paper_fig4_regimes
kind: trajectories
description: The three regimes of motion in the rotating saddle (full optical potential)
model: ../models/paper_table1.yaml
seed: 4
params:
  omega_ratios: [0.1, 0.5, 1.0]
  plant: full
  n_particles: 1
  duration_s: 10.0e-3
  show_last_s: 0.4e-3
  dt_s: 20.0e-9  # within the steps step_convergence verifies (auto: 25-46 ns at these rates)
  save_every: 20
smoke:
  duration_s: 0.6e-3
  show_last_s: 0.2e-3
