# Calibrate the trap from a measured detector record (issue 29): the record (models/data/, 7 ms of x, y, z
# at 3.33 MHz) is the simulator's full plant of a hidden truth -- 465 mW and 12 mbar instead of the
# setup's 500 mW and 10 mbar, detector gains 2e5, 3e5, 1e5 V/m, white floors 1e-11, 2e-11, 5e-12
# V^2/Hz -- at Omega / 2 pi = 420.58 kHz. The run writes fit.json's content as the summary,
# calibrated.yaml and the fit figure; `saddlectl fit` does the same from the command line.
name: calibration
kind: calibration
description: Fit power, pressure, detector gains and floors to a detector record
model: ../models/paper_feedback.yaml
set: {gas.pressure: 10 mbar}   # the start values
seed: 29
params:
  data: [../models/data/calibration_record.npz]
  omega_hz: 420581.4810109157
  free: [laser.power, gas.pressure]
