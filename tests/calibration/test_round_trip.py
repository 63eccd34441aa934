"""Issue 29 item 5: calibrate, design a periodic LQG on calibrated.yaml, export it in counts, run the
exported loop on the hidden-truth plant and compare with the prediction."""

from __future__ import annotations

import json
import math

import numpy as np
from calibration_records import SETUP, TRUTH, omega_rad_s

from saddlectl import simulate
from saddlectl.control.design import as_gain_design
from saddlectl.control.sampled import design_periodic_lqg
from saddlectl.frames import inverse_frame_transform
from saddlectl.io.calibration_files import CALIBRATED_SETUP, calibration_files
from saddlectl.io.counts_export import hardware_gains_document, hardware_scaling
from saddlectl.model import load_model
from saddlectl.quantum.normal_modes import normal_modes

ADC = {"adc_bits": 16, "adc_range_v": 2.0}
DAC = {"dac_bits": 16, "dac_range_v": 10.0, "actuator_n_per_v": 1e-12}


class CountsFirmware:
    """The exported loop as firmware runs it: ADC counts in, DAC counts out, the state in SI.

    The true detector gains and converters turn the plant's positions into counts (rounded) and
    the DAC counts into force; the gains are the exported ``gains_hardware.json`` arrays (current
    estimator form: x_k|k = x_k + L_k (y_k - C x_k), u_k = -K_k x_k|k, x_k+1 = A_k x_k|k + B_k u_k).
    """

    def __init__(self, doc, *, true_counts_per_m, true_counts_per_N, equilibrium_m, estimates):
        a = doc["arrays"]
        self.K, self.L = np.asarray(a["K"]), np.asarray(a["L"])
        self.A, self.B, self.C = np.asarray(a["A_d"]), np.asarray(a["B_d"]), np.asarray(a["C_d"])
        self.fs = doc["sample_rate_hz"]
        self.s_y, self.s_u = np.asarray(true_counts_per_m), float(true_counts_per_N)
        self.eq, self.x0 = np.asarray(equilibrium_m), np.asarray(estimates, float)
        self.reset()

    def reset(self):
        self.x = self.x0.copy()

    def step(self, t, y):
        i = round(t * self.fs) % self.K.shape[0]
        y_counts = np.round(np.nan_to_num(np.asarray(y) - self.eq) * self.s_y)
        x_f = self.x + (y_counts - self.x @ self.C.T) @ self.L[i].T
        u_counts = np.round(-x_f @ self.K[i].T)
        self.x = x_f @ self.A[i].T + u_counts @ self.B[i].T
        return u_counts / self.s_u


def test_calibrate_design_export_in_counts_and_run_on_the_truth(linear_fit, tmp_path):
    omega = omega_rad_s()
    fit = linear_fit(0)
    assert fit.converged
    files = calibration_files(fit)
    (tmp_path / CALIBRATED_SETUP).write_text(files[CALIBRATED_SETUP])
    calibrated = load_model(tmp_path / CALIBRATED_SETUP)
    truth = load_model(SETUP, TRUTH)

    fs = 8 * omega / math.pi  # 8 samples per half-turn
    design = design_periodic_lqg(calibrated, omega, fs, delay_samples=0)
    scaling = hardware_scaling(fit.to_json(), **ADC, **DAC)
    doc = json.loads(hardware_gains_document(as_gain_design(design), scaling,
                                             calibration_path="fit.json"))
    true_gain = np.array([2.0e5, 3.0e5, 1.0e5])  # the hidden detector gains [V/m]
    adc = 2**ADC["adc_bits"] / ADC["adc_range_v"]
    dac_per_n = 2**DAC["dac_bits"] / DAC["dac_range_v"] / DAC["actuator_n_per_v"]

    n, chunk = 32, 15
    states, estimates = design.stationary_initial_states(np.random.default_rng(29), n)
    firmware = CountsFirmware(doc, true_counts_per_m=true_gain * adc, true_counts_per_N=dac_per_n,
                              equilibrium_m=design.plant.equilibrium_m, estimates=estimates)
    ds = simulate(truth, omega=omega, duration_s=600 / fs, dt_s=1 / (chunk * fs), n_particles=n,
                  seed=2905, plant="linear", controller=firmware, sample_rate_hz=fs,
                  initial=states, save_every=chunk)
    assert bool(ds["survived"].all())
    x = np.concatenate([ds["position"].values - design.plant.equilibrium_m, ds["velocity"].values],
                       axis=-1)[:-1]
    ks = np.arange(x.shape[0])
    rot = np.einsum("tij,tpj->tpi", inverse_frame_transform(omega * ks / fs, omega), x)
    modes = normal_modes(truth, omega)
    # per particle: occupations of its time-averaged covariance; their spread gives the sigma
    per_particle = np.array([modes.occupations(rot[:, p].T @ rot[:, p] / len(ks)) for p in range(n)])
    simulated = per_particle.mean(axis=0)
    sigma = per_particle.std(axis=0, ddof=1) / math.sqrt(n)
    lab_cov = design.state_covariance
    t_inv = inverse_frame_transform(omega * np.arange(lab_cov.shape[0]) / fs, omega)
    predicted = normal_modes(calibrated, omega).occupations(
        (t_inv @ lab_cov @ np.swapaxes(t_inv, 1, 2)).mean(axis=0))
    print("occupations predicted (calibrated.yaml):", predicted)
    print("occupations simulated (truth, counts loop):", simulated, "+-", sigma)
    # within 4 sigma of the ensemble plus the calibration's own uncertainty: a gain error dg / g
    # mis-scales the measurement, which moves the occupations by about as much
    cal = max(e.stderr / e.value for e in fit.detector_gain_V_per_m.values())
    assert np.all(np.abs(simulated - predicted) < 4 * sigma + 2 * cal * predicted), \
        (simulated, sigma, predicted)
