"""The beam of a setup as the chosen focusing model describes it: paraxial LG modes or a vectorial lens.

``beam.focusing.model: paraxial`` (the default, the paper's) gives the
:class:`~saddlectl.physics.field.BeamSpec` of :func:`~saddlectl.physics.field.beam_spec`;
``vectorial`` gives a :class:`FocusedBeam`: the same modes, wavelength and power with the
plane-wave quadrature of their Richards–Wolf focus (:mod:`saddlectl.physics.vectorial_field`)
through an aplanatic lens of ``laser.numerical_aperture`` with ``beam.focusing.filling_factor``,
``beam.focusing.aperture`` and ``laser.polarization``. The symbolic model
(:mod:`saddlectl.symbolic.casadi_model`) builds its intensity, Poynting vector and forces from
whichever it gets; ``waist_m`` of a focused beam is a length scale only (grids, escape radii):
the larger of lambda / (pi NA) and the paraxial spot lambda / (pi NA f0) of the pupil.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from saddlectl.physics.field import NUMPY, BeamSpec, beam_spec, superposition
from saddlectl.physics.vectorial_field import Lens, PlaneWaves, electric_field, plane_waves

__all__ = ["FocusedBeam", "focused_beam", "is_vectorial", "lens_of", "local_wavevector_per_m"]


@dataclass(frozen=True)
class FocusedBeam(BeamSpec):
    """A :class:`BeamSpec` focused by a vectorial lens.

    Attributes
    ----------
    lens : Lens
        The lens, filling factor, aperture and polarisation.
    waves : PlaneWaves
        The plane-wave quadrature of the focus (not part of equality or the hash).
    """

    lens: Lens | None = None
    waves: PlaneWaves | None = field(default=None, compare=False, hash=False, repr=False)

    @property
    def transmission(self) -> float:
        """Fraction of the pupil power that reaches the focus (the aperture's transmission)."""
        return float(self.waves.transmission)

    @property
    def rigid(self) -> bool:
        """Whether the focus rotates rigidly with the saddle angle (circular polarisation)."""
        return self.lens.polarization == "circular"


def lens_of(setup) -> Lens:
    """The :class:`Lens` of a validated setup (``laser`` and ``beam.focusing``)."""
    focusing = setup.beam.focusing
    return Lens(numerical_aperture=setup.laser.numerical_aperture,
                filling_factor=focusing.filling_factor, aperture=focusing.aperture,
                polarization=setup.laser.polarization)


def is_vectorial(beam) -> bool:
    """Whether ``beam`` is a :class:`FocusedBeam` (the vectorial model)."""
    return isinstance(beam, FocusedBeam)


def focused_beam(setup) -> BeamSpec:
    """The beam of a validated setup in its focusing model (module docstring)."""
    paraxial = beam_spec(setup)
    if setup.beam.focusing.model == "paraxial":
        return paraxial
    lens = lens_of(setup)
    nominal = max(setup.laser.wavelength / (math.pi * setup.laser.numerical_aperture),
                  lens.paraxial_waist_m(setup.laser.wavelength))
    return FocusedBeam(modes=paraxial.modes, waist_m=nominal, wavelength_m=paraxial.wavelength_m,
                       power_W=paraxial.power_W, lens=lens, waves=plane_waves(paraxial, lens))


def _complex_field(beam: BeamSpec, r: np.ndarray, theta_rad: float) -> np.ndarray:
    """(n, c) complex field components at the n points r (n, 3): E [V/m] or the paraxial U e^{ikz}."""
    x, y, z = r.T
    if is_vectorial(beam):
        return np.stack([re + 1j * im for re, im in electric_field(x, y, z, theta_rad, beam.waves,
                                                                       np)], axis=-1)
    re, im = superposition(beam, x, y, z, theta_rad, NUMPY)
    return ((re + 1j * im) * np.exp(1j * beam.wavenumber_per_m * z))[:, None]


def local_wavevector_per_m(beam: BeamSpec, position_m, *, theta_rad: float = 0.0) -> np.ndarray:
    """Local wavevector Im(E* . grad E) / |E|^2 [1/m] of the field at a point (lab x, y, z).

    The momentum hbar k_loc an absorbed photon gives the particle: the gradient of the field's
    phase, weighted over its polarisation components. Paraxial: U e^{ikz} of
    :func:`saddlectl.physics.field.superposition` (on the axis of LG00,
    ``k_z = k - 1 / (z_R (1 + (z / z_R)^2))``); vectorial: the focal E of
    :func:`saddlectl.physics.vectorial_field.electric_field`. Central differences with a step of
    1e-3 of the wavelength and one Richardson step
    (relative error ~(k h)^4 / 30, below 1e-12).

    Parameters
    ----------
    beam : BeamSpec or FocusedBeam
        The beam (:func:`focused_beam`).
    position_m : sequence of 3 floats
        Position [m] (lab frame, focus at the origin).
    theta_rad : float
        Saddle angle [rad].

    Returns
    -------
    ndarray (3,)
        k_loc [1/m].
    """
    r = np.asarray(position_m, float)
    h = 1e-3 * beam.wavelength_m
    steps = np.vstack([np.zeros(3), h * np.eye(3), -h * np.eye(3), 2 * h * np.eye(3), -2 * h * np.eye(3)])
    e = _complex_field(beam, r[None, :] + steps, theta_rad)
    intensity = float(np.sum(np.abs(e[0]) ** 2))
    # Richardson: (4 D(h) - D(2h)) / 3 removes the (k h)^2 / 6 error of the central difference
    gradient = (8.0 * (e[1:4] - e[4:7]) - (e[7:10] - e[10:13])) / (12.0 * h)
    return np.imag(gradient @ np.conj(e[0])) / intensity
