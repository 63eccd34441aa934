"""TrapModel: a validated setup with its physics, derived quantities and CasADi model."""

from __future__ import annotations

import functools
import hashlib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from scipy import constants as sc
from scipy import optimize

from saddlectl.checks import finite_number
from saddlectl.config.loading import apply_overrides, load_setup, validate
from saddlectl.config.schema import Setup
from saddlectl.errors import ConfigError, SolverError
from saddlectl.frames import rotation
from saddlectl.physics import gas, lens_window, noise, particle
from saddlectl.physics.field import BeamSpec, ModeSpec
from saddlectl.physics.focusing import FocusedBeam, focused_beam, is_vectorial, local_wavevector_per_m
from saddlectl.physics.vectorial_field import plane_waves
from saddlectl.symbolic.casadi_model import ForceParameters, SymbolicModel
from saddlectl.symbolic.closed_form_cache import omega_c_function

DERIVED_UNITS = {
    "name": "", "focusing_model": "", "aperture_transmission": "1",
    "waist_m": "m", "rayleigh_range_m": "m", "wavelength_m": "m", "power_W": "W",
    "material": "", "radius_m": "m", "refractive_index": "1", "mass_kg": "kg",
    "density_kg_m3": "kg/m^3", "polarizability_re": "F m^2",
    "polarizability_im": "F m^2", "extinction_cross_section_m2": "m^2", "polarizability_model": "",
    "magnetic_dipole_over_electric": "1", "electric_quadrupole_over_dipole": "1",
    "scattering_cross_section_m2": "m^2", "damping_rate_per_s": "1/s", "knudsen_number": "1",
    "thermal_velocity_m_s": "m/s", "thermal_force_psd_N2_s": "N^2 s",
    "omega_x_rad_s": "rad/s", "omega_x_hz": "Hz", "omega_y_rad_s": "rad/s", "omega_y_hz": "Hz",
    "omega_z_rad_s": "rad/s", "omega_z_hz": "Hz", "anti_trapping_axis": "", "saddle": "",
    "peak_separation_x_m": "m", "peak_separation_y_m": "m",
    "z_eq_m": "m", "axial_equilibrium": "", "omega_z_eq_rad_s": "rad/s", "omega_z_eq_hz": "Hz",
    "omega_c_rad_s": "rad/s", "omega_c_hz": "Hz",
    "omega_c_linearised_rad_s": "rad/s", "omega_c_linearised_hz": "Hz",
    "omega_c_floquet_rad_s": "rad/s", "omega_c_floquet_hz": "Hz",
}
"""Units of the keys of :meth:`TrapModel.derived` (and of ``omega_c_floquet_*``, which ``saddlectl
info`` adds for a vectorial focus); ``""`` for text. Every angular frequency ``*_rad_s`` has its
``*_hz`` twin (value / 2 pi)."""

#: the anti-trapping axis of a saddle in the paper's convention (omega_x^2 > 0 along x')
ANTI_TRAPPING_AXIS = "x' (rotating frame, along the bright peaks)"

#: the beam of :meth:`TrapModel.tweezer`: the Gaussian (LG00) mode alone
LG00_MODES = ({"p": 0, "l": 0, "amplitude": 1.0},)


@dataclass(frozen=True)
class DerivedStep:
    """One group of :meth:`TrapModel.derived`, computed on demand.

    Attributes
    ----------
    title : str
        What the group is (``"beam"``, ``"trap frequencies"``, ...), for headings and failures.
    compute : callable
        ``compute() -> dict`` of its quantities (keys and units of ``DERIVED_UNITS``); may
        raise :class:`~saddlectl.errors.SolverError`.
    """

    title: str
    compute: Callable[[], dict[str, Any]]


def with_hz(key: str, omega_rad_s: float | None) -> dict[str, float | None]:
    """An angular frequency and its twin in Hz, as keys of :meth:`TrapModel.derived`.

    Parameters
    ----------
    key : str
        Name without unit, e.g. ``"omega_c"``.
    omega_rad_s : float or None
        Angular frequency [rad/s]; None where the quantity does not exist.

    Returns
    -------
    dict
        ``{key + "_rad_s": omega_rad_s, key + "_hz": omega_rad_s / (2 pi)}`` [rad/s, Hz], both None
        for None.
    """
    return {f"{key}_rad_s": omega_rad_s,
            f"{key}_hz": None if omega_rad_s is None else omega_rad_s / (2 * math.pi)}


