"""``saddlectl export-gains RESULTS --format c --fixed-point Qm.n --out DIR``: firmware of an lqg study.

From what the results folder records (the setup, the study's parameters), the periodic sampled LQG
of the lab-frame plant is designed at the study's Omega and first input weight for the loop
latency ``params.delay_samples`` (or ``delay_samples``) (:func:`saddlectl.control.delay.delay_design`),
quantised to integer tables (:func:`saddlectl.control.fixed_point_controller.fixed_point_lqg`),
checked against the float design (:func:`~saddlectl.control.fixed_point_controller.check_fixed_point`)
and run on the simulator's plant for the test vectors; :func:`saddlectl.io.c_lqg_export.write_c_lqg`
writes the folder. The periodic design needs the half-turn pi/Omega to be a whole number of samples:
the study's sample rate is replaced by the nearest such rate, stated in the manifest and in a warning.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from saddlectl.config.schema import Setup
from saddlectl.control.delay import delay_design, max_delay_samples
from saddlectl.control.fixed_point_controller import (
    FixedPointCheck,
    FixedPointController,
    check_fixed_point,
    fixed_point_lqg,
)
from saddlectl.control.sampled import design_periodic_lqg
from saddlectl.errors import ConfigError, ConfigWarning
from saddlectl.io.c_lqg_export import C_LQG_FILES, double_step, write_c_lqg
from saddlectl.io.datasets import read_attribute, read_results_folder
from saddlectl.io.fixed_point import parse_q_format
from saddlectl.io.output_folder import refuse_overwrite, writable_folder
from saddlectl.linear.sampled import commensurate_period, commensurate_sample_rates
from saddlectl.model import TrapModel
from saddlectl.studies.registry import get_kind
from saddlectl.verification.designs import simulate_designs

__all__ = ["LqgFirmware", "export_lqg_c"]

#: samples of the recorded run in test_vectors.csv
N_VECTORS = 4096


@dataclass(frozen=True, eq=False)
class LqgFirmware:
    """Result of :func:`export_lqg_c`.

    Attributes
    ----------
    paths : tuple of Path
        Files written.
    check : FixedPointCheck
        Predicted occupations, integer against float.
    simulated_occupations : dict
        ``{"float": [...], "fixed": [...]}``: normal-mode occupations simulated on the plant with
        common random numbers.
    sample_rate_hz : float
        Sample rate of the design [Hz].
    warnings : tuple of str
        One-line warnings (the sample rate replaced, scaling).
    """

    paths: tuple
    check: FixedPointCheck
    simulated_occupations: dict
    sample_rate_hz: float
    warnings: tuple


def export_lqg_c(results_dir: str | Path, *, fixed_point: str, out: str | Path,
                 delay_samples: int | None = None, overwrite: bool = False,
                 rounding: str = "half-away", tolerance: float = 0.02,
                 n_vectors: int = N_VECTORS, check_particles: int = 8,
                 check_duration_s: float = 0.1e-3, adc_lsb_m=None, dac_lsb_N=None,
                 adc_bits: int = 16, dac_bits: int = 16,
                 calibration: dict | None = None) -> LqgFirmware:
    """Design, quantise, check and write the firmware controller of an ``lqg`` results folder.

    Parameters
    ----------
    results_dir : str or Path
        Results folder of an ``lqg`` study.
    fixed_point : str
        Coefficient format ``"Qm.n"``.
    out : str or Path
        Output folder (created).
    delay_samples : int, optional
        Loop latency [samples]; default the study's ``params.delay_samples``.
    overwrite : bool
        Replace the files of an earlier export in ``out``.
    rounding : {"half-away", "convergent"}
    tolerance : float
        Relative tolerance of the predicted occupations, integer against float [1].
    n_vectors : int
        Samples in ``test_vectors.csv``.
    check_particles : int
        Particles of the simulated float-against-integer comparison.
    check_duration_s : float
        Its simulated time [s].
    adc_lsb_m, dac_lsb_N : float or sequence of 3, optional
        Converter LSBs [m/count, N/count] from a calibration; default from the predicted motion
        (:func:`~saddlectl.control.fixed_point_controller.fixed_point_lqg`).
    adc_bits, dac_bits : int
        Converter word lengths [bits].
    calibration : dict, optional
        What the LSBs come from, the manifest's ``calibration`` entry
        (:func:`saddlectl.io.counts_export.firmware_units`).

    Returns
    -------
    LqgFirmware

    Raises
    ------
    ConfigError
        Bad Q format, no ``results.nc`` or one of another kind, an unusable ``out`` or one holding an
        earlier export (without ``overwrite``), a latency beyond the samples of a half-turn, or a
        word length too short (all before anything is written).
    """
    q = parse_q_format(fixed_point)
    results_dir = Path(results_dir)
    nc_path, ds = read_results_folder(results_dir, expected="an lqg study")
    kind = str(ds.attrs.get("kind", ""))
    if kind != "lqg":
        raise ConfigError(f"{nc_path}: kind {kind!r}; export-gains --format c expects an lqg study")
    folder = writable_folder(out, option="--out")
    if not overwrite:
        refuse_overwrite(folder, C_LQG_FILES, option="--out", flag="--overwrite")
    params = read_attribute(ds, "params_json", where=nc_path, model=get_kind("lqg").params_model)
    model = TrapModel(read_attribute(ds, "setup_yaml", where=nc_path, fmt="yaml", model=Setup))
    omega = float(ds.attrs["omega_rad_s"])
    notes = []
    fs = params.sample_rate_hz
    if commensurate_period(omega, fs) is None:
        fs = commensurate_sample_rates(omega, fs)[0]
        notes.append(f"sample rate {params.sample_rate_hz:.9g} Hz replaced by {fs:.9g} Hz (a whole "
                     "number of samples per half-turn, as the periodic design needs)")
    n_period = commensurate_period(omega, fs)
    delay = params.delay_samples if delay_samples is None else delay_samples
    if isinstance(delay, bool) or not isinstance(delay, int | np.integer) or not \
            0 <= delay <= max_delay_samples(n_period):
        raise ConfigError(f"--delay-samples: got {delay!r}, expected an integer in [0, {n_period}] "
                          f"(the samples of a half-turn pi/Omega at {fs:.9g} Hz)")
    r = params.input_weights[0] * np.eye(3) / (model.mass_kg * omega**2)
    design = delay_design(design_periodic_lqg(model, omega, fs, R=r), delay_samples=int(delay))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConfigWarning)
        tables = fixed_point_lqg(design, int_bits=q.int_bits, frac_bits=q.frac_bits,
                                 rounding=rounding, adc_lsb_m=adc_lsb_m, dac_lsb_N=dac_lsb_N,
                                 adc_bits=adc_bits, dac_bits=dac_bits)
    notes += [str(w.message) for w in caught]
    check = check_fixed_point(tables, model, tolerance=tolerance)
    vectors, occupations = _recorded_run(model, params, design, tables, n_vectors=n_vectors,
                                         particles=check_particles, duration_s=check_duration_s)
    g_s = np.concatenate([design.A_c, design.B_c], axis=2)
    g_v = np.concatenate([design.C_c, design.D_c], axis=2)
    forces = double_step(g_s, g_v, vectors[:, 1], vectors[:, 2:5] * tables.lsb_y_m)
    worst = float(np.max(np.abs(forces / tables.lsb_v_N - vectors[:, 5:8])))
    tolerance_counts = max(1.0, 2.0 * worst)
    manifest = _manifest(model, params, design, tables, check, occupations, fs, omega, nc_path, ds)
    if calibration is not None:
        gains = np.asarray(calibration["detector_gain_V_per_m"], float)
        manifest["calibration"] = {**calibration, "adc_lsb_V": (tables.lsb_y_m * gains).tolist(),
                                   "dac_lsb_V": None if not calibration.get("actuator_n_per_v") else
                                   (tables.lsb_v_N / calibration["actuator_n_per_v"]).tolist()}
        manifest["units"]["adc"] = ("detector voltage x, y, z (V_c = g_c r_c, r the lab position "
                                    "minus the equilibrium), counts of calibration.adc_lsb_V")
        manifest["units"]["dac"] = ("lab force x, y, z, counts of dac_lsb_N"
                                    + (" (calibration.dac_lsb_V actuator volts)"
                                       if calibration.get("actuator_n_per_v") else ""))
    elif adc_lsb_m is not None or dac_lsb_N is not None:
        manifest["calibration"] = "LSBs given by the caller"
    paths = write_c_lqg(folder, tables, a_s=g_s, a_v=g_v, vectors=vectors,
                        tolerance_counts=tolerance_counts, manifest=manifest)
    return LqgFirmware(tuple(paths), check, occupations, fs, tuple(notes))


def _recorded_run(model, params, design, tables, *, n_vectors, particles, duration_s):
    """Test vectors (one particle, from the zero controller state) and simulated occupations."""
    from saddlectl.simulator.core import simulate

    fs = design.plant.sample_rate_hz
    chunk = max(1, round(1.0 / (fs * params.dt_s)))
    dt = 1.0 / (fs * chunk)
    states = design.stationary_initial_states(np.random.default_rng(0), 1).states
    ctrl = FixedPointController(tables, 1, record_particle=0)
    simulate(model, omega=design.plant.omega_rad_s, duration_s=n_vectors / fs, dt_s=dt, n_particles=1,
             seed=1, plant=params.plant, controller=ctrl, sample_rate_hz=fs,
             delay_samples=design.delay_samples, initial=states, save_every=chunk)
    rows = ctrl.records[:n_vectors]
    vectors = np.array([[k, p, *a, *v] for k, p, a, v in rows], np.int64)
    n_steps = math.ceil(duration_s * fs) / fs
    runs = simulate_designs(model, {"float": design, "fixed": tables}, n_particles=particles,
                            duration_s=n_steps, dt_s=dt, seed=2, plant=params.plant,
                            warmup_s=0.2 * n_steps)
    return vectors, {name: run.simulated_mode_occupations.tolist() for name, run in runs.items()}


def _manifest(model, params, design, tables, check, occupations, fs, omega, nc_path, ds) -> dict:
    d = design.delay_samples
    plant = design.plant
    state_units = ["m"] * 3 + ["m/s"] * 3 + ["N"] * (3 * d)
    state_names = ["xhat_x", "xhat_y", "xhat_z", "xhat_vx", "xhat_vy", "xhat_vz"] + [
        f"v_k-{d - j}_{a}" for j in range(d) for a in "xyz"]
    hi = {name: (1 << (bits - 1)) - 1 for name, bits in
          (("adc", tables.adc_bits), ("state", tables.state_bits), ("dac", tables.dac_bits))}
    return {
        "what": "periodic sampled LQG of the lab-frame plant (lqg study), bit-true integer controller",
        "source": str(nc_path), "study": nc_path.parent.name,
        "saddlectl_version": str(ds.attrs.get("saddlectl_version", "")),
        "git_revision": str(ds.attrs.get("git_revision", "")),
        "sample_rate_hz": fs, "study_sample_rate_hz": params.sample_rate_hz,
        "latency_samples": d, "latency_s": d / fs,
        "latency_meaning": "the DAC word computed from the ADC word of sample k is applied from "
                           "sample k + latency_samples on (held until the next word)",
        "phases": design.n_gains, "phase_index": "k mod phases",
        "phase_reference": {"theta_rad": f"theta(t) = {plant.theta0_rad!r} + {omega!r} t",
                            "k0": "sample k = 0 is t = 0, where theta = theta0_rad; row 1 of "
                                  "test_vectors.csv", "theta0_rad": plant.theta0_rad,
                            "omega_rad_s": omega},
        "equilibrium_m": plant.equilibrium_m.tolist(),
        "words": {"adc_bits": tables.adc_bits, "state_bits": tables.state_bits,
                  "dac_bits": tables.dac_bits, "accumulator_bits": tables.accumulator_bits,
                  "coefficient_bits": tables.coefficient_bits,
                  "coefficient_format": f"Q{tables.int_bits}.{tables.frac_bits}",
                  "shift_state": tables.shift_s, "shift_dac": tables.shift_v},
        "rounding": {"half-away": "round half away from zero", "convergent": "round half to even"}[
            tables.rounding] + " at each accumulator shift; ADC: round to nearest",
        "saturation": {"adc_counts": [-hi["adc"], hi["adc"]], "state_counts": [-hi["state"], hi["state"]],
                       "dac_counts": [-hi["dac"], hi["dac"]],
                       "adc_m": (hi["adc"] * tables.lsb_y_m).tolist(),
                       "dac_N": (hi["dac"] * tables.lsb_v_N).tolist()},
        "units": {"adc_lsb_m": tables.lsb_y_m.tolist(), "dac_lsb_N": tables.lsb_v_N.tolist(),
                  "state": [{"name": n, "unit": u, "lsb": float(lsb)} for n, u, lsb in
                            zip(state_names, state_units, tables.lsb_s, strict=True)],
                  "adc": "lab position x, y, z minus the equilibrium, counts of adc_lsb_m",
                  "dac": "lab force x, y, z, counts of dac_lsb_N",
                  "test_vectors.csv": {"k": "sample", "phase": "k mod phases",
                                       "adc_x, adc_y, adc_z": "ADC counts in",
                                       "dac_x, dac_y, dac_z": "DAC counts out"},
                  "G_s": "[A_c B_c]: state words from [state words; ADC words]",
                  "G_v": "[C_c D_c]: DAC words from [state words; ADC words]"},
        "scaling": {"motion_bits": tables.motion_bits.tolist(),
                    "rule": "ADC and DAC LSB = predicted rms / 2^8; estimate LSB = its predicted rms "
                            "/ 2^14; buffered commands in DAC words"},
        "calibration": "none: LSBs from the predicted motion (no detector or electrode calibration "
                       "given)",
        "check": {"predicted_occupations_float": check.float_occupations.tolist(),
                  "predicted_occupations_fixed": check.fixed_occupations.tolist(),
                  "relative_difference": check.relative_difference, "tolerance": check.tolerance,
                  "simulated_occupations": occupations,
                  "simulated_note": "float and integer controllers on the same noise (common random "
                                    "numbers), a short run: their difference is the quantisation's; "
                                    "each against the prediction carries the run's statistical error"},
        "input_weight": params.input_weights[0], "plant": params.plant,
        "mass_kg": model.mass_kg,
    }
