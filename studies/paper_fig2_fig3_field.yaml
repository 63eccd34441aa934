# The paper's Figs. 2 and 3: saddle intensity at the focus for a few angles, cuts along x', y', z.
name: paper_fig2_fig3_field
kind: field
description: Transverse intensity at the focus for theta = 0, pi/8, pi/4, pi/2 and axial cuts
model: ../models/paper_table1.yaml
params:
  thetas_rad: [0.0, 0.39269908169872414, 0.7853981633974483, 1.5707963267948966]
  extent_waists: 2.5
  n_grid: 301
  n_cut: 801
smoke:
  n_grid: 41
  n_cut: 101
