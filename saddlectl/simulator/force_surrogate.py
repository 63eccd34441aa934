"""A polynomial surrogate of the vectorial optical force, for the simulator.

The vectorial focus (:mod:`saddlectl.physics.vectorial_field`) is a sum of ~2000 plane waves: exact,
but about 0.5 ms per force evaluation, far too slow for an ensemble simulator (~100 ns per particle
and step). Its dependence on the saddle angle theta is exactly known, though: the field is
``E(r, theta) = sum_l exp(-i l theta) E_l(r)`` over the modes' azimuthal indices l in {0, +2, -2}, so
every bilinear quantity of the fields (intensity, Poynting vector, hence the optical force, for
any polarisation) at a fixed lab point holds exactly the harmonics 0, 2 and 4 of theta::

    F(r, theta) = sum_q h_q(theta) G_q(r),  h = (1, cos 2 theta, sin 2 theta, cos 4 theta, sin 4 theta).

The five lab-frame vector fields G_q are found exactly from the force at eight angles theta_j =
j pi / 8 (a discrete Fourier transform: harmonics 6 and 8 would alias onto them, and are
absent; :func:`fit_force_surrogate` checks this), and each is fitted by least squares with a
polynomial of total degree ``degree`` in the scaled coordinates xi = (r - c) / a of an ellipsoid
(centre c = (0, 0, z_eq), semi-axes a): the **region** the surrogate holds in. Its error is measured
on independent points at random angles against the exact force and stated as the largest
deviation relative to the largest force in the region (:attr:`ForceSurrogate.max_error`). The
simulator treats a particle that leaves the region as lost (its escape test is this ellipsoid).

The linear plant uses the exact first-order expansion at the centre instead
(:func:`linear_force_surrogate`: value and Jacobian of the exact force at the eight angles, so the
same polynomial form of degree 1, exact in theta).

The polynomial is evaluated in the simulator from coefficients passed at run time
(:func:`surrogate_force_expression`), so one compiled stepper serves every setup with the same degree.
"""

from __future__ import annotations

import functools
import itertools
import warnings
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy import optimize

from saddlectl.errors import ConfigError, ConfigWarning

#: Number of angles over the period pi of the force's theta dependence (harmonics 0, 2, 4 exactly).
N_ANGLES = 8
#: Harmonic functions of theta of the five fields G_q, in order.
HARMONICS = ("1", "cos 2theta", "sin 2theta", "cos 4theta", "sin 4theta")
#: Default polynomial degree (measured, default region: 1.2e-6 of the largest force for the Table I
#: lens at NA 0.6, f0 = 0.6, 1.4e-7 unclipped at f0 = 1).
DEFAULT_DEGREE = 8
#: Default region: this fraction of the trap's own scales (:func:`default_semi_axes`).
DEFAULT_REGION_FRACTION = 0.5
#: A fit whose stated error exceeds this warns (the surrogate then misrepresents the force).
ERROR_WARNING = 1e-4


