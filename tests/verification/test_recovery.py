"""The capture scan of the recovery check (saddlectl.verification.recovery)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from saddlectl.model import load_model
from saddlectl.verification.recovery import CaptureScan, capture_scan

MODELS = Path(__file__).resolve().parents[2] / "models"


def test_capture_scan_excursions():
    """Particles at rest in the rotating frame: the excursion is at least the start radius; close to
    the centre they survive, far out (0.6 um, beyond the peaks) they are lost."""
    model = load_model(MODELS / "paper_feedback.yaml")
    w0 = 1.5 * model.omega_c_closed_form()
    scan = capture_scan(CaptureScan(model, w0, (5e-8, 6e-7), 4, 1e-6, 4e-6, 1e-9, "full", 1))
    assert scan["start_radius_m"].tolist() == [5e-8] * 4 + [6e-7] * 4
    assert np.all(scan["excursion_m"] >= scan["start_radius_m"] * (1 - 1e-9))
    assert scan["survived"][:4].all() and not scan["survived"][4:].any()
