"""The force-tone controller and its lock-in (saddlectl.control.tone_injection)."""

import numpy as np
import pytest

from saddlectl.control.tone_injection import ToneInjection, hann_window


def test_hann_window_noise_bandwidth():
    w = hann_window(4096)
    assert w.shape == (4096,) and np.all(w > 0)
    # ENBW = N sum w^2 / (sum w)^2 = 3/2 for the Hann window (exact for the periodic-centred one)
    assert 4096 * np.sum(w**2) / np.sum(w) ** 2 == pytest.approx(1.5, rel=1e-12)


def test_lockin_of_a_measured_cosine_and_the_force_it_applies():
    """y = A cos(2 pi f0 t + phi) with a whole number of cycles per segment gives Z = A e^{i phi}
    (the image at -f0 is suppressed by the window to ~1e-7 for 50 cycles); the applied force is
    F0/sinc at mid-sample: its zero-order hold has the amplitude F0 at f0."""
    h, n_seg, f0, amp, phi = 1e-7, 2000, 50 / (2000 * 1e-7), 3e-9, 0.4
    ctrl = ToneInjection([1e-18, 0.0, 0.0], f0, h, 2, axis=1, reference_m=1e-6, start_s=0.0,
                         n_segment_samples=n_seg, n_segments=2)
    forces = []
    for k in range(2 * n_seg):
        t = k * h
        y = np.zeros((2, 3))
        y[:, 1] = 1e-6 + amp * np.cos(2 * np.pi * f0 * t + phi)
        forces.append(ctrl.step(t, y)[0, 0])
    np.testing.assert_allclose(ctrl.lockin_m, amp * np.exp(1j * phi), rtol=1e-6)
    sinc = np.sinc(2 * np.pi * f0 * h / (2 * np.pi))
    assert forces[0] == pytest.approx(1e-18 / sinc * np.cos(np.pi * f0 * h), rel=1e-12)
    ctrl.reset()
    assert ctrl.count == 0 and np.all(ctrl.lockin_m == 0)
