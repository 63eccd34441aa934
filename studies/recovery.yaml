# Recovery after a state expansion (issue 17, item 2): the quantum setup's feedback-cooled particle
# is expanded along lab x by the optimal switching stop (1.5 Omega_c -> 0 within 15 us), then the
# rotation is spun up at the slew limit (to a peak rate, then to 1.5 Omega_c) and, once Omega has
# settled, the LQG feedback starts from a zero estimate: a recapture design (input weight, filter
# noise factor) for switch_after_s, then the initial state's design. The optimised recovery is the
# candidate (peak x input weight x filter factor x switch) with the shortest predicted cycle among
# those within recapture_tolerance of the best predicted recapture; the naive one jumps straight
# back to 1.5 Omega_c with the initial design. Both run on the nonlinear simulator (500 particles
# from the Gaussian Wigner function of the initial state).
name: recovery
kind: recovery
description: Recapture and re-cooling after a state expansion, optimised spin-up and recapture LQG against the naive jump back
model: ../models/quantum_uhv.yaml
seed: 73
params:
  omega0_ratio: 1.5
  omega_max_ratio: 2.0
  duration_s: 15.0e-6
  slew_limit_rad_s2: 1.0e12
  objective:
    direction_rad: 0.0
    linear_fraction: 0.1
    escape_probability_max: 0.01
  initial: {kind: lqg, input_weight: 0.1}
  levels_omega_ratio: [1.5, 1.05, 0.0]
  peak_omega_ratios: [1.5, 1.75, 2.0]
  recapture_input_weights: [0.1, 0.03, 0.3]
  recapture_filter_noise_factors: [1.0, 100.0, 1000.0, 10000.0]
  switch_after_s: [2.0e-6, 3.0e-6, 4.0e-6, 5.0e-6, 6.0e-6, 8.0e-6, 10.0e-6, 12.0e-6, 14.0e-6, 16.0e-6, 18.0e-6, 20.0e-6, 22.0e-6, 24.0e-6, 28.0e-6, 32.0e-6, 40.0e-6, 48.0e-6]
  recapture_tolerance: 1.0e-3
  sample_rate_hz: 10.0e6
  cooling_s: 300.0e-6
  n_particles: 500
  n_snapshots: 400
  dt_s: 1.6666666666666667e-08  # 1/6 of the 10 MHz sample period: the accuracy-chosen step (dt_s auto: 16.7 ns)
  plant: full
smoke:
  grid_points: 6
  starts: 1
  max_iter: 10
  duration_s: 10.0e-6
  cooling_s: 90.0e-6
  n_particles: 24
  n_snapshots: 80
  peak_omega_ratios: [1.5, 2.0]
  recapture_input_weights: [0.1]
  recapture_filter_noise_factors: [1.0, 1000.0]
  switch_after_s: [8.0e-6, 12.0e-6]
  capture_scan_directions: 6
