# Omega/Omega_c against gas pressure, 1e-6 to 100 mbar (Table I otherwise): lab-frame Floquet
# multipliers of the ideal saddle, with the closed-form Omega_c(gamma) (focus, no scattering) and
# the rotating-frame boundary of the full linearisation at z_eq overlaid, and a Monte Carlo check
# with the nonlinear stochastic simulator on a coarse sub-grid. Omega_c is the closed form of the
# study's setup (10 mbar); the overlaid curves are Omega_c(p) / Omega_c(10 mbar).
name: map_omega_pressure
kind: stability_map
description: Floquet stability map, Omega/Omega_c against pressure 1e-6 - 100 mbar (Table I), with a Monte Carlo check
model: ../models/paper_table1.yaml
seed: 1
params:
  x: {param: gas.pressure, start: 1e-6 mbar, stop: 100 mbar, num: 41, scale: log}
  y: {param: omega_ratio, start: 0.5, stop: 1.5, num: 101}
  monte_carlo: {enabled: true, n_x: 4, n_y: 5, n_particles: 16, duration_s: 1.0e-3, dt_s: 20.0e-9}  # dt_s auto up to 1.5 Omega_c: 20.4 ns
smoke:
  x: {param: gas.pressure, start: 1e-6 mbar, stop: 100 mbar, num: 4, scale: log}
  y: {param: omega_ratio, start: 0.5, stop: 1.5, num: 11}
  monte_carlo: {enabled: false}
