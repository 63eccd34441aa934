# The paper's Fig. 9: LQG feedback cooling in the rotating saddle at 1e-5 mbar (detection
# efficiencies 1 %, 1 %, 0.1 %), feedback switched on at t0, on the full nonlinear plant.
name: paper_fig9_lqg_cooling
kind: lqg
description: Rotating-frame LQG at 1.5 Omega_c, predicted (Lyapunov) against simulated covariance
model: ../models/paper_feedback.yaml
seed: 9
params:
  omega_ratio: 1.5
  input_weights: [100.0, 300.0, 1000.0]
  sample_rate_hz: 50.0e6
  dt_s: 20.0e-9  # one step per 50 MHz sample: the accuracy-chosen step (dt_s auto: 20 ns)
  duration_s: 0.5e-3
  feedback_on_s: 0.05e-3
  stationary_after_s: 0.35e-3
  n_particles: 200
  plant: full
  save_every: 5  # 100 ns
smoke:
  input_weights: [100.0]
  duration_s: 0.3e-3
  feedback_on_s: 0.02e-3
  stationary_after_s: 0.22e-3
  n_particles: 12
