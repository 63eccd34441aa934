# State expansion through a slow stop: with a slow AOM (ramp 1.5 Omega_c -> 0 in ~8 us) the particle
# spends microseconds in the unstable band. LTV MPC of the feedback forces (the horizon QPs of the
# ensemble condensed and solved at every sample, Clarabel where constraints are active; force limit)
# holds it until it is released at Omega = 0 for 6 us of free expansion; the same protocol without
# feedback for comparison. params.qp: cvxpy solves the parametrised cvxpy problem per particle.
name: expansion_mpc
kind: expansion_mpc
description: Slow stop held by LTV MPC, released for state expansion, verified on the simulator
model: ../models/paper_feedback.yaml
seed: 63
params:
  omega0_ratio: 1.5
  ramp_duration_s: 8.0e-6
  expansion_s: 6.0e-6
  slew_limit_rad_s2: 1.0e12
  force_limit_N: 2.0e-15        # per lab axis
  position_limit_m: 3.0e-10      # soft limit on |x|, |y| while the feedback is on
  sample_rate_hz: 4.0e6
  horizon: 12
  objective:
    direction_rad: 0.0
    linear_fraction: 0.1
  initial: {kind: lqg, input_weight: 100.0}
  n_particles: 500
  dt_s: 1.923076923076923e-08  # 1/13 of the 4 MHz sample period: the accuracy-chosen step (dt_s auto: 19.2 ns)
  plant: full
smoke:
  n_particles: 12
  ramp_duration_s: 3.0e-6
  expansion_s: 2.0e-6
