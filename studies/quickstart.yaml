# Quick start: critical rotation and eigenvalue real parts for the paper's Table I setup.
name: quickstart
kind: stability
description: Omega_c of the paper's Table I and the rotating-frame eigenvalues against Omega/Omega_c
model: ../models/paper_table1.yaml
seed: 0
params:
  omega_ratio_min: 0.0
  omega_ratio_max: 3.0
  n_omega: 301
smoke:
  n_omega: 31