#: saddle angles over the period pi of a focus that changes shape as it turns (averages over them are
#: exact for its harmonics 0, 2, ..., 30)
_HALF_TURN = np.pi * np.arange(16) / 16
#: Saddle angles of the axial-force average: the force at a fixed point holds the theta harmonics
#: 0, 2 and 4 only (the modes' l are 0 and +-2), so 8 angles over the half-turn average it exactly.
_AXIAL_ANGLES = np.pi * np.arange(8) / 8


class TrapModel:
    """A physical setup with everything derived from it.

    Parameters
    ----------
    setup : Setup
        Validated setup (see :mod:`saddlectl.config.schema`).

    Attributes
    ----------
    setup : Setup
    beam : BeamSpec
        Normalised LG superposition, waist and wavelength.
    mass_kg, alpha, sigma_ext_m2, sigma_scat_m2, damping_rate_per_s : float
        Particle mass [kg], polarisability [F m^2] (complex), extinction and scattering cross-sections
        [m^2], gas damping rate gamma [1/s].
    """

    def __init__(self, setup: Setup):
        self.setup = setup
        p, laser = setup.particle, setup.laser
        self.beam: BeamSpec = focused_beam(setup)
        volume = particle.sphere_volume(p.radius)
        self.mass_kg = p.mass if p.mass is not None else p.density * volume
        self.density_kg_m3 = self.mass_kg / volume
        self.alpha = particle.POLARIZABILITIES[p.polarizability](
            p.radius, complex(p.refractive_index, p.extinction_coefficient), laser.wavelength)
        self.sigma_ext_m2 = particle.extinction_cross_section(self.alpha, laser.wavelength)
        self.sigma_scat_m2 = particle.scattering_cross_section(self.alpha, laser.wavelength)
        g = setup.gas
        self.damping_rate_per_s = gas.damping_rate(g.species, g.pressure, g.temperature, p.radius,
                                                   self.mass_kg)
        self.knudsen_number = gas.mean_free_path(g.species, g.pressure, g.temperature) / p.radius

    def __repr__(self) -> str:
        """One line (:func:`saddlectl.model_display.model_repr`); never raises."""
        from saddlectl.model_display import model_repr

        return model_repr(self)

    def _repr_html_(self) -> str:
        """Jupyter's view: what ``saddlectl info`` prints, as a table (never raises)."""
        from saddlectl.model_display import model_html

        return model_html(self)

    @property
    def temperature_K(self) -> float:
        """Gas temperature [K]."""
        return self.setup.gas.temperature

    @functools.cached_property
    def key(self) -> str:
        """Stable hash of the setup (used to cache compiled kernels)."""
        return hashlib.sha256(self.setup.model_dump_json().encode()).hexdigest()[:16]

    @functools.cached_property
    def force_parameters(self) -> ForceParameters:
        """The parameters of the equations of motion."""
        return ForceParameters(re_alpha=self.alpha.real, sigma_ext=self.sigma_ext_m2,
                               mass_kg=self.mass_kg, damping_rate_per_s=self.damping_rate_per_s,
                               scattering=self.setup.forces.scattering)

    @functools.cached_property
    def symbolic(self) -> SymbolicModel:
        """The CasADi model (built once per TrapModel)."""
        return SymbolicModel(self.beam, self.force_parameters)

    @property
    def functions(self):
        """All named CasADi functions of the model (see :class:`SymbolicModel`)."""
        return self.symbolic.functions()

    # ---------------------------------------------------------------- noise strengths
    # White noise of the setup at its equilibrium, per lab axis x, y, z (shape (3,), read-only).
    # Two-sided: <F_i(t) F_j(t')> = S_i delta_ij delta(t - t') [N^2 s, m^2 s]; one-sided per Hz:
    # twice that [N^2/Hz, m^2/Hz] (white one-sided S has delta-correlation S/2).
    @functools.cached_property
    def equilibrium_intensity_W_m2(self) -> float:
        """Intensity [W/m^2] at the equilibrium point (saddle angle 0)."""
        return float(self.symbolic.intensity(self.equilibrium_state[:3], 0.0))

    @functools.cached_property
    def gas_force_psd_two_sided(self) -> np.ndarray:
        """Two-sided white gas (thermal) force PSD S_F = 2 m gamma k_B T [N^2 s] per lab axis, (3,).

        Fluctuation-dissipation (:func:`saddlectl.physics.noise.thermal_force_psd`), the same on
        every axis; the one-sided PSD is :attr:`gas_force_psd_one_sided` (2x).
        """
        thermal = noise.thermal_force_psd(self.mass_kg, self.damping_rate_per_s, self.temperature_K)
        return _frozen(np.full(3, thermal))

    @functools.cached_property
    def recoil_force_psd_two_sided(self) -> np.ndarray:
        """Two-sided white photon-recoil force PSD [N^2 s] per lab axis at the equilibrium intensity, (3,).

        :func:`saddlectl.physics.noise.recoil_force_psd` of the power scattered at
        :attr:`equilibrium_intensity_W_m2` (the particle stays near it when trapped), with the
        laser's polarisation; computed whether or not the setup's ``forces.photon_recoil`` is on.
        The absorbed photon carries the local wavevector of the field at the equilibrium
        (:func:`saddlectl.physics.focusing.local_wavevector_per_m`), not the plane wave's k.
        The one-sided PSD is :attr:`recoil_force_psd_one_sided` (2x).
        """
        scattered = self.sigma_scat_m2 * self.equilibrium_intensity_W_m2
        k_local = local_wavevector_per_m(self.beam, self.equilibrium_state[:3])
        return _frozen(np.array(noise.recoil_force_psd(scattered, self.beam.wavelength_m,
                                                       self.setup.laser.polarization,
                                                       absorbed_wavevector_per_m=k_local)))

    @functools.cached_property
    def force_psd_two_sided(self) -> np.ndarray:
        """Two-sided white force PSD [N^2 s] per lab axis, (3,): gas, plus recoil if the setup has it.

        :attr:`gas_force_psd_two_sided` + :attr:`recoil_force_psd_two_sided` when the setup's
        ``forces.photon_recoil`` is true, else the gas alone. The one-sided PSD is
        :attr:`force_psd_one_sided` (2x).
        """
        if self.setup.forces.photon_recoil:
            return _frozen(self.gas_force_psd_two_sided + self.recoil_force_psd_two_sided)
        return self.gas_force_psd_two_sided

    @functools.cached_property
    def imprecision_psd_two_sided(self) -> np.ndarray:
        """Two-sided position imprecision PSD [m^2 s] per lab axis from the detection efficiencies, (3,).

        :func:`saddlectl.physics.noise.imprecision_psd` of the detection efficiencies eta_i and the
        photon-recoil backaction :attr:`recoil_force_psd_two_sided`. The one-sided PSD is
        :attr:`imprecision_psd_one_sided` (2x).

        Raises
        ------
        ConfigError
            The setup has no ``detection`` section.
        """
        detection = self.setup.detection
        if detection is None:
            raise ConfigError("detection: the setup has no detection section (efficiency x, y, z)")
        return _frozen(noise.imprecision_psd(self.recoil_force_psd_two_sided,
                                             detection.efficiency.as_tuple()))

    @property
    def gas_force_psd_one_sided(self) -> np.ndarray:
        """One-sided gas force PSD [N^2/Hz] per lab axis, (3,): 2x :attr:`gas_force_psd_two_sided`."""
        return _frozen(2.0 * self.gas_force_psd_two_sided)

    @property
    def recoil_force_psd_one_sided(self) -> np.ndarray:
        """One-sided photon-recoil force PSD [N^2/Hz] per lab axis, (3,): 2x
        :attr:`recoil_force_psd_two_sided`."""
        return _frozen(2.0 * self.recoil_force_psd_two_sided)

    @property
    def force_psd_one_sided(self) -> np.ndarray:
        """One-sided force PSD [N^2/Hz] per lab axis, (3,): 2x :attr:`force_psd_two_sided`."""
        return _frozen(2.0 * self.force_psd_two_sided)

    @property
    def imprecision_psd_one_sided(self) -> np.ndarray:
        """One-sided imprecision PSD [m^2/Hz] per lab axis, (3,): 2x :attr:`imprecision_psd_two_sided`.

        Raises
        ------
        ConfigError
            The setup has no ``detection`` section.
        """
        return _frozen(2.0 * self.imprecision_psd_two_sided)

    # ---------------------------------------------------------------- the Gaussian tweezer
    def tweezer(self) -> TrapModel:
        """The same setup with the Gaussian (LG00) beam alone: a tweezer of the same power and waist.

        The same-power comparison of the saddle (recoil heating, expansion baselines): every key of
        the setup is kept except ``beam.modes``, which becomes LG00 with amplitude 1. Built once
        per model (cached).
        """
        return self._tweezer

    @functools.cached_property
    def _tweezer(self) -> TrapModel:
        base = self.setup.model_dump(mode="json")
        return TrapModel(validate(Setup, apply_overrides(base, {"beam.modes": list(LG00_MODES)})))

    @functools.cached_property
    def gaussian_tweezer_frequencies_rad_s(self) -> np.ndarray:
        """(omega_x, omega_y, omega_z) [rad/s] of a Gaussian (LG00) tweezer of the same power and waist.

        From the Hessian of the LG00 intensity at the focus (same symbolic model; for the vectorial
        field the LG00 focus of the same lens, filling factor and polarisation), as used for the
        paper's appendix initial conditions. Read-only, shape (3,).
        """
        beam = self.beam
        gaussian = BeamSpec((ModeSpec(0, 0, 1.0),), beam.waist_m, beam.wavelength_m, beam.power_W)
        if is_vectorial(beam):  # the LG00 focus of the same lens
            gaussian = FocusedBeam(modes=gaussian.modes, waist_m=beam.waist_m,
                                   wavelength_m=beam.wavelength_m, power_W=beam.power_W, lens=beam.lens,
                                   waves=plane_waves(gaussian, beam.lens))
        hessian = np.asarray(SymbolicModel(gaussian, self.force_parameters).intensity_hessian(
            [0.0, 0.0, 0.0], 0.0))
        stiffness = -self.alpha.real / (2 * sc.c * sc.epsilon_0 * self.mass_kg) * np.diag(hessian)
        return _frozen(np.sqrt(stiffness))

    # ---------------------------------------------------------------- equilibrium and stiffness
    @functools.cached_property
    def z_eq_m(self) -> float:
        """Axial equilibrium on the beam axis [m]: F_z(0, 0, z) = 0 with negative slope.

        The stable root nearest the focus of the full optical force (gradient + scattering),
        bracketed on a grid over [-3 z_R, 3 z_R] and refined with Brent's method. For a focus that
        changes shape as it turns (not :attr:`rigid`) the axial force is averaged over the saddle
        angle; the remainder drives a small axial oscillation at 2 Omega that the linear models omit.
        """
        zr = self.beam.rayleigh_range_m
        fz = self._axial_force
        if fz(0.0) == 0.0:
            return 0.0
        # a bracket of the first sign change (Brent refines it); a shape-changing focus costs 8 angles
        # of its plane-wave sum per point, so its grid is coarser
        grid = np.linspace(0.0, 3 * zr, 601 if self.rigid else 121) * np.sign(fz(0.0))
        values = self._axial_forces(grid)
        crossing = np.nonzero(np.sign(values[:-1]) != np.sign(values[1:]))[0]
        if crossing.size == 0:
            raise SolverError(
                "no stable axial equilibrium: the scattering force exceeds the axial gradient force "
                f"everywhere within 3 z_R (w0 = {self.beam.waist_m:.3g} m); use a smaller waist "
                "(larger NA), a smaller particle or disable forces.scattering" + self._window_hint())
        i = crossing[0]
        return float(optimize.brentq(fz, grid[i], grid[i + 1], xtol=1e-16, rtol=1e-14))

    def _window_hint(self) -> str:
        """For a lens: the filling factor from which it holds the particle axially (or none)."""
        if not is_vectorial(self.beam):
            return ""
        f_min = lens_window.axial_equilibrium_filling_factor_min(
            self.beam, self.beam.lens, re_alpha=self.alpha.real, sigma_ext_m2=self.sigma_ext_m2,
            tol=1e-3)
        na = self.setup.laser.numerical_aperture
        if not math.isfinite(f_min):
            return f"; behind NA {na:g} no beam.focusing.filling_factor up to 4 holds it"
        return f"; behind NA {na:g} beam.focusing.filling_factor >= {f_min:.3g} would hold it"

    def axial_equilibrium_problem(self) -> str | None:
        """None when the particle has a stable axial equilibrium (:attr:`z_eq_m`), else why not."""
        try:
            _ = self.z_eq_m
        except SolverError as exc:
            return str(exc).removeprefix("no stable axial equilibrium: ")
        return None

    def _axial_forces(self, zs: np.ndarray) -> np.ndarray:
        """:meth:`_axial_force` on an array of z [m] in one mapped evaluation (angles included)."""
        thetas = np.zeros(1) if self.rigid else _AXIAL_ANGLES
        z = np.repeat(np.asarray(zs, float), thetas.size)
        points = np.vstack([np.zeros_like(z), np.zeros_like(z), z])
        mapped = self.symbolic.optical_force.map(z.size, "thread", 2)
        forces = np.asarray(mapped(points, np.tile(thetas, len(zs))[None, :]))[2]
        return forces.reshape(len(zs), thetas.size).mean(axis=1)

    def _axial_force(self, z: float) -> float:
        if self.rigid:
            return float(self.symbolic.force([0.0, 0.0, z])[2])
        # a focus that changes shape as it turns: the axial force averaged over the saddle angle
        return float(np.mean([self.symbolic.force([0.0, 0.0, z], theta)[2] for theta in _AXIAL_ANGLES]))

    @property
    def rigid(self) -> bool:
        """Whether the focus rotates rigidly with the saddle angle (paraxial, or circular polarisation)."""
        return not is_vectorial(self.beam) or self.beam.rigid

    @functools.cached_property
    def equilibrium_state(self) -> np.ndarray:
        """Rotating-frame (and lab-frame) equilibrium state [x, y, z, vx, vy, vz] (SI)."""
        return np.array([0.0, 0.0, self.z_eq_m, 0.0, 0.0, 0.0])

    def focal_stiffness(self) -> tuple[float, float, float]:
        """(omega_x^2, omega_y^2, omega_z^2) [rad^2/s^2] of the gradient force at the focus.

        From the Hessian of the intensity (CasADi, automatic differentiation) at the origin with the
        saddle at theta = 0; omega_x^2 > 0 is anti-trapping along x' (paper's convention). A
        vectorial focus with a linear polarisation does not rotate rigidly (:attr:`rigid`): its
        rotating-frame Hessian R(theta)^T H(theta) R(theta) is averaged over theta (16 angles over
        the period pi: the orientation-averaged shape).
        """
        hessian = self._focal_hessian()
        scale = self.alpha.real / (2 * sc.c * sc.epsilon_0 * self.mass_kg)
        if abs(hessian[0, 1]) > 1e-9 * abs(hessian[0, 0]):
            raise ConfigError("beam.modes: the saddle's principal axes are not x, y at theta = 0")
        return (scale * hessian[0, 0], -scale * hessian[1, 1], -scale * hessian[2, 2])

    def _focal_hessian(self) -> np.ndarray:
        if self.rigid:
            return np.asarray(self.symbolic.intensity_hessian([0.0, 0.0, 0.0], 0.0))
        total = np.zeros((3, 3))
        for theta in _HALF_TURN:
            rot = rotation(theta)
            total += rot.T @ np.asarray(self.symbolic.intensity_hessian([0.0, 0.0, 0.0], theta)) @ rot
        return total / _HALF_TURN.size

    # ---------------------------------------------------------------- linear models
    def rotating_frame_matrices(self, omega_rad_s: float, theta_rad: float | None = None
                                ) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) of the rotating-frame dynamics linearised at the equilibrium.

        Parameters
        ----------
        omega_rad_s : float
            Rotation rate Omega [rad/s].
        theta_rad : float, optional
            Current saddle angle [rad] (irrelevant for a rigidly rotating focus; default 0). A
            focus that changes shape as it turns (not :attr:`rigid`) needs it given: its rotating
            frame is periodic, and constant-coefficient tools (LTI LQG, normal modes) do not apply.

        Raises
        ------
        ConfigError
            ``omega_rad_s`` or ``theta_rad`` not a finite number; ``theta_rad`` not given for a
            focus that is not rigid.

        Returns
        -------
        A : ndarray (6, 6)
            State matrix [1/s, 1/s^2] for the state [x', y', z', vx', vy', vz'].
        B : ndarray (6, 3)
            Input matrix [1/kg] for an external force in rotating-frame components [N].
        """
        omega_rad_s = finite_number("omega_rad_s", omega_rad_s, unit="rad/s")
        if theta_rad is not None:
            theta_rad = finite_number("theta_rad", theta_rad, unit="rad")
        if theta_rad is None:
            if not self.rigid:
                raise ConfigError(
                    "laser.polarization: a linearly polarised vectorial focus changes shape as it "
                    "turns, so its rotating-frame linearisation is periodic, not constant; use "
                    "circular polarisation for the rotating-frame (LTI) tools, or the lab-frame "
                    "Floquet analysis")
            theta_rad = 0.0
        a, b = self.symbolic.rotating_jacobians(self.equilibrium_state, theta_rad, omega_rad_s)
        return np.asarray(a), np.asarray(b)

    def max_real_eigenvalue(self, omega_rad_s: float) -> float:
        """Largest real part [1/s] of the eigenvalues of the rotating-frame state matrix."""
        return float(np.max(np.linalg.eigvals(self.rotating_frame_matrices(omega_rad_s)[0]).real))

    def omega_c_numerical(self, tolerance: float = 1e-12) -> float:
        """Stability boundary [rad/s] of the full linearization, by bisection on the eigenvalues.

        Independent of the closed form: bisects Omega between 0 and a rate where the largest real
        part of the eigenvalues of A(Omega) is negative.

        Parameters
        ----------
        tolerance : float
            Relative width of the final bracket [1], in (0, 1); a width below the spacing of
            floating-point numbers ends the bisection there (machine precision).

        Raises
        ------
        ConfigError
            ``tolerance`` not a finite number in (0, 1).
        SolverError
            The linearization is unstable even at the bisection's upper end.
        """
        tol = finite_number("tolerance", tolerance)
        if not 0 < tol < 1:
            raise ConfigError(f"tolerance: got {tol:g}, expected a relative bracket width in (0, 1), "
                              "e.g. 1e-12")
        hi = 10.0 * math.sqrt(abs(self.focal_stiffness()[1])) + 1.0
        if self.max_real_eigenvalue(hi) >= 0:
            raise SolverError(f"the linearization is unstable even at Omega = {hi:.3g} rad/s")
        lo = 0.0
        if self.max_real_eigenvalue(lo) < 0:
            return 0.0
        while hi - lo > tol * hi:
            mid = 0.5 * (lo + hi)
            if not lo < mid < hi:  # adjacent floating-point numbers: machine precision reached
                break
            lo, hi = (lo, mid) if self.max_real_eigenvalue(mid) < 0 else (mid, hi)
        return 0.5 * (lo + hi)

    def saddle_problem(self) -> str | None:
        """Why the focus is not a saddle that rotation can stabilise; None if it is one.

        A saddle (paper's convention) anti-traps along x' (omega_x^2 > 0, the bright peaks) and
        traps along y' and z (omega_y^2, omega_z^2 > 0), from :meth:`focal_stiffness`.

        Returns
        -------
        str or None
            One clause naming the curvatures [rad^2/s^2] that are wrong, e.g. for LG00 alone
            ``"the focal-plane curvature traps along both x' and y' (...), so there is nothing for
            the rotation to stabilise"``.
        """
        wx2, wy2, wz2 = self.focal_stiffness()
        shown = ", ".join(f"{w + 0.0:.3g}" for w in (wx2, wy2, wz2))  # + 0.0: no "-0"
        values = f"omega_x^2, omega_y^2, omega_z^2 = {shown} rad^2/s^2"
        if wx2 == 0 and wy2 == 0:
            return f"no transverse curvature at the focus ({values}), nothing to anti-trap"
        if wx2 <= 0 and wy2 > 0:
            return (f"the focal-plane curvature traps along both x' and y' ({values}; omega_x^2 > 0 "
                    "would anti-trap along x'), so there is nothing for the rotation to stabilise")
        if wx2 > 0 and wy2 <= 0:
            return (f"the focal-plane curvature anti-traps along both x' and y' ({values}), which "
                    "rotation cannot stabilise")
        if wx2 <= 0:
            return (f"the curvature anti-traps along y' and traps along x' ({values}); the model "
                    "needs the anti-trapping axis along x' (bright peaks on x' at theta = 0)")
        if wz2 <= 0:
            return f"no axial trapping at the focus ({values})"
        return None

    def require_saddle(self) -> None:
        """Check that the focus is a saddle that rotation can stabilise (x' anti-trapping, y', z trapping).

        Raises
        ------
        ConfigError
            One line naming ``beam.modes`` (or ``particle.radius``) when the beam has no saddle
            (:meth:`saddle_problem`): only LG00 (a plain trap), only l = +-2 (no curvature on the
            axis), or a particle so large that the curvatures change sign.
        """
        problem = self.saddle_problem()
        if problem is None:
            return
        what = ("particle.radius" if self.setup.particle.radius > self.beam.waist_m
                else "beam.modes")
        raise ConfigError(
            f"{what}: this setup has no saddle at the focus, so Omega_c is undefined: {problem}; "
            "expected LG00 plus l = +-2 components, e.g. amplitudes 1, 0.75, 0.75, and a particle "
            "much smaller than the waist")

    def omega_c_closed_form(self) -> float:
        """Omega_c [rad/s] from the sympy-derived closed form with the focal stiffnesses and gamma."""
        wx2, wy2, _ = self.focal_stiffness()
        if wx2 <= 0:
            return 0.0  # no anti-trapping direction: statically stable
        return float(omega_c_function()(math.sqrt(wx2), math.sqrt(wy2), self.damping_rate_per_s))

    def peak_positions(self) -> tuple[float, float]:
        """Distances [m] of the bright peaks from the axis along x' and y' (focal plane, theta = 0).

        Found numerically: the brightest local maximum off the axis on a grid out to 3 w0 (the
        axis itself is a local maximum along y'), refined by bounded maximisation of the intensity.
        """
        w0 = self.beam.waist_m
        result = []
        for axis in (0, 1):
            def minus_intensity(s, axis=axis):
                r = [0.0, 0.0, 0.0]
                r[axis] = s
                return -float(self.symbolic.intensity(r, 0.0))

            grid = np.linspace(0.0, 3 * w0, 601)
            values = -np.array([minus_intensity(s) for s in grid])
            peaks = np.nonzero((values[1:-1] > values[:-2]) & (values[1:-1] >= values[2:]))[0] + 1
            if peaks.size == 0:
                raise SolverError(f"no intensity peak off the axis along {'xy'[axis]}' within 3 w0")
            best = peaks[np.argmax(values[peaks])]
            lo, hi = grid[best - 1], grid[best + 1]
            found = optimize.minimize_scalar(minus_intensity, bounds=(lo, hi), method="bounded",
                                             options={"xatol": 1e-9 * w0})
            result.append(float(found.x))
        return result[0], result[1]

    # ---------------------------------------------------------------- summary
    def derived(self) -> dict[str, Any]:
        """Derived quantities in SI (the keys of ``saddlectl info --json``; units: ``DERIVED_UNITS``).

        The groups of :meth:`derived_steps` merged in their order. ``saddle`` is ``"yes"`` or
        ``"no: <why>"`` (:meth:`saddle_problem`); a quantity that does not exist for the setup is
        None (JSON null): Omega_c and its Hz twin without a saddle, the rotating-frame threshold
        ``omega_c_linearised_*`` for a focus that changes shape as it turns (not :attr:`rigid`;
        its threshold is :func:`saddlectl.stability.threshold.omega_c_floquet`), the peak
        separations without a saddle or without a bright peak off the axis.

        Raises
        ------
        SolverError
            A quantity cannot be computed (no axial equilibrium, an unstable linearisation).
        """
        out: dict[str, Any] = {}
        for step in self.derived_steps():
            out.update(step.compute())
        return out

    def derived_steps(self) -> tuple[DerivedStep, ...]:
        """The groups of :meth:`derived` in order (cheap first), each computed when called.

        ``saddlectl info`` shows each group as it is computed, so a failure (a
        :class:`~saddlectl.errors.SolverError`) leaves the groups before it on the screen.
        """
        return (DerivedStep("beam", self._beam_quantities),
                DerivedStep("particle", self._particle_quantities),
                DerivedStep("gas", self._gas_quantities),
                DerivedStep("trap frequencies at the focus", self._focal_quantities),
                DerivedStep("axial equilibrium", self._axial_quantities),
                DerivedStep("rotation threshold (closed form)", self._threshold_quantities),
                DerivedStep("rotation threshold of the linearisation",
                            self._linearised_threshold_quantities))

    def _beam_quantities(self) -> dict[str, Any]:
        out: dict[str, Any] = {"name": self.setup.name,
                               "focusing_model": "vectorial" if is_vectorial(self.beam) else "paraxial"}
        if is_vectorial(self.beam):
            out["aperture_transmission"] = self.beam.transmission
        return {**out, "wavelength_m": self.beam.wavelength_m, "power_W": self.beam.power_W,
                "waist_m": self.beam.waist_m, "rayleigh_range_m": self.beam.rayleigh_range_m}

    def _particle_quantities(self) -> dict[str, Any]:
        p = self.setup.particle
        b1, a2 = particle.multipole_error(p.radius, complex(p.refractive_index,
                                                            p.extinction_coefficient),
                                          self.beam.wavelength_m)
        return {"material": p.material, "radius_m": p.radius,
                "refractive_index": p.refractive_index,
                "mass_kg": self.mass_kg, "density_kg_m3": self.density_kg_m3,
                "polarizability_model": p.polarizability,
                "polarizability_re": self.alpha.real, "polarizability_im": self.alpha.imag,
                "extinction_cross_section_m2": self.sigma_ext_m2,
                "scattering_cross_section_m2": self.sigma_scat_m2,
                "magnetic_dipole_over_electric": b1, "electric_quadrupole_over_dipole": a2}

    def _gas_quantities(self) -> dict[str, Any]:
        return {"damping_rate_per_s": self.damping_rate_per_s, "knudsen_number": self.knudsen_number,
                "thermal_velocity_m_s": noise.thermal_velocity(self.mass_kg, self.temperature_K),
                "thermal_force_psd_N2_s": noise.thermal_force_psd(
                    self.mass_kg, self.damping_rate_per_s, self.temperature_K)}

    def _focal_quantities(self) -> dict[str, Any]:
        wx2, wy2, wz2 = self.focal_stiffness()
        problem = self.saddle_problem()
        axes = [axis for axis, anti in (("x'", wx2 > 0), ("y'", wy2 < 0)) if anti]
        if problem is None:
            anti_trapping = ANTI_TRAPPING_AXIS
        else:
            anti_trapping = " and ".join(axes) if axes else "none (trapping in the focal plane)"
        peaks = {"peak_separation_x_m": None, "peak_separation_y_m": None}
        if problem is None:  # the saddle's bright peaks (not the rings of a plain focus)
            try:
                px, py = self.peak_positions()
                peaks = {"peak_separation_x_m": 2 * px, "peak_separation_y_m": 2 * py}
            except SolverError:  # no bright peak off the axis
                pass
        return {**with_hz("omega_x", math.sqrt(abs(wx2))), **with_hz("omega_y", math.sqrt(abs(wy2))),
                **with_hz("omega_z", math.sqrt(abs(wz2))), "anti_trapping_axis": anti_trapping,
                "saddle": "yes" if problem is None else f"no: {problem}", **peaks}

    def _axial_quantities(self) -> dict[str, Any]:
        problem = self.axial_equilibrium_problem()
        if problem is not None:
            return {"z_eq_m": None, "axial_equilibrium": f"no axial equilibrium: {problem}",
                    **with_hz("omega_z_eq", None)}
        angles = (0.0,) if self.rigid else _HALF_TURN  # a focus that changes shape: averaged
        a_eq = np.mean([self.rotating_frame_matrices(0.0, theta)[0] for theta in angles], axis=0)
        return {"z_eq_m": self.z_eq_m, **with_hz("omega_z_eq", math.sqrt(max(-a_eq[5, 2], 0.0)))}

    def _threshold_quantities(self) -> dict[str, Any]:
        saddle = self.saddle_problem() is None
        return with_hz("omega_c", self.omega_c_closed_form() if saddle else None)

    def _linearised_threshold_quantities(self) -> dict[str, Any]:
        # the rotating-frame eigenvalues describe a rigidly turning focus only (otherwise: the
        # Floquet threshold, saddlectl.stability.threshold.omega_c_floquet)
        defined = (self.rigid and self.saddle_problem() is None
                   and self.axial_equilibrium_problem() is None)
        return with_hz("omega_c_linearised", self.omega_c_numerical() if defined else None)

    def imperfections(self) -> dict[str, Any]:
        """The setup's departures from the ideal beam, its modulation and its technical noise.

        Keys: ``beam_ellipticity`` (lab-fixed, dimensionless), ``modes`` (per LG component: p, l,
        amplitude ``[re, im]``, ``power_fraction`` of the beam, ``phase_rad``),
        ``l_pm2_power_imbalance`` (``(P_+2 - P_-2) / (P_+2 + P_-2)`` of the l = +-2 pair, when both are
        present), ``modulation`` (depths and frequencies [Hz]) and ``noise`` (one line per
        technical-noise channel, one-sided PSDs; empty without a ``noise:`` section).
        """
        from saddlectl.physics.technical_noise import technical_noise

        setup = self.setup
        powers: dict[tuple[int, int], complex] = {}
        for mode in setup.beam.modes:
            key = (mode.p, mode.l)
            powers[key] = powers.get(key, 0) + mode.complex_amplitude
        total = sum(abs(a) ** 2 for a in powers.values())
        modes = [{"p": m.p, "l": m.l, "amplitude": [m.complex_amplitude.real, m.complex_amplitude.imag],
                  "power_fraction": abs(m.complex_amplitude) ** 2 / total,
                  "phase_rad": math.atan2(m.complex_amplitude.imag, m.complex_amplitude.real)}
                 for m in setup.beam.modes]
        out: dict[str, Any] = {"beam_ellipticity": setup.beam.ellipticity, "modes": modes}
        plus = sum(abs(a) ** 2 for (_, l), a in powers.items() if l == 2)
        minus = sum(abs(a) ** 2 for (_, l), a in powers.items() if l == -2)
        if plus > 0 and minus > 0:
            out["l_pm2_power_imbalance"] = (plus - minus) / (plus + minus)
        mod = setup.modulation
        out["modulation"] = {"rotation_depth": mod.rotation_depth,
                             "rotation_frequency_hz": mod.rotation_frequency,
                             "power_depth": mod.power_depth, "power_frequency_hz": mod.power_frequency}
        out["noise"] = {channel: spectrum.description
                        for channel, spectrum in technical_noise(setup).spectra.items()}
        return out


def _frozen(values: np.ndarray) -> np.ndarray:
    """``values`` made read-only (a cached array of a model is shared by every caller)."""
    values.flags.writeable = False
    return values


def load_model(path: str | Path, overrides: Mapping[str, Any] | None = None) -> TrapModel:
    """Load a setup YAML file (with dotted-key overrides) and build its :class:`TrapModel`."""
    return TrapModel(load_setup(path, overrides))
