"""The exact coherence function: quadratic limit, saturated free flight, Monte Carlo unravelling."""

import math

import numpy as np
import pytest
import scipy.constants as sc
from scipy import linalg

from saddlectl.linear.gaussian import free_jacobian, oscillator_jacobian, velocity_noise
from saddlectl.physics.decoherence import gas_decoherence_function, quadratic_decoherence_function
from saddlectl.protocols.coherence import propagate_coherence
from saddlectl.protocols.coherence_function import adjoint_transport, coherence_function

MASS = 2.6e-17  # kg
OMEGA = 2 * math.pi * 1e5  # rad/s


def _ground_state(omega):
    """Ground-state covariance of three oscillators of frequency omega (x, y, z)."""
    return np.diag(np.r_[np.full(3, sc.hbar / (2 * MASS * omega)), np.full(3, sc.hbar * omega / (2 * MASS))])


def _inverted(t):
    """Inverted along x for 5 us (expansion), then free flight."""
    a = oscillator_jacobian([0.0, OMEGA, OMEGA], 0.0)
    if t < 5e-6:
        a[3, 0] = OMEGA**2
    return a


@pytest.mark.parametrize("jacobian,breaks", [(lambda t: free_jacobian(10.0), ()), (_inverted, (5e-6,))])
def test_quadratic_limit_is_the_gaussian_propagation(jacobian, breaks):
    """D from a quadratic Gamma = Lambda Delta^2 gives the Gaussian propagation with its noise."""
    duration, p0 = 15e-6, _ground_state(OMEGA)
    lam = np.array([5e25, 2e25, 3e25])  # 1/(m^2 s): decoheres xi by tens of per cent
    times = [0.0, duration]
    noisy = propagate_coherence(jacobian, times, p0, mass_kg=MASS, fastest_rate_rad_s=OMEGA,
                                noise=velocity_noise(2 * sc.hbar**2 * lam, MASS), breaks_s=breaks)
    clean = propagate_coherence(jacobian, times, p0, mass_kg=MASS, fastest_rate_rad_s=OMEGA,
                                noise=np.zeros((6, 6)), breaks_s=breaks)
    transport = adjoint_transport(jacobian, duration, fastest_rate_rad_s=OMEGA, breaks_s=breaks)
    exact = coherence_function(clean, transport, lambda d: quadratic_decoherence_function(
        d, localization_per_m2_s=lam), axis=0)
    xi_noisy = noisy.coherence_length_m()[-1, 0]
    assert xi_noisy < 0.9 * clean.coherence_length_m()[-1, 0]  # the noise matters here
    assert exact.coherence_length_m == pytest.approx(xi_noisy, rel=1e-6)
    np.testing.assert_allclose(exact.coherence, np.exp(-(exact.separations_m / xi_noisy) ** 2),
                               atol=1e-8)
    assert exact.purity == pytest.approx(noisy.purity()[-1], abs=4 * exact.purity_sigma + 1e-12)
    assert exact.purity < 0.9 * clean.purity()[-1]


def test_saturated_free_flight_is_the_no_collision_fraction():
    """Free flight, Gamma saturated at every separation that matters: the X-integrated coherence
    chi(0, u) is the noise-free one times exp(-gamma T), the centre coherence tends to the
    noise-free one (the kicked part has no coherence there, and no weight at the centre)."""
    duration, p0 = 15e-6, _ground_state(OMEGA)
    gamma = 2e5  # 1/s: gamma T = 3
    lam = gamma / (4 * (1e-14) ** 2)  # saturation length a = 10 fm

    def gas(d):
        return gas_decoherence_function(d, collision_rate_per_s=gamma, localization_per_m2_s=lam)

    jac = lambda t: free_jacobian(0.0)  # noqa: E731
    clean = propagate_coherence(jac, [0.0, duration], p0, mass_kg=MASS, fastest_rate_rad_s=OMEGA,
                                noise=np.zeros((6, 6)))
    transport = adjoint_transport(jac, duration, fastest_rate_rad_s=OMEGA)
    for delta in (1e-12, 5e-11):
        w = np.zeros(6)
        w[3] = MASS * delta / sc.hbar
        factor = math.exp(-transport.decoherence_exponent(w, gas, mass_kg=MASS))
        # closed form: separations do not change in free flight without damping
        assert factor == pytest.approx(math.exp(-duration * float(gas(np.array([delta, 0, 0])))),
                                       rel=1e-10)
        assert factor == pytest.approx(math.exp(-gamma * duration), rel=1e-10)
    exact = coherence_function(clean, transport, gas, axis=0)
    xi0 = clean.coherence_length_m()[-1, 0]
    assert exact.coherence_length_m == pytest.approx(xi0, rel=1e-3)
    assert exact.purity == pytest.approx(clean.purity()[-1] * math.exp(-2 * gamma * duration),
                                         rel=0.05)


def test_monte_carlo_unravelling_agrees_within_sigma():
    """Random Gaussian kicks at rate gamma: E[exp(i w . dz)] over histories is D(w) (4 sigma)."""
    rng = np.random.default_rng(5)
    duration, gamma = 10e-6, 3e5  # 3 kicks per history on average
    a = oscillator_jacobian([OMEGA, 0.0, 2 * OMEGA], 50.0)
    a[3, 1] = 0.3 * OMEGA**2  # couple y to x
    sigma_q = 3e-24  # kg m/s per axis
    lam = gamma * sigma_q**2 / (2 * sc.hbar**2)
    transport = adjoint_transport(lambda t: a, duration, fastest_rate_rad_s=2 * OMEGA)
    n_hist = 20000
    ws = np.array([[1e8, 0, 0, MASS * 2e-11 / sc.hbar, 0, 0],
                   [0, 0, 0, MASS * 5e-11 / sc.hbar, MASS * 3e-11 / sc.hbar, 0],
                   [3e7, 0, 2e7, 0, 0, MASS * 1e-10 / sc.hbar]])
    phases = np.zeros((n_hist, len(ws)))
    for i in range(n_hist):
        n = rng.poisson(gamma * duration)
        for s in rng.uniform(0, duration, n):
            dz = linalg.expm(a * (duration - s)) @ np.r_[np.zeros(3), rng.normal(0, sigma_q, 3) / MASS]
            phases[i] += ws @ dz
    mc = np.cos(phases)
    exact = np.exp(-transport.decoherence_exponent(ws, lambda d: gas_decoherence_function(
        d, collision_rate_per_s=gamma, localization_per_m2_s=lam), mass_kg=MASS))
    sigma = mc.std(axis=0) / math.sqrt(n_hist)
    assert np.all(np.abs(mc.mean(axis=0) - exact) < 4 * sigma)
    assert np.all(exact < 0.9)  # the kicks matter at these w
