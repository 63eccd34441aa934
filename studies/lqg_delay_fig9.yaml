# Steady occupations against the loop latency (0 ... 8 samples) at the design of the paper's
# Fig. 9 (1.5 Omega_c, input weight 100, ~50 MHz), the LQG designed for each latency (the plant
# augmented with the pending forces), predicted and simulated on the full nonlinear plant.
name: lqg_delay_fig9
kind: lqg_delay
description: Occupations vs loop latency, LQG designed for the delay, Fig. 9 design
model: ../models/paper_feedback.yaml
seed: 30
params:
  omega_ratio: 1.5
  input_weight: 100.0
  sample_rate_hz: 50.0e6
  delay_samples: [0, 1, 2, 3, 4, 5, 6, 7, 8]
  steps_per_sample: 1  # 20 ns steps at 50 MHz (dt_s auto at 1.5 Omega_c: 20 ns)
  duration_s: 0.3e-3
  warmup_s: 0.05e-3
  n_particles: 50
  plant: full
smoke:
  delay_samples: [0, 4, 8]
  duration_s: 0.06e-3
  warmup_s: 0.01e-3
  n_particles: 6