@dataclass(frozen=True)
class ForceSurrogate:
    """A polynomial force F(r, theta) = sum_q h_q(theta) sum_m C[q, :, m] xi^e_m of one setup.

    Attributes
    ----------
    center_m : ndarray (3,)
        Centre c of the region [m] (the equilibrium (0, 0, z_eq)).
    semi_axes_m : ndarray (3,)
        Semi-axes a of the ellipsoidal region [m]; xi = (r - c) / a.
    exponents : ndarray (M, 3) of int
        Exponents e_m of the monomials xi_x^e0 xi_y^e1 xi_z^e2, by increasing total degree.
    coefficients : ndarray (5, 3, M)
        C[q, axis, m] [N] for the harmonics :data:`HARMONICS`, at the setup's power.
    max_error : float
        Largest |F_surrogate - F| over the check points divided by the largest |F| in the region
        [1] (0 for the exact first-order expansion).
    rms_error : float
        Root-mean-square error over the check points, same normalisation [1].
    force_scale_N : float
        The largest |F| over the fit points [N] (the normalisation of the errors).
    kind : str
        ``"fit"`` (least squares) or ``"linear"`` (exact first-order expansion at the centre).
    """

    center_m: np.ndarray
    semi_axes_m: np.ndarray
    exponents: np.ndarray
    coefficients: np.ndarray
    max_error: float
    rms_error: float
    force_scale_N: float
    kind: str

    @property
    def degree(self) -> int:
        """Total degree of the polynomial."""
        return int(self.exponents.sum(axis=1).max())

    def parameters(self) -> np.ndarray:
        """The run-time numbers of :func:`surrogate_force_expression`: c, 1 / a, C (flattened)."""
        return np.concatenate([self.center_m, 1.0 / self.semi_axes_m, self.coefficients.ravel()])

    def force(self, position_m, theta_rad) -> np.ndarray:
        """Surrogate force [N] at lab positions (..., 3) [m] and angles (...) [rad] (numpy)."""
        xi = (np.asarray(position_m, float) - self.center_m) / self.semi_axes_m
        theta = np.asarray(theta_rad, float)
        mono = np.prod(xi[..., None, :] ** self.exponents, axis=-1)  # (..., M)
        h = harmonic_values(theta)  # (5, ...)
        fields = np.einsum("qam,...m->q...a", self.coefficients, mono)
        return np.einsum("q...,q...a->...a", h, fields)

    def describe(self) -> str:
        """One line: kind, degree, region and stated error."""
        a = ", ".join(f"{v * 1e6:.3g}" for v in self.semi_axes_m)
        if self.kind == "linear":
            return f"exact first-order expansion at z_eq, exact in theta; region semi-axes ({a}) um"
        return (f"polynomial of degree {self.degree} ({self.exponents.shape[0]} monomials), exact in "
                f"theta; region: ellipsoid with semi-axes ({a}) um about (0, 0, z_eq); error "
                f"{self.max_error:.2g} max, {self.rms_error:.2g} rms of the largest force in it")


def harmonic_values(theta_rad):
    """(5, ...) values of :data:`HARMONICS` at ``theta_rad`` (numpy or CasADi)."""
    if isinstance(theta_rad, ca.SX | ca.MX):
        c2, s2 = ca.cos(2 * theta_rad), ca.sin(2 * theta_rad)
        return [1, c2, s2, c2 * c2 - s2 * s2, 2 * s2 * c2]
    theta = np.asarray(theta_rad, float)
    return np.stack([np.ones_like(theta), np.cos(2 * theta), np.sin(2 * theta), np.cos(4 * theta),
                     np.sin(4 * theta)])


def monomial_exponents(degree: int) -> np.ndarray:
    """(M, 3) exponents of the monomials of total degree <= ``degree``, by increasing degree."""
    rows = [e for n in range(degree + 1) for e in itertools.product(range(n + 1), repeat=3)
            if sum(e) == n]
    return np.array(rows, dtype=int)


def _harmonic_fields(samples: np.ndarray) -> np.ndarray:
    """(5, ...) fields G_q from values at the angles j pi / 8, axis 0 (exact for harmonics <= 4)."""
    spectrum = np.fft.rfft(samples, axis=0) / N_ANGLES
    aliased = np.abs(spectrum[3:]).max()
    if aliased > 1e-9 * max(np.abs(spectrum[:3]).max(), 1e-300):
        raise ConfigError("beam.modes: the force holds theta harmonics above 4 (modes with |l| > 2); "
                          "the vectorial surrogate takes LG modes with l in {0, +2, -2}")
    return np.stack([spectrum[0].real, 2 * spectrum[1].real, -2 * spectrum[1].imag,
                     2 * spectrum[2].real, -2 * spectrum[2].imag])


def _angles() -> np.ndarray:
    return np.pi * np.arange(N_ANGLES) / N_ANGLES


def _exact_force(model, points: np.ndarray, thetas) -> np.ndarray:
    """(n_theta, N, 3) exact force [N] at points (N, 3) and each angle (the symbolic model)."""
    mapped = model.symbolic.optical_force.map(points.shape[0], "thread", 2)
    return np.stack([np.asarray(mapped(points.T, float(t))).T for t in thetas])


def _ball(rng: np.random.Generator, n: int, *, surface: bool = False) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1)[:, None]
    return v if surface else v * rng.uniform(size=(n, 1)) ** (1 / 3)


