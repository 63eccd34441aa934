# Lab-fixed ellipticity of the focal spot, beam.ellipticity = (w0x - w0y)/(w0x + w0y) (whole beam,
# constant area, as from a linear polarisation or astigmatism), against the rotation rate. The
# rotating saddle sweeps over a static anisotropy: no rotating-frame shortcut, the lab-frame system
# is periodic with period pi/Omega. At 1e-5 mbar (the paper's feedback pressure) damping is
# negligible, so any parametric-resonance tongue would reach down to small ellipticity. (No Monte
# Carlo check: the simulator's plant has no ellipticity option yet.)
name: map_ellipticity
kind: stability_map
description: Floquet stability map, Omega/Omega_c against the ellipticity of the focal spot (Table I at 1e-5 mbar)
model: ../models/paper_table1.yaml
set: {gas.pressure: 1e-5 mbar}
seed: 2
params:
  x: {param: beam.ellipticity, start: 0.0, stop: 0.5, num: 51}
  y: {param: omega_ratio, start: 0.5, stop: 3.0, num: 251}
smoke:
  x: {param: beam.ellipticity, start: 0.0, stop: 0.5, num: 6}
  y: {param: omega_ratio, start: 0.5, stop: 3.0, num: 11}
