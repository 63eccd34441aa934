"""Synthetic detector records for the calibration tests: the simulator's traces of a hidden truth.

Importable as ``calibration_records`` (``tests/`` is on ``sys.path``); the fixtures are in
``tests/calibration/conftest.py``.

The hidden truth differs from the shipped setup (``paper_feedback`` at 10 mbar, the fit's start):
7 % less power, 20 % more pressure, and per-channel gains and floors the fit is not told.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

import saddlectl
from saddlectl.io.detector_data import check_record
from saddlectl.model import load_model

SETUP = Path(__file__).resolve().parents[1] / "models" / "paper_feedback.yaml"
START = {"gas.pressure": "10 mbar"}
TRUTH = {"gas.pressure": 1200.0, "laser.power": 0.465}
GAINS_V_PER_M = np.array([2.0e5, 3.0e5, 1.0e5])
FLOORS_V2_PER_HZ = np.array([1.0e-11, 2.0e-11, 5.0e-12])
DT_S = 10e-9
SAVE_EVERY = 20  # records at 5 MHz
DISCARD = 200  # samples dropped at the start (the thermal start of the tweezer relaxes)


def start_model():
    return load_model(SETUP, START)


def omega_rad_s() -> float:
    """The drive of every record: 1.5 Omega_c of the start setup."""
    return 1.5 * start_model().omega_c_closed_form()


def simulate_records(*, n_records: int, duration_s: float, seed: int, plant: str = "linear",
                     truth=None, gains=GAINS_V_PER_M, floors=FLOORS_V2_PER_HZ, channels="xyz",
                     at_rest: bool = False):
    """``n_records`` independent records (one simulated particle each) of the hidden truth [V]
    (``at_rest``: started at the equilibrium, for a truth without the saddle's tweezer start;
    ``gains`` per channel (3,) or a cross-talk matrix (3, 3) [V/m], ``V = G r``)."""
    model = load_model(SETUP, TRUTH if truth is None else truth)
    start = {"initial": np.tile(model.equilibrium_state, (n_records, 1)),
             "escape_radius_m": 1e-6} if at_rest else {}
    ds = saddlectl.simulate(model, omega=omega_rad_s(), duration_s=duration_s, dt_s=DT_S,
                            n_particles=n_records, seed=seed, save_every=SAVE_EVERY, plant=plant,
                            measurement_noise=False, **start)
    assert bool(ds["survived"].all())
    pos = ds["position"].values[DISCARD:]
    rate = 1.0 / (DT_S * SAVE_EVERY)
    rng = np.random.default_rng(seed + 1)
    records = []
    matrix = np.diag(gains) if np.ndim(gains) == 1 else np.asarray(gains, float)
    for i in range(n_records):
        values = {"sample_rate_hz": rate}
        volts = (pos[:, i, :] - pos[:, i, :].mean(axis=0)) @ matrix.T
        for k, c in enumerate("xyz"):
            if c in channels:
                values[c] = volts[:, k] + rng.normal(0.0, np.sqrt(floors[k] * rate / 2), volts.shape[0])
        records.append(check_record(values, source=f"record {i}"))
    return records
