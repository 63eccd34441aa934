# Force sensitivity of the feedback setup at 1e-9 mbar (issue 13, item 4): one-sided force-noise
# ASD along lab x, y, z, free and with the rotating-frame LTI LQG, by source (gas, recoil of the
# undetected light, measurement backaction, imprecision), checked by a weak force tone along x
# recovered by a lock-in on the simulated measurement (linear and full plants).
name: force_sensitivity
kind: force_sensitivity
description: Force-noise ASD per lab axis (thermal, recoil, backaction, imprecision), free and with LQG, tone-checked
model: ../models/paper_feedback.yaml
set: {gas.pressure: 1e-9 mbar}
seed: 13
params:
  omega_ratio: 1.5
  min_frequency_hz: 1.0e3
  max_frequency_hz: 2.0e6
  n_frequencies: 1500
  input_weight: 100.0
  check_axis: x
  check_cases: [free, feedback]
  check_plants: [linear, full]
  tone_snr: 100.0
  free_detuning_hz: 10.0e3
  n_particles: 32
  n_segments: 4
  segment_s: 1.0e-3
  discard_s: 0.1e-3
  sample_rate_hz: 50.0e6
  dt_s: 20.0e-9  # one step per 50 MHz sample: the accuracy-chosen step (dt_s auto: 20 ns)
smoke:
  n_frequencies: 200
  check_plants: [linear]
  free_detuning_hz: 50.0e3
  n_particles: 4
  n_segments: 2
  segment_s: 0.1e-3
  discard_s: 0.02e-3
