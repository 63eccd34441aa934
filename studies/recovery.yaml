# Recovery after a state expansion (issue 17, item 2): the quantum setup's feedback-cooled particle
# is expanded along lab x by the optimal switching stop (1.5 Omega_c -> 0 within 15 us), then the
# rotation is spun up at the slew limit (to a peak rate, then to 1.5 Omega_c) and the LQG feedback of
# the initial state is switched on once Omega has settled. The optimised recovery takes the peak with
# the highest predicted recapture; the naive one jumps straight back to 1.5 Omega_c. Both run on the
# nonlinear simulator (500 particles from the Gaussian Wigner function of the initial state).
name: recovery
kind: recovery
description: Recapture and re-cooling after a state expansion, optimised spin-up against the naive jump back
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
  sample_rate_hz: 10.0e6
  cooling_s: 300.0e-6
  n_particles: 500
  dt_s: 1.0e-9
  plant: full
smoke:
  duration_s: 10.0e-6
  cooling_s: 20.0e-6
  n_particles: 24
  peak_omega_ratios: [1.5, 2.0]
