"""The lab-frame linear-Gaussian model: its noise, the drive it takes and the propagation of moments."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import linalg

from saddlectl import load_model
from saddlectl.drive import Drive
from saddlectl.errors import ConfigError
from saddlectl.linear.gaussian import (
    LinearGaussianModel,
    as_drive,
    fastest_rate_rad_s,
    free_jacobian,
    velocity_noise,
    white_force_psd,
)
from saddlectl.protocols.protocol import Protocol

MODELS = Path(__file__).resolve().parents[2] / "models"


@pytest.fixture(scope="module")
def model():
    return load_model(MODELS / "paper_feedback.yaml")


@pytest.fixture(scope="module")
def lgm(model):
    return LinearGaussianModel(model)


def test_white_force_psd_follows_the_setup_or_the_switch(model):
    assert model.setup.forces.photon_recoil
    assert white_force_psd(model) is model.force_psd_two_sided
    np.testing.assert_array_equal(white_force_psd(model, recoil=True),
                                  model.gas_force_psd_two_sided + model.recoil_force_psd_two_sided)
    np.testing.assert_array_equal(white_force_psd(model, recoil=False), model.gas_force_psd_two_sided)


def test_noise_intensities_are_the_setup_strengths_over_the_mass_squared(model, lgm):
    np.testing.assert_array_equal(lgm.noise[3:, 3:], np.diag(model.force_psd_two_sided) / model.mass_kg**2)
    np.testing.assert_array_equal(lgm.gas_noise, velocity_noise(model.gas_force_psd_two_sided, model.mass_kg))
    assert not np.any(lgm.noise[:3]) and not np.any(lgm.noise[:, :3])
    off = LinearGaussianModel(model, recoil=False)
    np.testing.assert_array_equal(off.noise, lgm.gas_noise)


def test_as_drive_takes_a_drive_or_a_protocols_drive_and_nothing_else():
    drive = Drive.constant(1e6)
    assert as_drive(drive) is drive
    protocol = Protocol(np.array([0.0, 1e-6]), np.array([1e6, 0.0]), omega_max_rad_s=2e6,
                        slew_limit_rad_s2=1e13)
    assert as_drive(protocol) is protocol.drive
    with pytest.raises(ConfigError, match=r"^drive: got a float, expected a saddlectl.drive.Drive"):
        as_drive(1e6)


def test_fastest_rate_of_each_form_of_drive():
    assert fastest_rate_rad_s(Drive.piecewise_linear([0.0, 1e-6, 2e-6], [1e6, 3e6, 0.0])) == 3e6
    assert fastest_rate_rad_s(Drive.constant(-2e6)) == 2e6
    assert fastest_rate_rad_s(Drive(2e6, 0.25, 1e4)) == pytest.approx(2.5e6, rel=1e-15)
    with pytest.raises(ConfigError, match=r"^drive: a callable drive"):
        fastest_rate_rad_s(Drive.from_callable(lambda t: 1e6 + 0 * t))


def test_propagation_of_a_protocol_is_that_of_its_drive(lgm, model):
    w0 = 1.5 * model.omega_c_closed_form()
    protocol = Protocol(np.array([0.0, 2e-6, 4e-6]), np.array([w0, w0, 0.5 * w0]),
                        omega_max_rad_s=2 * w0, slew_limit_rad_s2=1e13)
    p0 = np.diag([1e-16] * 3 + [1e-8] * 3)
    times = np.linspace(0.0, 4e-6, 5)
    by_protocol = lgm.propagate(protocol, times, p0)
    by_drive = lgm.propagate(protocol.drive, times, p0)
    np.testing.assert_array_equal(by_protocol.covariances, by_drive.covariances)
    np.testing.assert_array_equal(by_protocol.means, by_drive.means)


def test_light_off_from_the_start_is_the_free_flight_of_van_loan(lgm, model):
    """A drive released at t = 0: P(t) = e^{At} P0 e^{A't} + int_0^t e^{As} Q_gas e^{A's} ds with the
    free-particle A; the integral from the block exponential [[-A, Q], [0, A']] (Van Loan 1978)."""
    drive = Drive.piecewise_linear([0.0, 1e-6], [1e6, 1e6], power_off_s=0.0)
    t = 20e-6
    p0 = np.diag([1e-16] * 3 + [1e-8] * 3)
    covs = lgm.propagate(drive, [0.0, t], p0, rtol=1e-12).covariances
    a = free_jacobian(model.damping_rate_per_s)
    block = np.zeros((12, 12))
    block[:6, :6], block[:6, 6:], block[6:, 6:] = -a, lgm.gas_noise, a.T
    e = linalg.expm(block * t)
    phi = e[6:, 6:].T
    expected = phi @ p0 @ phi.T + phi @ e[:6, 6:]
    # relative to each variance: the positions grow by ~ (v t)^2 / x^2 = 4e5, no cancellation
    scale = np.sqrt(np.outer(np.diag(expected), np.diag(expected)))
    np.testing.assert_allclose(covs[-1] / scale, expected / scale, atol=1e-9)
