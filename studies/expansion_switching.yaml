# State expansion by optimal switching: bang-bang Omega sequences (switches at the slew limit)
# through given levels, the dwell times optimised (CasADi + IPOPT from a grid search) for the same
# objective as studies/expansion_ramp.yaml; each protocol run on the nonlinear simulator.
name: expansion_switching
kind: expansion_switching
description: Optimal switching times for state expansion, verified by Monte Carlo
model: ../models/paper_feedback.yaml
seed: 62
params:
  omega0_ratio: 1.5
  omega_max_ratio: 2.0
  duration_s: 15.0e-6
  slew_limit_rad_s2: 1.0e12
  objective:
    direction_rad: 0.0
    perp_weight: 1.0
    axial_weight: 0.5
    linear_fraction: 0.1
    escape_probability_max: 0.01
  initial: {kind: lqg, input_weight: 100.0}
  levels_omega_ratio:
    - [1.5, 0.0]                 # one stop
    - [1.5, 1.05, 0.0]           # pause just above Omega_c
    - [1.5, 1.05, 0.5, 0.0]      # and once inside the unstable band
  grid_points: 24
  n_particles: 500
  dt_s: 1.6666666666666667e-08  # 1/60 us, below dt_s auto at 2 Omega_c (17.0 ns; step_convergence verifies up to 50 ns)
  plant: full
  extend_s: 5.0e-6
smoke:
  grid_points: 6
  starts: 1
  max_iter: 10
  levels_omega_ratio:
    - [1.5, 0.0]
  n_particles: 24
  extend_s: 1.0e-6
