# State expansion in quantum units (issue 17, item 1): from the feedback-cooled state of the
# quantum setup (1e-9 mbar, 500 mW, detection efficiency 0.7; every normal mode below one quantum),
# stop the rotation from 1.5 Omega_c within T = 15 us so that the state expands along lab x. The
# optimal switching protocol, the optimal ramp and the slow stop held by MPC maximise the
# coherence length along x at T (propagated without cancellation) under a purity floor and the
# escape bound, switching the light off once the rotation has stopped (the light-off time
# optimised); they are compared with free expansion (light off at t = 0) and a Gaussian tweezer of
# the same power lowered to 0.2 of its frequency as fast as the slew allows; each protocol runs on
# the nonlinear simulator (500 particles from the Gaussian Wigner function of the initial state).
name: quantum_expansion
kind: quantum_expansion
description: Coherence length and purity of the expanded state against free expansion and a lowered tweezer
model: ../models/quantum_uhv.yaml
seed: 71
params:
  axis: x
  omega0_ratio: 1.5
  omega_max_ratio: 2.0
  duration_s: 15.0e-6
  slew_limit_rad_s2: 1.0e12
  objective:
    quantity: coherence            # maximise xi along direction_rad (lab x)
    direction_rad: 0.0
    perp_weight: 0.0
    axial_weight: 0.0
    linear_fraction: 0.1
    escape_probability_max: 0.01
    purity_floor: 1.0e-3           # purity of the three-axis state at T (initial 0.19)
  release: true                    # the light may go off once the rotation has stopped
  initial: {kind: lqg, input_weight: 0.1}   # LTI LQG: n = 0.23, 0.17, 0.95 (slow, fast transverse, axial)
  warm_start_levels_omega_ratio: [1.5, 1.05, 0.0]
  intervals: 30
  smoothing_weight: 0.1
  max_iter: 200
  rk4_step: 0.05                   # the optimisers' RK4 sub-step x fastest rate (J to ~1e-8 here)
  tweezer_final_ratio: 0.2
  mpc: {ramp_duration_s: [3.0e-6, 4.0e-6, 6.0e-6, 8.0e-6]}   # MPC-held stop: the best of these ramps
  n_particles: 500
  dt_s: 1.6666666666666667e-08  # 1/60 us, below dt_s auto at 2 Omega_c (17.0 ns; step_convergence verifies up to 50 ns)
  plant: full
  extend_s: 0.0
smoke:
  intervals: 6                     # the ramp's smoke settings (were a ctx.smoke branch of study_ramp)
  max_iter: 5
  duration_s: 10.0e-6
  rk4_step: 0.4
  n_particles: 24
  n_times: 21
  n_release: 4
  switching_grid_points: 4
  switching_starts: 1
  switching_max_iter: 10
  mpc: {ramp_duration_s: [3.0e-6, 8.0e-6], n_particles: 12}
