"""The exact coherence function of linear dynamics with translation-invariant decoherence.

For a linear drift ``dz/dt = A(t) z`` of z = (r, v) (lab frame, velocities) and decoherence
terms ``d rho(r, r')/dt = -Gamma(r - r') rho(r, r')`` (random momentum kicks of any distribution,
:mod:`saddlectl.physics.decoherence`), the characteristic function of the Wigner function,
``chi(w) = <exp(i w . z)>``, obeys a first-order equation solved exactly by transporting w
backwards: with ``w(s) = Phi(T, s)' w`` (Phi the transition matrix of A),

    chi_T(w) = chi_0(w(0)) exp(-int_0^T Gamma(hbar w_v(s) / m) ds),

w_v the velocity-conjugate part of w(s): a separation Delta at T is the separation
``hbar w_v(s) / m`` at the earlier time s (smaller where the state has expanded since). Gaussian
noise (the quadratic part of Gamma, or any white force noise) keeps chi Gaussian and is
propagated as before (:func:`~saddlectl.protocols.coherence.propagate_coherence`); the rest,
Gamma(Delta) that saturates (gas collisions), is the factor D(w) = exp(-int Gamma ds).

From chi at T, along the lab axis a (``w = k e_a + u e_{v_a}``, the other axes traced out):

* ``rho(X + Delta/2, X - Delta/2) = (1/2 pi) int dk chi(k, u) exp(-i k X)`` with u = m Delta / hbar;
  the coherence function here is its modulus at the centre X = 0 over rho(0, 0); for a Gaussian
  it is ``exp(-Delta^2 / xi^2)`` at every X, xi the coherence length of
  :class:`~saddlectl.protocols.coherence.CoherencePropagation`. The k integral is a Gauss-Hermite
  sum about the Gaussian's centre ``k = -c u / s^2`` (c = <x v>, s^2 = <x^2>), and
  ``exp(-Delta^2 / xi_G^2)`` uses the propagated determinant, so nothing cancels;
* the three-axis purity ``Tr rho^2 = (2 pi)^-3 int |chi|^2 dw`` (per hbar) is the Gaussian purity
  times ``E[D(w)^2]`` over w drawn from the normalised ``|chi_G(w)|^2``, a randomised Sobol sum
  whose standard error is reported.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.constants as sc
from scipy import integrate, optimize, special, stats

from saddlectl.errors import ConfigError, SolverError
from saddlectl.linear.gaussian import free_jacobian
from saddlectl.physics import decoherence as decoherence_functions
from saddlectl.physics import noise
from saddlectl.protocols.coherence import CoherencePropagation, propagate_coherence

#: Gauss-Legendre nodes per sub-interval of the decoherence time integral
_NODES_PER_STEP = 6


@dataclass(frozen=True)
class AdjointTransport:
    """The velocity-conjugate rows of Phi(T, s)' at quadrature nodes s in [0, T].

    Attributes
    ----------
    nodes_s, weights_s : ndarray (n,)
        Gauss-Legendre nodes and weights [s] of int_0^T ds (composite, split at the breaks).
    velocity_rows : ndarray (n, 3, 6)
        ``(Phi(T, s)')[3:6, :]``: w_v(s) = velocity_rows(s) w [s/m per 1/m, 1 per s/m].
    """

    nodes_s: np.ndarray
    weights_s: np.ndarray
    velocity_rows: np.ndarray

    def separations_m(self, w, *, mass_kg: float) -> np.ndarray:
        """(..., n, 3) separations hbar w_v(s) / m [m] of the dual vectors w (..., 6) at T."""
        w = np.asarray(w, float)
        return (sc.hbar / mass_kg) * np.einsum("nij,...j->...ni", self.velocity_rows, w)

    def decoherence_exponent(self, w, decoherence: Callable[[np.ndarray], np.ndarray], *,
                             mass_kg: float) -> np.ndarray:
        """(...) int_0^T Gamma(hbar w_v(s) / m) ds [1] of the dual vectors w (..., 6) at T."""
        return decoherence(self.separations_m(w, mass_kg=mass_kg)) @ self.weights_s


def adjoint_transport(jacobian: Callable[[float], np.ndarray], duration_s: float, *,
                      fastest_rate_rad_s: float, breaks_s=(), rtol: float = 1e-10
                      ) -> AdjointTransport:
    """Transport dual vectors back from T: dPsi/ds = -A(s)' Psi, Psi(T) = I, Psi(s) = Phi(T, s)'.

    Parameters
    ----------
    jacobian : callable t [s] -> ndarray (6, 6)
        A(t) of d(r, v)/dt [1/s, 1/s^2].
    duration_s : float
        T [s].
    fastest_rate_rad_s : float
        Fastest rate of A(t) [rad/s]: the quadrature has 6 nodes per 2 / rate at least.
    breaks_s : sequence of floats
        Times [s] where A(t) jumps.
    rtol : float
        Relative tolerance of the integrator.

    Returns
    -------
    AdjointTransport
    """
    if not duration_s > 0 or not fastest_rate_rad_s > 0:
        raise ConfigError(f"duration_s, fastest_rate_rad_s: got {duration_s!r}, "
                          f"{fastest_rate_rad_s!r}, expected positive numbers")
    tau = 1.0 / fastest_rate_rad_s  # velocities in units of length / tau: entries of order 1
    scale = np.r_[np.ones(3), np.full(3, tau)]
    edges = [0.0, *sorted(b for b in breaks_s if 0.0 < b < duration_s), float(duration_s)]
    x_gl, w_gl = np.polynomial.legendre.leggauss(_NODES_PER_STEP)
    nodes, weights = [], []
    for a, b in itertools.pairwise(edges):
        n_sub = max(1, math.ceil((b - a) * fastest_rate_rad_s / 2.0))
        left = a + (b - a) * np.arange(n_sub) / n_sub
        h = (b - a) / n_sub
        nodes.append((left[:, None] + 0.5 * h * (x_gl + 1.0)).ravel())
        weights.append(np.tile(0.5 * h * w_gl, n_sub))

    def rhs(s, y):
        a_scaled = scale[:, None] * jacobian(s) / scale[None, :]
        return (-a_scaled.T @ y.reshape(6, 6)).ravel()

    psi, rows = np.eye(6).ravel(), []
    for (a, b), s_nodes in zip(reversed(list(itertools.pairwise(edges))), reversed(nodes),
                               strict=True):
        sol = integrate.solve_ivp(rhs, (b, a), psi, method="DOP853", t_eval=np.r_[s_nodes[::-1], a],
                                  rtol=rtol, atol=rtol * 1e-3, max_step=tau)
        if not sol.success:
            raise SolverError(f"adjoint transport failed: {sol.message}")
        block = sol.y[:, :-1].T.reshape(-1, 6, 6)[::-1]
        rows.append(block)
        psi = sol.y[:, -1]
    # scaled w~ = w / scale, w~_s = Psi~ w~_T, w_s = scale w~_s: Psi = scale Psi~ / scale
    psi_all = np.concatenate(rows[::-1])
    psi_all = scale[None, :, None] * psi_all / scale[None, None, :]
    return AdjointTransport(np.concatenate(nodes), np.concatenate(weights), psi_all[:, 3:, :])


@dataclass(frozen=True)
class CoherenceFunction:
    """The coherence function along a lab axis and the purity at T, with decoherence D(w).

    Attributes
    ----------
    axis : int
        Lab axis (0, 1, 2 for x, y, z).
    separations_m : ndarray (n,)
        Separations Delta [m] of :attr:`coherence`.
    coherence : ndarray (n,)
        |rho(Delta/2, -Delta/2)| / rho(0, 0) along the axis (the others traced out).
    gaussian_coherence : ndarray (n,)
        The same without D (``exp(-Delta^2 / xi_G^2)``, the Gaussian part alone).
    coherence_length_m : float
        xi [m]: where :attr:`coherence` falls to 1/e.
    gaussian_coherence_length_m : float
        xi_G [m] of the Gaussian part alone.
    purity : float
        Tr rho^2 of the three-axis state at T.
    purity_sigma : float
        Standard error of :attr:`purity` (randomised Sobol sum).
    gaussian_purity : float
        Purity of the Gaussian part alone.
    """

    axis: int
    separations_m: np.ndarray
    coherence: np.ndarray
    gaussian_coherence: np.ndarray
    coherence_length_m: float
    gaussian_coherence_length_m: float
    purity: float
    purity_sigma: float
    gaussian_purity: float


def coherence_function(gaussian: CoherencePropagation, transport: AdjointTransport,
                       decoherence: Callable[[np.ndarray], np.ndarray], *, axis: int,
                       n_separations: int = 41, n_hermite: int = 96, n_purity: int = 512,
                       n_replicas: int = 8, seed: int = 0) -> CoherenceFunction:
    """The coherence function and purity at T = the last time of ``gaussian``, with D(w).

    Parameters
    ----------
    gaussian : CoherencePropagation
        The Gaussian part propagated to T (:func:`~saddlectl.protocols.coherence.propagate_coherence`
        with the Gaussian noise only, e.g. photon recoil); its last time is T.
    transport : AdjointTransport
        The same dynamics' :func:`adjoint_transport` from T.
    decoherence : callable separations (..., 3) [m] -> rates (...) [1/s]
        The non-Gaussian decoherence function Gamma(Delta)
        (:func:`saddlectl.physics.decoherence.gas_decoherence_function`), constant in time.
    axis : int
        Lab axis of the coherence function (0, 1, 2).
    n_separations : int
        Points of :attr:`CoherenceFunction.coherence` on [0, 3 xi_G].
    n_hermite : int
        Gauss-Hermite nodes of the k integral.
    n_purity, n_replicas : int
        Sobol points per replica and independently scrambled replicas of the purity sum.
    seed : int
        Seed of the scrambles.

    Returns
    -------
    CoherenceFunction
    """
    if axis not in (0, 1, 2):
        raise ConfigError(f"axis: got {axis!r}, expected 0, 1 or 2")
    m = gaussian.mass_kg
    p = gaussian.covariances[-1]
    s2, c = p[axis, axis], p[axis, 3 + axis]
    xi_g = float(gaussian.coherence_length_m()[-1, axis])
    t, h = special.roots_hermitenorm(n_hermite)
    h = h / h.sum()
    e_k, e_u = np.zeros(6), np.zeros(6)
    e_k[axis], e_u[3 + axis] = 1.0, 1.0

    def mean_factor(delta):  # E over k ~ N(-c u / s^2, 1 / s^2) of D(k, u)
        u = m * np.asarray(delta, float)[..., None] / sc.hbar
        k = -c * u / s2 + t / math.sqrt(s2)
        w = k[..., None] * e_k + u[..., None] * e_u
        return np.exp(-transport.decoherence_exponent(w, decoherence, mass_kg=m)) @ h

    norm = float(mean_factor(0.0))

    def coherence(delta):
        return np.exp(-(np.asarray(delta, float) / xi_g) ** 2) * mean_factor(delta) / norm

    separations = np.linspace(0.0, 3.0 * xi_g, n_separations)
    values = coherence(separations)
    below = np.nonzero(values < math.exp(-1.0))[0]
    if below.size == 0:
        raise SolverError("coherence function: no 1/e point within 3 Gaussian coherence lengths")
    hi = separations[below[0]]
    xi = optimize.brentq(lambda d: float(coherence(d)) - math.exp(-1.0), 0.0, hi, xtol=1e-6 * xi_g)
    # purity: w ~ N(0, (2 P)^-1), drawn in the eigenbasis of the scaled P
    scale = np.sqrt(np.diag(p))
    eigval, eigvec = np.linalg.eigh(p / np.outer(scale, scale))
    if eigval[0] <= 0:
        raise SolverError("coherence function: the Gaussian covariance at T is not positive definite")
    estimates = []
    for replica in range(n_replicas):
        sobol = stats.qmc.Sobol(6, scramble=True, seed=np.random.default_rng([seed, replica]))
        z = special.ndtri(sobol.random(n_purity))
        w = (z / np.sqrt(2.0 * eigval)) @ eigvec.T / scale
        estimates.append(np.mean(np.exp(-2.0 * transport.decoherence_exponent(
            w, decoherence, mass_kg=m))))
    g_purity = float(gaussian.purity()[-1])
    return CoherenceFunction(
        axis=axis, separations_m=separations, coherence=values,
        gaussian_coherence=np.exp(-(separations / xi_g) ** 2), coherence_length_m=float(xi),
        gaussian_coherence_length_m=xi_g, purity=g_purity * float(np.mean(estimates)),
        purity_sigma=g_purity * float(np.std(estimates, ddof=1) / math.sqrt(n_replicas)),
        gaussian_purity=g_purity)


def exact_coherence(jacobian: Callable[[float], np.ndarray], covariance0: np.ndarray, *,
                    duration_s: float, mass_kg: float, gaussian_noise, decoherence: Callable,
                    axis: int, fastest_rate_rad_s: float, breaks_s=()) -> CoherenceFunction:
    """:func:`coherence_function` at T of the linear dynamics A(t) from a Gaussian state.

    Parameters
    ----------
    jacobian : callable t [s] -> ndarray (6, 6)
        A(t) [1/s, 1/s^2].
    covariance0 : ndarray (6, 6)
        Lab covariance at t = 0 [m^2, m^2/s, m^2/s^2].
    duration_s : float
        T [s].
    mass_kg : float
        Particle mass [kg].
    gaussian_noise : ndarray (6, 6) or callable t -> ndarray (6, 6)
        Q(t) [m^2/s^3] of the Gaussian noise (photon recoil: quadratic at these separations).
    decoherence : callable separations (..., 3) [m] -> rates (...) [1/s]
        The non-Gaussian decoherence function (gas collisions).
    axis : int
        Lab axis of the coherence function.
    fastest_rate_rad_s : float
        Fastest rate of A(t) [rad/s].
    breaks_s : sequence of floats
        Times [s] where A(t) or Q(t) jumps.

    Returns
    -------
    CoherenceFunction
    """
    gaussian = propagate_coherence(jacobian, [0.0, duration_s], covariance0, mass_kg=mass_kg,
                                   noise=gaussian_noise, fastest_rate_rad_s=fastest_rate_rad_s,
                                   breaks_s=breaks_s)
    transport = adjoint_transport(jacobian, duration_s, fastest_rate_rad_s=fastest_rate_rad_s,
                                  breaks_s=breaks_s)
    return coherence_function(gaussian, transport, decoherence, axis=axis)


def gas_decoherence_of(model) -> Callable[[np.ndarray], np.ndarray]:
    """The gas-collision decoherence function Gamma(Delta) [1/s] of a setup (separations [m]).

    Its quadratic limit is the setup's thermal force noise (``Lambda = S / (2 hbar^2)``), its
    saturation the kinetic collision rate
    (:func:`saddlectl.physics.decoherence.gas_decoherence_function`).
    """
    gas = model.setup.gas
    rate = decoherence_functions.gas_collision_rate(gas.species, gas.pressure, gas.temperature,
                                          model.setup.particle.radius)
    lam = float(decoherence_functions.localization_rate(noise.thermal_force_psd(
        model.mass_kg, model.damping_rate_per_s, model.temperature_K)))

    def gamma(separation_m):
        return decoherence_functions.gas_decoherence_function(separation_m, collision_rate_per_s=rate,
                                                    localization_per_m2_s=lam)
    return gamma


def protocol_exact_coherence(lgm, protocol, covariance0: np.ndarray, *, axis: int,
                             duration_s: float | None = None, gas: bool = True,
                             recoil: bool = True) -> CoherenceFunction:
    """:func:`exact_coherence` of a protocol (as :func:`~saddlectl.protocols.coherence.protocol_coherence`).

    The light-on Gaussian noise is the recoil part of ``lgm.noise`` (``recoil``), none once the
    light is off; the gas acts throughout through its decoherence function (``gas``,
    :func:`gas_decoherence_of`).

    Parameters
    ----------
    lgm : LinearGaussianModel
        The lab-frame model.
    protocol : Protocol
        theta(t) and ``light_off_s``.
    covariance0 : ndarray (6, 6)
        Lab covariance at t = 0.
    axis : int
        Lab axis.
    duration_s : float, optional
        T [s] (default: the protocol's last knot).
    gas, recoil : bool
        Which decoherence acts.

    Returns
    -------
    CoherenceFunction
    """
    recoil_q = (lgm.noise - lgm.gas_noise) * recoil
    fastest = 2 * float(np.max(protocol.omega_rad_s)) + lgm.series.rate_scale_rad_s
    release = getattr(protocol, "light_off_s", None)
    off = math.inf if release is None else release
    free = free_jacobian(lgm.model.damping_rate_per_s)
    zero = np.zeros((6, 6))
    return exact_coherence(
        lambda t: lgm.A(protocol.theta(t)) if t < off else free, covariance0,
        duration_s=float(protocol.times_s[-1] if duration_s is None else duration_s),
        mass_kg=lgm.mass_kg,
        gaussian_noise=lambda t: recoil_q if t < off else zero,
        decoherence=gas_decoherence_of(lgm.model) if gas else no_decoherence, axis=axis,
        fastest_rate_rad_s=fastest, breaks_s=() if release is None else (release,))


def no_decoherence(separation_m) -> np.ndarray:
    """Gamma = 0 [1/s] at every separation (separations (..., 3) [m])."""
    return np.zeros(np.shape(separation_m)[:-1])