@functools.lru_cache(maxsize=16)
def default_semi_axes(model) -> np.ndarray:
    """Default region semi-axes [m]: half the trap's own scales (:data:`DEFAULT_REGION_FRACTION`).

    Transverse (x, y): half the distance of the bright peaks along x' (the saddle's open axis,
    beyond which no particle is held); axial: half the distance from z_eq to the largest
    angle-averaged restoring force on the axis (the edge of the axial well's harmonic part). For
    the Table I lens at f0 = 0.6 (x polarisation) that is (0.50, 0.50, 1.74) um, about 12 and 9
    standard deviations of the room-temperature cloud at 10 mbar and 1.5 Omega_c; unclipped f0 = 1:
    (0.20, 0.20, 0.40) um.
    """
    x_peak = model.peak_positions()[0]
    z_eq = model.z_eq_m
    z_r = model.beam.rayleigh_range_m

    def restoring(dz):  # angle-averaged axial force towards z_eq [N] (negative: restoring)
        dz = np.atleast_1d(dz)
        points = np.column_stack([np.zeros_like(dz), np.zeros_like(dz), z_eq + dz])
        return _exact_force(model, points, _angles()).mean(axis=0)[:, 2] * np.sign(dz)

    grid = np.linspace(-3 * z_r, 3 * z_r, 241)
    values = restoring(grid)
    ranges = []
    for side in (grid > 0, grid < 0):
        i = int(np.flatnonzero(side)[np.argmin(values[side])])
        lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
        found = optimize.minimize_scalar(lambda z: float(restoring(z)[0]), bounds=(lo, hi),
                                         method="bounded", options={"xatol": 1e-4 * z_r})
        ranges.append(abs(found.x))
    z_range = min(ranges)
    return DEFAULT_REGION_FRACTION * np.array([x_peak, x_peak, z_range])


def _region(model, semi_axes_m) -> tuple[np.ndarray, np.ndarray]:
    center = np.array(model.equilibrium_state[:3], float)
    if semi_axes_m is None:
        semi = default_semi_axes(model).copy()
    else:
        semi = np.asarray(semi_axes_m, float)
        if semi.shape != (3,) or not np.all(np.isfinite(semi)) or np.any(semi <= 0):
            raise ConfigError(f"semi_axes_m: got {semi_axes_m!r}, expected three lengths > 0 [m]")
    return center, semi


def fit_force_surrogate(model, *, semi_axes_m=None, degree: int = DEFAULT_DEGREE,
                        seed: int = 0) -> ForceSurrogate:
    """Least-squares polynomial surrogate of the model's optical force in an ellipsoidal region.

    Parameters
    ----------
    model : TrapModel
        The setup (its exact symbolic force is sampled).
    semi_axes_m : 3 floats, optional
        Semi-axes of the region about (0, 0, z_eq) [m] (default :func:`default_semi_axes`).
    degree : int
        Total polynomial degree (1 to 14).
    seed : int
        Seed of the sample points.

    Returns
    -------
    ForceSurrogate
        With its error measured on independent points at random angles.

    Notes
    -----
    Fit points: 4 M uniform in the ellipsoid plus M on its surface (M monomials), each at the 8
    angles; check points: 2 M uniform in the ellipsoid, each at a random angle. Warns
    (:class:`~saddlectl.errors.ConfigWarning`) when the stated error exceeds :data:`ERROR_WARNING`.
    """
    if isinstance(degree, bool) or not isinstance(degree, int | np.integer) or not 1 <= degree <= 14:
        raise ConfigError(f"degree: got {degree!r}, expected an integer from 1 to 14")
    return _cached_fit(model, None if semi_axes_m is None else tuple(float(v) for v in semi_axes_m),
                       int(degree), int(seed))


