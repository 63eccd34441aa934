# Is the simulator's step small enough? The paper's Fig. 5 regimes (side lobe 0.1 Omega_c, escape
# 0.5 Omega_c, dynamically trapped 1.6 Omega_c; Table I, 10 mbar, full plant) at steps from 50 ns
# down to 1.25 ns: survival, mean escape time, <r^2> of the survivors and the x PSD peak against the
# finest step. The summary names the largest verified step per regime, the recommended one, and
# whether dt_s: auto stays within the verified steps.
name: step_convergence
kind: step_convergence
description: Simulator step against accuracy in the paper's regimes of motion
model: ../models/paper_table1.yaml
seed: 16
params:
  omega_ratios: [0.1, 0.5, 1.6]
  dts_s: [50.0e-9, 20.0e-9, 10.0e-9, 5.0e-9, 2.5e-9, 1.25e-9]
  duration_s: 1.0e-3
  n_particles: 400
  plant: full
  tolerance: 0.02
  save_every_s: 100.0e-9
smoke:
  dts_s: [50.0e-9, 20.0e-9, 10.0e-9]
  duration_s: 0.25e-3
  n_particles: 24
