# How much laser noise the trap tolerates (issue 14, item 4): Table I at 10 mbar, 1.5 Omega_c.
# White and narrow-band tolerances of relative intensity noise (RIN), rotation phase noise and
# pointing noise that keep every normal mode's heating below the target, evaluated for a particle
# cooled to the ground state (reference_occupation: 0), and the mean-square stability limits;
# checked on the simulator (linear and full plant) with white noise of each source.
name: noise_tolerance
kind: noise_tolerance
description: Largest RIN, phase and pointing noise for a heating target and mean-square stability
model: ../models/paper_table1.yaml
seed: 14
params:
  omega_ratio: 1.5
  target_heating_quanta_per_s: 1.0e4
  reference_occupation: 0.0
  min_frequency_hz: 1.0e3
  max_frequency_hz: 1.0e7
  bands_per_decade: 100
  check: true
  check_fraction: 0.3
  check_plants: [linear, full]
  n_particles: 400
  settle_s: 1.0e-4
  sample_s: 4.0e-4
  n_samples: 40
  dt_s: 10.0e-9  # set by the injected technical noise, not the motion (dt_s auto: 20.4 ns): at 20 ns the drawn phase noise misses its spectrum by 84 % (simulate warns)
smoke:
  bands_per_decade: 20
  check_plants: [linear]
  n_particles: 40
  settle_s: 2.0e-5
  sample_s: 5.0e-5
  n_samples: 10
