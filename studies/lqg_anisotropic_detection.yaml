# Anisotropic lab-frame detection (eta_y = 0.1 %, eta_x = 1 %): the rotating-frame control problem
# is periodic. The sampled periodic LQG (N = 12 gain pairs per half-turn at 10 MHz) against the
# best LTI design, both on the full nonlinear plant with common random numbers.
name: lqg_anisotropic_detection
kind: lqg_compare
description: Periodic sampled-data LQG beats the best LTI design when detection is anisotropic
model: ../models/paper_feedback.yaml
set:
  detection.efficiency.y: 0.001
seed: 7
params:
  sample_rate_hz: 10.0e6
  samples_per_half_turn: 12
  n_particles: 200
  duration_s: 300.0e-6
  dt_s: 20.0e-9  # 1/5 of the 10 MHz sample period: the accuracy-chosen step (dt_s auto: 20 ns)
  plant: full
smoke:
  n_particles: 8
  duration_s: 40.0e-6
