# State expansion: stop the rotation from 1.5 Omega_c to 0 within T = 15 us so that the particle
# (LQG-cooled in the rotating trap) expands along lab x on the inverted potential. Smooth optimal
# ramp (CasADi Opti + IPOPT with L-BFGS, single shooting on the lab-frame covariance, warm-started
# from the optimal switching protocol through the warm-start levels) against that switching
# protocol and a naive linear ramp over T, all run on the nonlinear simulator with 500 particles.
name: expansion_ramp
kind: expansion_ramp
description: Smooth optimal stop of the rotation for state expansion, verified by Monte Carlo
model: ../models/paper_feedback.yaml
seed: 61
params:
  omega0_ratio: 1.5
  omega_max_ratio: 2.0
  duration_s: 15.0e-6
  slew_limit_rad_s2: 1.0e12      # 2.6 us for the full stop (AOM shift 840 kHz -> 0)
  objective:
    direction_rad: 0.0           # expand along lab x
    perp_weight: 1.0
    axial_weight: 0.5
    linear_fraction: 0.1         # linear region: 10 % of the peak separation (120 nm)
    escape_probability_max: 0.01
  initial: {kind: lqg, input_weight: 100.0}
  warm_start_levels_omega_ratio: [1.5, 1.05, 0.0]
  intervals: 30
  smoothing_weight: 0.1
  max_iter: 500
  n_particles: 500
  dt_s: 1.6666666666666667e-08  # 1/60 us, below dt_s auto at 2 Omega_c (17.0 ns; step_convergence verifies up to 50 ns)
  plant: full
  extend_s: 5.0e-6               # beyond T: where does the linear prediction fail?
smoke:
  intervals: 6
  max_iter: 5
  warm_start_grid_points: 6
  warm_start_starts: 1
  warm_start_max_iter: 10
  duration_s: 10.0e-6
  rk4_step: 0.4
  n_particles: 24
  extend_s: 1.0e-6
