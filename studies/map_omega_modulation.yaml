# Modulated rotation Omega(t) = Omega0 (1 + eps cos(2 pi f t)) at Omega0 = 1.5 Omega_c, Table I at
# 1e-5 mbar: the saddle wobbles about the frame turning at Omega0 and parametric resonances with the
# rotating-frame modes (259 and 575 kHz transverse at 1.5 Omega_c) open instability tongues in the
# (f, eps) plane. Solved in the mean-rate frame (period 1/f), exact for any f; Monte Carlo check
# with the nonlinear simulator (Omega(t) schedule) on a coarse sub-grid.
name: map_omega_modulation
kind: stability_map
description: Floquet stability map, rotation-modulation frequency against depth at Omega0 = 1.5 Omega_c (Table I at 1e-5 mbar)
model: ../models/paper_table1.yaml
set: {gas.pressure: 1e-5 mbar}
seed: 3
params:
  x: {param: modulation.rotation_frequency, start: 50 kHz, stop: 1.5 MHz, num: 201, scale: log}
  y: {param: modulation.rotation_depth, start: 0.0, stop: 0.3, num: 31}
  omega_ratio: 1.5
  monte_carlo: {enabled: true, n_x: 11, n_y: 3, n_particles: 16, duration_s: 1.0e-3, dt_s: 1.6666666666666667e-08}  # dt_s auto up to 1.95 Omega_c: 17.3 ns
smoke:
  x: {param: modulation.rotation_frequency, start: 200 kHz, stop: 1.2 MHz, num: 6, scale: log}
  y: {param: modulation.rotation_depth, start: 0.0, stop: 0.3, num: 4}
  monte_carlo: {enabled: false}
