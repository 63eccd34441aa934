# The real lens (issue 15): a vectorial Richards-Wolf focus of the Table I beam against the paraxial
# LG model, against the filling factor f0 = w_pupil / (f NA), behind the NA 0.6 aperture and
# unclipped, in x and circular polarisation: aperture transmission, orientation-averaged focal
# frequencies, Omega_c of the average shape, the exact Floquet threshold and the Floquet growth map
# for linear polarisation; with the gradient force only (the reference numbers of issue 15) and with
# the scattering force (issue 28: the axial equilibrium), and the feasibility window of the lens
# (the largest filling factor with a saddle, the smallest with an axial equilibrium) over NA. A Monte Carlo
# check on the nonlinear plant with the vectorial field (its polynomial force surrogate) at four
# cases, one of them between the average-shape and the Floquet threshold of x polarisation.
# Run it on two cores with --workers 2.
name: lens_vs_paraxial
kind: lens_vs_paraxial
description: Vectorial lens against the paraxial model (frequencies, Omega_c, Floquet threshold)
model: ../models/paper_table1.yaml
seed: 15
params:
  filling_factors: [0.4, 0.5, 0.6, 0.7, 0.75, 0.8, 1.0, 1.5, 2.0]
  apertures: [true, false]
  polarizations: [x, circular]
  window_numerical_apertures: [0.5, 0.6, 0.7, 0.8, 0.9]   # the window figure (with the setup's NA)
  floquet: true
  monte_carlo: {dt_s: 25.0e-9, save_every: 4}  # dt_s auto of the Monte Carlo cases: 30-92 ns
smoke:
  filling_factors: [0.6]
  window_numerical_apertures: [0.6]
  apertures: [true]
  map_omega_ratios: [0.9, 1.0, 1.1]
  monte_carlo:
    cases:
      - {aperture: false, filling_factor: 1.0, polarization: x, omega_ratio: 1.5}
      - {aperture: false, filling_factor: 1.0, polarization: x, omega_ratio: 1.075}
    n_particles: 24
    duration_s: 3.0e-5
    dt_s: 25.0e-9
    save_every: 4
