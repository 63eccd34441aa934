# Ground-state feasibility (issue 13, item 3): the lowest occupation of each normal mode of the
# rotating saddle that sampled LQG feedback reaches (best of the periodic lab-frame design and the
# time-invariant rotating-frame design at the same sample rate), over gas pressure 1e-9 - 1e-3 mbar
# x total detection efficiency 1e-3 - 1 (all three axes), at the setup's 500 mW and 1.5 Omega_c.
# With the n = 1 contours, the conditional-state floor (measurement backaction + gas), the pressure
# where gas heating equals photon-recoil heating, a Monte Carlo check on the nonlinear plant at
# three grid points, and the recoil heating of the modes next to Gaussian tweezers of the same
# power and of the same mode frequency.
name: ground_state_feasibility
kind: ground_state
description: Lowest occupation per mode by feedback over pressure x detection efficiency, with floors and a Monte Carlo check
model: ../models/paper_feedback.yaml
seed: 13
params:
  pressure_start: 1e-9 mbar
  pressure_stop: 1e-3 mbar
  n_pressure: 25                   # 4 per decade
  efficiency_start: 1.0e-3
  efficiency_stop: 1.0
  n_efficiency: 19                 # 6 per decade
  efficiency_axes: equal
  omega_ratio: 1.5
  samples_per_half_turn: 12        # fs = 12 Omega / pi = 10.1 MHz
  designs: [periodic, lti]
  state_weights: [occupation, energy]
  input_weights: [1.0e-3, 0.1, 10.0]
  monte_carlo:
    enabled: true
    points: [[1e-9 mbar, 1.0], [1e-6 mbar, 0.3], [1e-4 mbar, 0.03]]
    n_particles: 512
    duration_s: 400.0e-6
    warmup_s: 10.0e-6
    substeps: 5                    # 19.8 ns steps at 10.1 MHz (dt_s auto at 1.5 Omega_c: 20.4 ns)
    plant: full
smoke:
  n_pressure: 3
  n_efficiency: 3
  state_weights: [occupation]
  input_weights: [1.0e-3]
  monte_carlo: {enabled: false}
