"""Validated, frozen description of a physical setup (pydantic).

Every physical value is stored in SI. YAML may give an SI number or a string with units, e.g.
``radius: 150 nm``; :func:`saddlectl.config.units.to_si` converts it and checks the dimension.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, model_validator

from saddlectl.config.units import to_si


def _quantity(dimension: str, si_unit: str):
    def convert(value):
        return to_si(value, dimension, si_unit, key=None)

    return BeforeValidator(convert)


Length = Annotated[float, _quantity("[length]", "m")]
Mass = Annotated[float, _quantity("[mass]", "kg")]
Density = Annotated[float, _quantity("[mass]/[length]**3", "kg/m^3")]
Power = Annotated[float, _quantity("[power]", "W")]
Pressure = Annotated[float, _quantity("[pressure]", "Pa")]
Temperature = Annotated[float, _quantity("[temperature]", "K")]
Frequency = Annotated[float, _quantity("1/[time]", "Hz")]
Fraction = Annotated[float, _quantity("[]", "dimensionless")]


class _Frozen(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Particle(_Frozen):
    """Dielectric sphere in the dipole (Rayleigh) regime."""

    material: str = "SiO2"
    radius: Length = Field(gt=0, description="sphere radius [m]")
    refractive_index: float = Field(gt=1.0, lt=10.0, description="real part of n at the wavelength")
    extinction_coefficient: float = Field(default=0.0, ge=0.0, description="imaginary part of n")
    mass: Mass | None = Field(default=None, gt=0, description="[kg]; give mass or density")
    density: Density | None = Field(default=None, gt=0, description="[kg/m^3]; give mass or density")

    @model_validator(mode="after")
    def _mass_or_density(self):
        if (self.mass is None) == (self.density is None):
            raise ValueError("give exactly one of mass or density")
        return self


class Laser(_Frozen):
    """Trapping laser. The focal waist defaults to w0 = wavelength / (pi NA)."""

    wavelength: Length = Field(gt=0, description="vacuum wavelength [m]")
    power: Power = Field(gt=0, description="total power in the beam [W]")
    numerical_aperture: float = Field(gt=0, lt=1, description="NA of the focusing lens")
    waist: Length | None = Field(default=None, gt=0, description="w0 [m], default lambda/(pi NA)")
    polarization: Literal["x", "y"] = Field(default="x", description="lab axis of the linear polarisation")


class Mode(_Frozen):
    """One Laguerre–Gauss component LG_{p,l} of the beam."""

    p: int = Field(ge=0, le=20, description="radial index")
    l: int = Field(ge=-20, le=20, description="azimuthal index (orbital angular momentum)")
    amplitude: float | tuple[float, float] = Field(
        description="complex amplitude: a real number or [real, imaginary]")
    frequency_shift: Frequency = Field(default=0.0, description="optical frequency shift [Hz]")

    @property
    def complex_amplitude(self) -> complex:
        """The amplitude as a complex number."""
        if isinstance(self.amplitude, tuple):
            return complex(*self.amplitude)
        return complex(self.amplitude)


def _default_modes() -> tuple[Mode, ...]:
    return (Mode(p=0, l=0, amplitude=1.0), Mode(p=0, l=2, amplitude=0.75),
            Mode(p=0, l=-2, amplitude=0.75))


class Beam(_Frozen):
    """Superposition of LG modes, normalised so that its intensity integrates to the laser power."""

    modes: tuple[Mode, ...] = Field(default_factory=_default_modes, min_length=1)

    @model_validator(mode="after")
    def _nonzero(self):
        if sum(abs(m.complex_amplitude) ** 2 for m in self.modes) == 0:
            raise ValueError("all mode amplitudes are zero")
        return self


class Gas(_Frozen):
    """Background gas providing damping and thermal noise."""

    species: Literal["air", "nitrogen", "helium", "argon"] = "air"
    pressure: Pressure = Field(gt=0, description="[Pa]")
    temperature: Temperature = Field(gt=0, description="[K]")


class AxisValues(_Frozen):
    """A value per lab axis."""

    x: Fraction
    y: Fraction
    z: Fraction

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.z)


class Efficiencies(AxisValues):
    """Detection efficiency per lab axis, in (0, 1]."""

    x: Fraction = Field(gt=0, le=1)
    y: Fraction = Field(gt=0, le=1)
    z: Fraction = Field(gt=0, le=1)


class Detection(_Frozen):
    """Lab-frame position detection (used by the simulator and by feedback design)."""

    efficiency: Efficiencies


class Forces(_Frozen):
    """Which forces the model includes."""

    scattering: bool = Field(default=True, description="scattering force from the Poynting vector")
    photon_recoil: bool = Field(default=False, description="photon-recoil force noise")


class Setup(_Frozen):
    """A complete physical setup: particle, laser, beam, gas, detection and force options."""

    name: str = "setup"
    description: str = ""
    particle: Particle
    laser: Laser
    beam: Beam = Field(default_factory=Beam)
    gas: Gas
    detection: Detection | None = None
    forces: Forces = Field(default_factory=Forces)
