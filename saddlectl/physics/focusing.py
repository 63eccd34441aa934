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

from saddlectl.physics.field import BeamSpec, beam_spec
from saddlectl.physics.vectorial_field import Lens, PlaneWaves, plane_waves

__all__ = ["FocusedBeam", "focused_beam", "is_vectorial", "lens_of"]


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