@functools.lru_cache(maxsize=16)
def _cached_fit(model, semi_axes_m, degree: int, seed: int) -> ForceSurrogate:
    center, semi = _region(model, semi_axes_m)
    exponents = monomial_exponents(degree)
    m = exponents.shape[0]
    rng = np.random.default_rng(seed)
    xi = np.vstack([_ball(rng, 4 * m), _ball(rng, m, surface=True)])
    samples = _exact_force(model, center + xi * semi, _angles())  # (8, N, 3)
    scale = float(np.linalg.norm(samples, axis=-1).max())
    fields = _harmonic_fields(samples)  # (5, N, 3)
    basis = np.prod(xi[:, None, :] ** exponents, axis=-1)  # (N, M)
    solution = np.linalg.lstsq(basis, fields.transpose(1, 0, 2).reshape(len(xi), -1), rcond=None)[0]
    coefficients = solution.reshape(m, 5, 3).transpose(1, 2, 0)
    check_xi = _ball(rng, 2 * m)
    check_theta = rng.uniform(0.0, np.pi, check_xi.shape[0])
    mapped = model.symbolic.optical_force.map(check_xi.shape[0], "thread", 2)
    exact = np.asarray(mapped((center + check_xi * semi).T, check_theta[None, :])).T
    surrogate = ForceSurrogate(center, semi, exponents, coefficients, 0.0, 0.0, scale, "fit")
    error = np.linalg.norm(surrogate.force(center + check_xi * semi, check_theta) - exact, axis=1)
    result = ForceSurrogate(center, semi, exponents, coefficients, float(error.max() / scale),
                            float(np.sqrt(np.mean(error**2)) / scale), scale, "fit")
    if result.max_error > ERROR_WARNING:
        warnings.warn(f"vectorial surrogate: error {result.max_error:.2g} of the largest force in "
                      "its region; raise the degree or shrink the region", ConfigWarning, stacklevel=3)
    return result


def linear_force_surrogate(model, *, semi_axes_m=None) -> ForceSurrogate:
    """The exact first-order expansion of the force at the centre, exact in theta (degree 1).

    ``F(c, theta) + J(theta) (r - c)`` from the exact force and its Jacobian (automatic
    differentiation) at the 8 angles; the region (escape test) as in :func:`fit_force_surrogate`.
    """
    return _cached_linear(model, None if semi_axes_m is None else tuple(float(v) for v in semi_axes_m))


@functools.lru_cache(maxsize=16)
def _cached_linear(model, semi_axes_m) -> ForceSurrogate:
    center, semi = _region(model, semi_axes_m)
    r = ca.SX.sym("r", 3)
    theta = ca.SX.sym("theta")
    force = model.symbolic.optical_force(r, theta)
    value_jac = ca.Function("value_jacobian", [r, theta], [force, ca.jacobian(force, r)])
    samples = []
    for t in _angles():
        value, jac = (np.asarray(v) for v in value_jac(center, t))
        samples.append(np.hstack([value, jac * semi[None, :]]))  # d/dxi = a d/dr
    fields = _harmonic_fields(np.array(samples))  # (5, 3, 4): constant, then x, y, z terms
    exponents = monomial_exponents(1)  # (0,0,0), (0,0,1), (0,1,0), (1,0,0)
    order = [0] + [1 + int(np.argmax(e)) for e in exponents[1:]]  # column of each monomial
    coefficients = fields[:, :, order]
    scale = float(np.abs(fields).sum(axis=(0, 2)).max())
    return ForceSurrogate(center, semi, exponents, coefficients, 0.0, 0.0, scale, "linear")


def surrogate_force_expression(r, theta, parameters, exponents: np.ndarray) -> ca.SX:
    """SX force [N] of a surrogate with monomials ``exponents`` and run-time numbers ``parameters``.

    ``parameters`` (SX) holds c (3), 1 / a (3) and C (5 x 3 x M, row-major) as
    :meth:`ForceSurrogate.parameters`. Each monomial is one product of a lower one (M
    multiplications); the harmonic combinations sum_q h_q(theta) C[q, axis, m] depend on theta alone
    (the simulator evaluates them once per step for all particles).
    """
    m = exponents.shape[0]
    xi = [(r[i] - parameters[i]) * parameters[3 + i] for i in range(3)]
    coefficients = parameters[6:]
    h = harmonic_values(theta)
    monomials: dict[tuple, ca.SX] = {(0, 0, 0): ca.SX(1)}
    for e in map(tuple, exponents[1:]):
        axis = next(i for i in range(3) if e[i] > 0)
        lower = tuple(e[i] - (i == axis) for i in range(3))
        monomials[e] = monomials[lower] * xi[axis]
    out = []
    for axis in range(3):
        total = 0
        for j, e in enumerate(map(tuple, exponents)):
            weight = sum(h[q] * coefficients[(q * 3 + axis) * m + j] for q in range(5))
            total = total + (weight if j == 0 else weight * monomials[e])
        out.append(total)
    return ca.vertcat(*out)
