# The paper's Table I (Tandeitnik et al., "All-optical saddle trap"): SiO2 sphere in a rotating
# saddle beam LG00 + 3/4 LG0,+2 + 3/4 LG0,-2 at 10 mbar.
name: paper_table1
description: Table I of the paper - SiO2, 150 nm radius, 1550 nm, 500 mW, NA 0.6, 10 mbar, 293 K
particle:
  material: SiO2
  radius: 150 nm
  refractive_index: 1.4204      # fused silica at 1550 nm
  mass: 26 fg                   # the paper's value (give exactly one of mass or density)
laser:
  wavelength: 1550 nm
  power: 500 mW
  numerical_aperture: 0.6       # waist w0 = wavelength / (pi NA) unless `waist` is given
  polarization: x
beam:
  modes:                        # normalised so that the intensity integrates to laser.power
    - {p: 0, l: 0, amplitude: 1.0}
    - {p: 0, l: 2, amplitude: 0.75}
    - {p: 0, l: -2, amplitude: 0.75}
gas:
  species: air
  pressure: 10 mbar
  temperature: 293 K
forces:
  scattering: true
  photon_recoil: false
