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
  dt_s: 25.0e-9  # dt_s auto at 1.0 Omega_c: 25.5 ns (step_convergence verifies up to 50 ns)
  save_every: 16  # 400 ns
smoke:
  duration_s: 0.6e-3
  show_last_s: 0.2e-3
