"""Coherence length and purity propagated as states (saddlectl.protocols.coherence).

References: closed forms of the 1-D inverted oscillator (noise-free: the determinant is constant;
with momentum diffusion: d det / dt = q C_xx, integrated by quadrature of the analytic C_xx) and
:class:`GaussianState` on the propagated covariance while the expansion is small enough for the
direct determinant to be accurate.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.constants as sc
from scipy import integrate
from testkit import MODELS

from saddlectl.linear.gaussian import (
    LinearGaussianModel,
    free_jacobian,
    oscillator_jacobian,
    velocity_noise,
)
from saddlectl.model import load_model
from saddlectl.protocols.coherence import axis_occupations, propagate_coherence
from saddlectl.protocols.gaussian import initial_covariance
from saddlectl.protocols.protocol import Protocol
from saddlectl.quantum.gaussian_states import GaussianState

MASS = 2.6e-17
KAPPA = 2 * math.pi * 100e3
W_Y, W_Z = 2 * math.pi * 150e3, 2 * math.pi * 60e3


def _inverted():
    a = free_jacobian(0.0)
    a[3, 0], a[4, 1], a[5, 2] = KAPPA**2, -W_Y**2, -W_Z**2
    w0 = np.array([KAPPA, W_Y, W_Z])
    p0 = np.diag(np.r_[sc.hbar / (2 * MASS * w0), sc.hbar * w0 / (2 * MASS)])  # ground states
    return a, p0


def test_noise_free_expansion_keeps_the_state_pure():
    """Variance ratio 4e10 along x: the propagated determinant, purity and xi = 2 sqrt(2) s_x of a
    pure state hold to 1e-8 (the determinant taken from the covariance has no correct digit)."""
    a, p0 = _inverted()
    ts = np.linspace(0.0, 20e-6, 5)
    r = propagate_coherence(lambda t: a, ts, p0, mass_kg=MASS, noise=np.zeros((6, 6)),
                            fastest_rate_rad_s=W_Y)
    assert r.position_std_m()[-1, 0] / r.position_std_m()[0, 0] > 1e5
    np.testing.assert_allclose(r.marginal_determinants / r.marginal_determinants[0], 1.0, rtol=1e-8)
    np.testing.assert_allclose(r.purity(), 1.0, rtol=1e-8)
    np.testing.assert_allclose(r.coherence_length_m()[:, 0] / (2 * math.sqrt(2) * r.position_std_m()[:, 0]),
                               1.0, rtol=1e-8)


def test_momentum_diffusion_against_the_closed_form():
    """d det/dt = q C_xx for the undamped inverted oscillator, C_xx in closed form."""
    a, p0 = _inverted()
    force_psd = 1e-40
    q = force_psd / MASS**2
    ts = np.linspace(0.0, 20e-6, 5)
    r = propagate_coherence(lambda t: a, ts, p0, mass_kg=MASS, noise=velocity_noise(force_psd, MASS),
                            fastest_rate_rad_s=W_Y)

    def cxx(t):
        return (p0[0, 0] * math.cosh(KAPPA * t) ** 2 + p0[3, 3] * math.sinh(KAPPA * t) ** 2 / KAPPA**2
                + q * (math.sinh(2 * KAPPA * t) / (4 * KAPPA**3) - t / (2 * KAPPA**2)))

    det0 = p0[0, 0] * p0[3, 3]
    for i, t in enumerate(ts):
        expected = det0 + q * integrate.quad(cxx, 0.0, t, epsabs=0, epsrel=1e-12, limit=200)[0]
        assert r.marginal_determinants[i, 0] == pytest.approx(expected, rel=1e-8)
    assert r.position_std_m()[-1, 0] == pytest.approx(math.sqrt(cxx(ts[-1])), rel=1e-8)
    # kappa T = 12.6: xi has saturated at 2 hbar sqrt(kappa / S_F), independent of the start
    assert r.coherence_length_m()[-1, 0] == pytest.approx(2 * sc.hbar * math.sqrt(KAPPA / force_psd),
                                                          rel=1e-4)


def test_breaks_carry_the_state_over():
    """Restarting the integration at a break changes nothing when A and Q are continuous."""
    a, p0 = _inverted()
    ts = np.linspace(0.0, 20e-6, 6)
    kw = dict(mass_kg=MASS, noise=velocity_noise(1e-40, MASS), fastest_rate_rad_s=W_Y)
    whole = propagate_coherence(lambda t: a, ts, p0, **kw)
    split = propagate_coherence(lambda t: a, ts, p0, breaks_s=[7e-6, 12e-6], **kw)
    np.testing.assert_allclose(split.marginal_determinants, whole.marginal_determinants, rtol=1e-8)
    np.testing.assert_allclose(split.coherence_length_m(), whole.coherence_length_m(), rtol=1e-8)
    np.testing.assert_allclose(split.log_determinant, whole.log_determinant, rtol=1e-8)


def test_free_expansion_grows_linearly():
    """Free particle from a pure uncorrelated state: xi(t) = xi0 sqrt(1 + (s_v t / s_x)^2)."""
    _, p0 = _inverted()
    ts = np.linspace(0.0, 50e-6, 6)
    r = propagate_coherence(lambda t: free_jacobian(0.0), ts, p0, mass_kg=MASS,
                            noise=np.zeros((6, 6)), fastest_rate_rad_s=1e5)
    s_x, s_v = math.sqrt(p0[0, 0]), math.sqrt(p0[3, 3])
    np.testing.assert_allclose(r.coherence_length_m()[:, 0],
                               2 * math.sqrt(2) * s_x * np.sqrt(1 + (s_v * ts / s_x) ** 2), rtol=1e-8)


def test_coupled_saddle_agrees_with_the_direct_gaussian_state():
    """The rotating saddle couples x and y: over 2 us of a stop (expansion still small) the
    propagated xi and purity equal GaussianState's on the propagated covariance."""
    model = load_model(MODELS / "paper_feedback.yaml")
    lgm = LinearGaussianModel(model)
    w0 = 1.5 * model.omega_c_closed_form()
    pr = Protocol(np.array([0.0, 1e-6, 3e-6]), np.array([w0, w0, 0.0]), omega_max_rad_s=2 * w0,
                  slew_limit_rad_s2=1e13)
    p0 = initial_covariance(lgm, w0, kind="ground")
    ts = np.linspace(0.0, 3e-6, 4)
    r = propagate_coherence(lambda t: lgm.A(pr.theta(t)), ts, p0, mass_kg=lgm.mass_kg,
                            noise=lgm.noise, fastest_rate_rad_s=2 * w0 + lgm.series.rate_scale_rad_s)
    for i, t in enumerate(ts):
        state = GaussianState.from_lab(r.covariances[i], theta_rad=float(pr.theta(t)), omega_rad_s=w0,
                                       mass_kg=lgm.mass_kg)
        assert r.purity()[i] == pytest.approx(state.purity(), rel=1e-6)
        for k, axis in enumerate("xyz"):
            assert r.coherence_length_m()[i, k] == pytest.approx(state.coherence_length_m(axis), rel=1e-6)
    assert r.purity()[0] == pytest.approx(1.0, rel=1e-9)  # the ground state of the normal modes
    # ... whose lab axes x, y are entangled (the modes mix them): mixed reduced states, z pure
    n_axes = axis_occupations(p0, mass_kg=lgm.mass_kg)
    assert n_axes[0] == pytest.approx(n_axes[1], rel=1e-9) and n_axes[0] > 1e-3
    assert abs(n_axes[2]) < 1e-9
    assert np.all(np.abs(axis_occupations(_inverted()[1], mass_kg=MASS)) < 1e-9)


def test_tweezer_ground_state_is_stationary():
    """The oscillator Jacobian keeps its own ground state (xi, purity constant; no noise)."""
    w0 = np.array([KAPPA, W_Y, W_Z])
    _, p0 = _inverted()
    ts = np.linspace(0.0, 10e-6, 4)
    r = propagate_coherence(lambda t: oscillator_jacobian(w0, 0.0), ts, p0, mass_kg=MASS,
                            noise=np.zeros((6, 6)), fastest_rate_rad_s=W_Y)
    np.testing.assert_allclose(r.coherence_length_m() / r.coherence_length_m()[0], 1.0, rtol=1e-8)
    np.testing.assert_allclose(r.purity(), 1.0, rtol=1e-8)
