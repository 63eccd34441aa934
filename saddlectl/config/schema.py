"""Validated, frozen description of a physical setup (pydantic).

Every physical value is stored in SI. YAML may give an SI number or a string with units, e.g.
``radius: 150 nm``; :func:`saddlectl.config.units.to_si` converts it and checks the dimension.
"""

from __future__ import annotations

import math
import warnings
from typing import Annotated, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, model_validator

from saddlectl.config.units import to_si
from saddlectl.errors import ConfigWarning

#: particle.radius above this fraction of the waist is refused (the field varies across the particle)
MAX_RADIUS_WAISTS = 0.5
#: size parameter 2 pi a / lambda above which the Rayleigh polarisability is only approximate (warning)
MAX_SIZE_PARAMETER = 1.0
#: laser.power above this is refused [W]
MAX_POWER_W = 100.0
#: laser.power above this gives a warning [W]
HIGH_POWER_W = 5.0


class SIUnit(str):
    """Marker in a field's metadata: the SI unit its validated value is stored in."""


def _quantity(dimension: str, si_unit: str):
    def convert(value):
        return to_si(value, dimension, si_unit, key=None)

    return BeforeValidator(convert)


Length = Annotated[float, _quantity("[length]", "m"), SIUnit("m")]
Mass = Annotated[float, _quantity("[mass]", "kg"), SIUnit("kg")]
Density = Annotated[float, _quantity("[mass]/[length]**3", "kg/m^3"), SIUnit("kg/m^3")]
Power = Annotated[float, _quantity("[power]", "W"), SIUnit("W")]
Pressure = Annotated[float, _quantity("[pressure]", "Pa"), SIUnit("Pa")]
Temperature = Annotated[float, _quantity("[temperature]", "K"), SIUnit("K")]
Frequency = Annotated[float, _quantity("1/[time]", "Hz"), SIUnit("Hz")]
Fraction = Annotated[float, _quantity("[]", "dimensionless"), SIUnit("1")]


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
    ellipticity: Fraction = Field(
        default=0.0, gt=-0.9, lt=0.9,
        description="lab-fixed ellipticity of the focal spot e = (w0x - w0y) / (w0x + w0y) at constant "
                    "area w0x w0y = w0^2 (whole beam stretched along the lab x axis for e > 0, y for "
                    "e < 0, as from a linear polarisation or astigmatism); 0 is the ideal round "
                    "focus. Used by the lab-frame Floquet analysis (saddlectl.stability.lab_frame)")

    @model_validator(mode="after")
    def _nonzero(self):
        if sum(abs(m.complex_amplitude) ** 2 for m in self.modes) == 0:
            raise ValueError("all mode amplitudes are zero")
        return self


class Modulation(_Frozen):
    """Periodic modulation of the rotation rate and of the power (lab-frame Floquet analysis).

    ``Omega(t) = Omega0 (1 + rotation_depth cos(2 pi rotation_frequency t))`` with Omega0 the mean
    rotation rate of the study, and ``P(t) = P (1 + power_depth cos(2 pi power_frequency t))``; both
    cosines start at t = 0 with the saddle at theta = 0. The defaults (depth 0) give the ideal trap.
    """

    rotation_depth: Fraction = Field(default=0.0, ge=0, lt=1,
                                     description="relative depth eps of the rotation-rate modulation")
    rotation_frequency: Frequency = Field(default=0.0, ge=0,
                                          description="cyclic frequency nu/2pi of that modulation [Hz]")
    power_depth: Fraction = Field(default=0.0, ge=0, lt=1,
                                  description="relative depth eta of the power modulation")
    power_frequency: Frequency = Field(default=0.0, ge=0,
                                       description="cyclic frequency of the power modulation [Hz]")

    @model_validator(mode="after")
    def _frequency_given(self):
        for what in ("rotation", "power"):
            if getattr(self, f"{what}_depth") > 0 and getattr(self, f"{what}_frequency") <= 0:
                raise ValueError(f"{what}_depth > 0 needs {what}_frequency > 0 Hz")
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
    modulation: Modulation = Field(default_factory=Modulation)

    @model_validator(mode="after")
    def _within_model_validity(self):
        """Refuse (or warn about) setups outside what the paraxial point-dipole model describes."""
        lam, na = self.laser.wavelength, self.laser.numerical_aperture
        limit = lam / (math.pi * na)
        waist = self.laser.waist if self.laser.waist is not None else limit
        if waist < limit * (1 - 1e-12):
            raise ValueError(f"laser.waist: got {waist:.4g} m, below the diffraction limit "
                             f"wavelength/(pi NA) = {limit:.4g} m of laser.numerical_aperture = {na:g}; "
                             "expected at least that (or omit laser.waist)")
        radius = self.particle.radius
        if radius > MAX_RADIUS_WAISTS * waist:
            raise ValueError(f"particle.radius: got {radius:.4g} m, more than {MAX_RADIUS_WAISTS:g} "
                             f"of the waist {waist:.4g} m; the point-dipole force model needs a "
                             "particle much smaller than the focus")
        size = 2 * math.pi * radius / lam
        if size > MAX_SIZE_PARAMETER:
            warnings.warn(f"particle.radius: size parameter 2 pi a / lambda = {size:.2f} > "
                          f"{MAX_SIZE_PARAMETER:g}; the dipole (Rayleigh) polarisability is only "
                          "approximate for this particle", ConfigWarning, stacklevel=2)
        power = self.laser.power
        if power > MAX_POWER_W:
            raise ValueError(f"laser.power: got {power:.4g} W, expected at most {MAX_POWER_W:g} W "
                             "(a levitation laser; absorption heating and nonlinear optics are not "
                             "modelled)")
        if power > HIGH_POWER_W:
            warnings.warn(f"laser.power: {power:.4g} W is above {HIGH_POWER_W:g} W; absorption "
                          "heating of the particle is not modelled", ConfigWarning, stacklevel=2)
        return self


def setup_value_unit(key: str) -> str:
    """SI unit of the numeric setup value at a dotted key, e.g. ``"gas.pressure"`` -> ``"Pa"``.

    Raises
    ------
    KeyError
        If the key does not name a numeric (float) setup value; the message lists what is allowed.
    """
    node: type[BaseModel] = Setup
    parts = key.split(".")
    for depth, part in enumerate(parts):
        fields = node.model_fields
        if part not in fields:
            raise KeyError(f"{'.'.join(parts[:depth + 1])}: unknown key; allowed keys here: "
                           f"{', '.join(sorted(fields))}")
        info = fields[part]
        annotation = info.annotation
        if depth < len(parts) - 1:
            if not (isinstance(annotation, type) and issubclass(annotation, BaseModel)):
                raise KeyError(f"{'.'.join(parts[:depth + 1])} is not a section with keys")
            node = annotation
            continue
        units = [m for m in info.metadata if isinstance(m, SIUnit)]
        args = getattr(annotation, "__args__", ()) or ()
        if units:
            return str(units[0])
        if annotation is float or (float in args and all(a in (float, type(None)) for a in args)):
            return "1"
        for arg in args:  # Optional[Length] etc.
            extra = [m for m in getattr(arg, "__metadata__", ()) if isinstance(m, SIUnit)]
            if extra:
                return str(extra[0])
        raise KeyError(f"{key}: not a numeric setup value")
    raise KeyError(f"{key}: not a numeric setup value")
