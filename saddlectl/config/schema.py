"""Validated, frozen description of a physical setup (pydantic).

Every physical value is stored in SI. YAML may give an SI number or a string with units, e.g.
``radius: 150 nm``; :func:`saddlectl.config.units.to_si` converts it and checks the dimension.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Annotated, ClassVar, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, field_validator, model_validator

from saddlectl.config.materials import MATERIALS, Material, clausius_mossotti_factor, find_material
from saddlectl.config.units import to_si
from saddlectl.errors import ConfigWarning, show_key, show_value
from saddlectl.physics.particle import sphere_radius, sphere_volume

#: particle.radius above this fraction of the waist is refused (the field varies across the particle)
MAX_RADIUS_WAISTS = 0.5
#: size parameter 2 pi a / lambda above which the Rayleigh polarisability is only approximate (warning)
MAX_SIZE_PARAMETER = 1.0
#: three of particle.radius, mass and density must agree to this relative tolerance
SIZE_CONSISTENCY = 0.01
#: a density or a Clausius-Mossotti factor (n^2-1)/(n^2+2) this far from the material's gives a warning
MATERIAL_TOLERANCE = 0.10
#: laser.numerical_aperture above this with the paraxial model gives a warning (unless accepted)
PARAXIAL_MAX_NA = 0.5
#: laser.power above this is refused [W]
MAX_POWER_W = 100.0
#: laser.power above this gives a warning [W]
HIGH_POWER_W = 5.0
#: particle.radius outside these bounds is refused [m]: a sphere of a few atoms is no dielectric
#: continuum (and 1e-300 m would underflow its volume to 0); above 1 m the volume may overflow, and
#: half the waist (at most 1e3 wavelengths of at most 1 mm) is the tighter bound anyway
RADIUS_BOUNDS_M = (1e-9, 1.0)
#: particle.density outside these bounds is refused [kg/m^3]: every solid lies between (aerogels
#: excepted, ~10 kg/m^3; osmium, the densest, 22.6e3 kg/m^3)
DENSITY_BOUNDS_KG_M3 = (10.0, 1e5)
#: particle.extinction_coefficient above this is refused (k of metals in the infrared is < 10)
MAX_EXTINCTION = 10.0
#: |beam.modes.*.amplitude| above this is refused (the modes are normalised to laser.power, so only
#: ratios matter; a larger one would overflow the normalisation)
MAX_AMPLITUDE = 1e6
#: laser.wavelength outside these bounds is refused [m]: the vacuum ultraviolet to the far infrared
WAVELENGTH_BOUNDS_M = (100e-9, 1e-3)
#: the focal waist (given, or wavelength / (pi NA)) above this many wavelengths is refused
MAX_WAIST_WAVELENGTHS = 1e3
#: gas.pressure outside these bounds is refused [Pa]: 1e-15 Pa is far below any vacuum reached
#: (below it the mean free path overflows), 1e7 Pa is 100 bar
PRESSURE_BOUNDS_PA = (1e-15, 1e7)
#: gas.temperature outside these bounds is refused [K]
TEMPERATURE_BOUNDS_K = (1e-3, 1e4)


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
#: one-sided PSDs per Hz of the technical-noise sources (pint: rad is dimensionless, 1/Hz is [time])
RelativeIntensityPSD = Annotated[float, _quantity("[time]", "1/Hz"), SIUnit("1/Hz")]
PhasePSD = Annotated[float, _quantity("[time]", "rad^2/Hz"), SIUnit("rad^2/Hz")]
PositionPSD = Annotated[float, _quantity("[length]**2*[time]", "m^2/Hz"), SIUnit("m^2/Hz")]


class _Frozen(BaseModel):
    """Frozen, unknown keys refused, and every float finite (NaN and infinities are refused)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


#: the size keys of a particle with their dimension and SI unit
SIZE_KEYS = {"radius": ("[length]", "m"), "mass": ("[mass]", "kg"),
              "density": ("[mass]/[length]**3", "kg/m^3")}


class Particle(_Frozen):
    """Dielectric sphere in the dipole (Rayleigh) regime.

    Give two of ``radius``, ``mass`` and ``density``; the third follows (all three only if they
    agree to within :data:`SIZE_CONSISTENCY`; the model uses the radius and the mass). With
    ``radius`` or ``mass`` alone the density is the material's (:mod:`saddlectl.config.materials`).
    Validated, all three hold numbers (SI); the refractive index is filled in by :class:`Setup`
    from the material at the laser wavelength when it is not given.
    """

    material: str = Field(default="SiO2", description="a material of saddlectl.config.materials, or "
                          "any name when refractive_index and mass or density are given")
    radius: Length | None = Field(
        default=None, ge=RADIUS_BOUNDS_M[0], le=RADIUS_BOUNDS_M[1],
        description="sphere radius [m]; any two of radius, mass, density (the third follows); at "
                    "most half the waist")
    refractive_index: float | None = Field(
        default=None, gt=1.0, lt=10.0,
        description="real part of n at the wavelength; default: the material's n(laser.wavelength)")
    extinction_coefficient: float = Field(default=0.0, ge=0.0, le=MAX_EXTINCTION,
                                          description="imaginary part of n")
    polarizability: Literal["corrected_dipole", "mie_dipole"] = Field(
        default="corrected_dipole",
        description="corrected_dipole: Clausius-Mossotti with the radiative and depolarisation "
                    "corrections (the paper's); mie_dipole: the exact dipole term 6 pi eps0 i a_1 / "
                    "k^3 of the Mie series (saddlectl.physics.particle)")
    mass: Mass | None = Field(
        default=None, gt=0, description="[kg]; any two of radius, mass, density (the third follows)")
    density: Density | None = Field(default=None, ge=DENSITY_BOUNDS_KG_M3[0],
                                    le=DENSITY_BOUNDS_KG_M3[1],
                                    description="[kg/m^3]; any two of radius, mass, density (the "
                                                "third follows); default: the material's")

    @model_validator(mode="before")
    @classmethod
    def _size(cls, data):
        """Fill in the one of radius, mass and density that follows from the other two."""
        if not isinstance(data, dict):
            return data
        given, valid = {}, True
        for key, (dimension, unit) in SIZE_KEYS.items():
            if data.get(key) is None:
                continue
            try:
                given[key] = to_si(data[key], dimension, unit, key=None)
            except ValueError:
                valid = False  # the field's own validation names the key and the value
            else:
                valid = valid and size_within_bounds(key, given[key])
        if not valid:
            return {**data, **given}  # the field's own bounds name the key and the value
        name = str(data.get("material", "SiO2"))
        resolved = resolve_size(given, find_material(name), name)
        for key in ("radius", "density"):
            if key not in given and not size_within_bounds(key, resolved[key]):
                low, high = _SIZE_BOUNDS[key]
                unit = SIZE_KEYS[key][1]
                basis = ", ".join(f"{k} {v:.4g} {SIZE_KEYS[k][1]}" for k, v in given.items())
                bounds = f"at least {low:g}" if high == math.inf else f"{low:g} to {high:g}"
                raise ValueError(f"{key}: {resolved[key]:.4g} {unit} follows from {basis}"
                                 + ("" if len(given) > 1 else " and the material's density")
                                 + f"; expected {bounds} {unit}")
        return {**data, **resolved}


#: (lowest, highest) of a particle's radius [m], mass [kg] and density [kg/m^3]
_SIZE_BOUNDS = {"radius": RADIUS_BOUNDS_M, "mass": (0.0, math.inf),
                "density": DENSITY_BOUNDS_KG_M3}


def size_within_bounds(key: str, value: float) -> bool:
    """Whether a particle's ``radius`` [m], ``mass`` [kg] or ``density`` [kg/m^3] is within the
    bounds of the schema (:data:`RADIUS_BOUNDS_M`, :data:`DENSITY_BOUNDS_KG_M3`, a mass > 0), so
    that the size relations of :func:`resolve_size` may use it."""
    low, high = _SIZE_BOUNDS[key]
    return value > 0 and low <= value <= high


def resolve_size(given: dict[str, float], material: Material | None, material_name: str
                 ) -> dict[str, float]:
    """Radius [m], mass [kg] and density [kg/m^3] of a sphere from the ones ``given`` (SI).

    Two give the third; one of radius and mass takes the density of ``material``; three must agree
    to within :data:`SIZE_CONSISTENCY` and are kept as given (a validated setup validates to itself).

    Raises
    ------
    ValueError
        One line naming the keys: three that disagree, too few, or a material without data.
    """
    radius, mass, density = (given.get(k) for k in ("radius", "mass", "density"))
    if len(given) == 3:
        implied = mass / sphere_volume(radius)
        if abs(implied / density - 1) > SIZE_CONSISTENCY:
            raise ValueError(f"radius, mass and density disagree: radius {radius:.4g} m and mass "
                             f"{mass:.4g} kg give {implied:.4g} kg/m^3, density is {density:.4g} "
                             f"kg/m^3; give two of them (e.g. mass: null)")
        return dict(given)
    if density is None and len(given) == 1:
        if material is None:
            raise ValueError(f"density: material {show_value(material_name)} has no default density (known "
                             f"materials: {', '.join(MATERIALS)}); give particle.density or two of "
                             "particle.radius, particle.mass")
        density = material.density_kg_m3
    if radius is not None and density is not None:
        return {"radius": radius, "mass": density * sphere_volume(radius), "density": density}
    if mass is not None and density is not None:
        return {"radius": sphere_radius(mass / density), "mass": mass, "density": density}
    if radius is not None and mass is not None:
        return {"radius": radius, "mass": mass, "density": mass / sphere_volume(radius)}
    raise ValueError("radius: the particle has no size; expected particle.radius or particle.mass "
                     "(with particle.density or the material's), or both")


def _polarization(value):
    if isinstance(value, str) and value.strip() in ("x", "y", "circular"):
        return value.strip()
    if isinstance(value, bool):
        raise ValueError(f"got {show_value(value)}, expected 'x', 'y', 'circular' or an angle")
    try:
        return to_si(value, "[]", "rad", key=None)
    except ValueError as exc:
        raise ValueError(f"got {show_value(value)}, expected 'x', 'y', 'circular' or an angle of the linear "
                         f"polarisation from x (a number in rad or e.g. '45 deg'): {exc}") from None


#: a linear polarisation along lab x or y, circular, or linear at an angle from x [rad]
Polarization = Annotated[Literal["x", "y", "circular"] | float, BeforeValidator(_polarization)]


class Laser(_Frozen):
    """Trapping laser. The focal waist defaults to w0 = wavelength / (pi NA)."""

    wavelength: Length = Field(ge=WAVELENGTH_BOUNDS_M[0], le=WAVELENGTH_BOUNDS_M[1],
                               description="vacuum wavelength [m]")
    power: Power = Field(gt=0, description="total power in the beam [W]")
    numerical_aperture: float = Field(gt=0, lt=1, description="NA of the focusing lens")
    waist: Length | None = Field(default=None, gt=0, description="w0 [m], default lambda/(pi NA)")
    polarization: Polarization = Field(
        default="x", description="polarisation of the pupil field: 'x', 'y' (linear along a lab axis), "
                                 "'circular', or the angle of a linear polarisation from x [rad] "
                                 "(e.g. '45 deg')")


def _amplitude(value):
    """A mode amplitude: a finite real number or [real, imaginary], at most MAX_AMPLITUDE each."""
    pair = isinstance(value, list | tuple)
    parts = tuple(value) if pair else (value,)
    if (pair and len(parts) != 2) or any(isinstance(v, bool) or not isinstance(v, int | float)
                                       for v in parts):
        raise ValueError(f"got {value!r}, expected a real number or [real, imaginary]")
    for part in parts:
        if not (math.isfinite(part) and abs(part) <= MAX_AMPLITUDE):
            raise ValueError(f"got {part:g}, expected a finite amplitude of size at most "
                             f"{MAX_AMPLITUDE:g} (only ratios matter: the modes are normalised "
                             "to laser.power)")
    return tuple(float(v) for v in parts) if pair else float(value)


class Mode(_Frozen):
    """One Laguerre–Gauss component LG_{p,l} of the beam."""

    p: int = Field(ge=0, le=20, description="radial index")
    l: int = Field(ge=-20, le=20, description="azimuthal index (orbital angular momentum)")
    amplitude: Annotated[float | tuple[float, float], BeforeValidator(_amplitude)] = Field(
        description=f"complex amplitude: a real number or [real, imaginary], finite, each part "
                    f"at most {MAX_AMPLITUDE:g} in size (only ratios matter)")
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


class Focusing(_Frozen):
    """How the beam is focused: the paraxial LG model (the paper's) or a vectorial lens.

    ``vectorial``: Richards–Wolf focusing by an aplanatic lens of ``laser.numerical_aperture`` of
    the pupil field (the LG modes with one common pupil waist w_p = filling_factor f NA), with the
    polarisation ``laser.polarization``; ``laser.power`` is the power reaching the focus.
    """

    model: Literal["paraxial", "vectorial"] = Field(default="paraxial",
                                                    description="paraxial LG modes or a vectorial lens")
    filling_factor: float = Field(default=1.0, gt=0, le=10.0, allow_inf_nan=False,
                                  description="f0 = w_pupil / (f NA), vectorial model only")
    aperture: bool = Field(default=True, description="clip at laser.numerical_aperture (False: an "
                                                     "unclipped high-NA lens), vectorial model only")
    paraxial_max_na: float = Field(
        default=PARAXIAL_MAX_NA, gt=0, lt=1,
        description="largest laser.numerical_aperture used with the paraxial model without a warning "
                    f"(default {PARAXIAL_MAX_NA:g}, the paraxial model's range); a setup that uses "
                    "the paraxial model beyond it on purpose (the paper's, at NA 0.6) says so here")


class Beam(_Frozen):
    """Superposition of LG modes, normalised so that its intensity integrates to the laser power."""

    modes: tuple[Mode, ...] = Field(default_factory=_default_modes, min_length=1)
    focusing: Focusing = Field(default_factory=Focusing)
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
    pressure: Pressure = Field(ge=PRESSURE_BOUNDS_PA[0], le=PRESSURE_BOUNDS_PA[1],
                               description="[Pa]")
    temperature: Temperature = Field(ge=TEMPERATURE_BOUNDS_K[0], le=TEMPERATURE_BOUNDS_K[1],
                                     description="[K]")


class AxisValues(_Frozen):
    """A value per lab axis."""

    x: Fraction
    y: Fraction
    z: Fraction

    def as_tuple(self) -> tuple[float, float, float]:
        """The values as ``(x, y, z)``."""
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


#: a power law's exponent is limited to what sums of Lorentzians and of their high-pass complements
#: represent (saddlectl.physics.technical_noise.process_model)
MAX_NOISE_EXPONENT = 2.0
#: at least this many rows in a noise table
MIN_TABLE_ROWS = 2


def _read_table(path: str) -> tuple[tuple[float, float], ...]:
    """Rows (frequency [Hz], PSD) of a two-column CSV file; an optional header line is skipped."""
    file = Path(path).expanduser()
    shown = repr(str(file if file.is_absolute() else Path.cwd() / file))
    try:
        text = file.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"file {shown} is not UTF-8 text; expected a CSV file of two columns "
                         "(frequency [Hz], PSD)") from None
    except OSError as exc:
        raise ValueError(f"cannot read file {shown} ({exc.strerror}); expected a CSV file of two "
                         "columns (frequency [Hz], PSD); a relative path in a setup file is relative "
                         "to that file's folder, on the command line to the current folder") from None
    rows, labels, header_allowed = [], [], True
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.split("#")[0].strip()
        if not line:
            continue
        cells = [c.strip() for c in line.replace(";", ",").split(",")] if "," in line or ";" in line \
            else line.split()
        try:
            values = tuple(float(c) for c in cells)
        except ValueError:
            if header_allowed:  # one header line before the first row
                header_allowed = False
                continue
            raise ValueError(f"file {shown}, line {number}: got {show_value(line)}, expected two numbers "
                             "(frequency [Hz], PSD) separated by a comma or spaces") from None
        header_allowed = False
        if len(values) != 2:
            raise ValueError(f"file {shown}, line {number}: got {len(values)} columns, expected two "
                             "(frequency [Hz], PSD)")
        rows.append(values)
        labels.append(f"file {shown}, line {number}")
    _check_table(rows, labels, f"file {shown}: ")
    return tuple(rows)


def _check_table(rows, labels, source: str) -> None:
    """Refuse tables that are not a sampled one-sided PSD (``labels`` name each row, ``source`` the table)."""
    if len(rows) < MIN_TABLE_ROWS:
        raise ValueError(f"{source}got {len(rows)} row{'s' if len(rows) != 1 else ''}, expected at "
                         f"least {MIN_TABLE_ROWS} rows of (frequency [Hz], PSD)")
    for i, ((f, s), label) in enumerate(zip(rows, labels, strict=True)):
        if not (math.isfinite(f) and f > 0):
            raise ValueError(f"{label}: got frequency {f:g} Hz, expected a finite frequency > 0 Hz")
        if not (math.isfinite(s) and s >= 0):
            raise ValueError(f"{label}: got PSD {s:g}, expected a finite value >= 0")
        if i and f <= rows[i - 1][0]:
            raise ValueError(f"{label}: got frequency {f:g} Hz after {rows[i - 1][0]:g} Hz, expected "
                             "strictly increasing frequencies")
    if not any(s > 0 for _, s in rows):
        raise ValueError(f"{source}every PSD value is 0; expected some > 0 (or omit the section)")


class NoiseSpectrum(_Frozen):
    """One-sided PSD S(f) [unit/Hz] of one technical-noise source, for f >= 0.

    Either a power law ``S(f) = psd (f / reference_frequency)^exponent`` (white for exponent 0) or a
    ``table``; zero outside ``band`` if given. A table is a CSV file of two columns, frequency [Hz]
    and PSD in the section's SI unit (one optional header line, ``#`` comments), or the list of
    rows itself; it is read when the setup is validated and the validated setup holds its rows
    (nothing downstream reads files). The PSD is interpolated linearly in log f - log S between
    rows (linearly in f on an interval that ends on a zero row) and is zero outside the table's
    frequency range. A relative path is relative to the setup file's folder
    (:func:`saddlectl.config.loading.load_setup`) and, for a path given with ``--set`` or a setup
    validated from a mapping, to the current folder.
    """

    #: SI unit of the PSD values (the subclasses set it; ``psd`` carries it in its annotation)
    psd_unit: ClassVar[str] = "1/Hz"

    psd: float | None = Field(default=None, ge=0, description="white level, or the level at "
                              "reference_frequency of a power law [unit/Hz]; give psd or table")
    exponent: float = Field(default=0.0, ge=-MAX_NOISE_EXPONENT, le=MAX_NOISE_EXPONENT,
                            allow_inf_nan=False, description="power-law exponent of S(f) (0: white)")
    reference_frequency: Frequency = Field(default=1.0, gt=0,
                                           description="frequency at which S = psd [Hz]")
    band: tuple[Frequency, Frequency] | None = Field(
        default=None, description="[f_low, f_high] [Hz]; S(f) = 0 outside")
    table: tuple[tuple[float, float], ...] | None = Field(
        default=None, description="CSV path or rows (frequency [Hz], PSD [unit/Hz]); give psd or table")

    @field_validator("table", mode="before")
    @classmethod
    def _load_table(cls, value):
        if value is None:
            return None
        if isinstance(value, str | Path):
            return _read_table(str(value))
        if not isinstance(value, list | tuple):
            raise ValueError(f"got {show_value(value)}, expected the path of a CSV file of two columns "
                             "(frequency [Hz], PSD) or a list of [frequency, PSD] rows")
        rows = []
        for i, row in enumerate(value):
            try:
                f, s = (float(v) for v in row)
            except (TypeError, ValueError):
                raise ValueError(f"row {i}: got {show_value(row)}, expected [frequency [Hz], PSD] "
                                 "(two numbers)") from None
            rows.append((f, s))
        _check_table(rows, [f"row {i}" for i in range(len(rows))], "")
        return tuple(rows)

    @model_validator(mode="after")
    def _one_description(self):
        if (self.psd is None) == (self.table is None):
            found = "both" if self.psd is not None else "neither"
            raise ValueError(f"got {found} of psd and table, expected exactly one: psd (e.g. "
                             f"'1e-8 {self.psd_unit}', with optional exponent and reference_frequency) "
                             f"or table (a CSV file of frequency [Hz], PSD [{self.psd_unit}])")
        if self.table is not None and (self.exponent != 0.0 or self.reference_frequency != 1.0):
            raise ValueError(f"exponent: got {self.exponent:g} with reference_frequency "
                             f"{self.reference_frequency:g} Hz and a table; expected the defaults "
                             "(0 and 1 Hz): exponent and reference_frequency describe psd, not a table")
        if self.band is not None:
            low, high = self.band
            if not 0 < low < high:
                raise ValueError(f"band: got [{low:g}, {high:g}] Hz, expected 0 < f_low < f_high")
        return self


class RelativeIntensityNoise(NoiseSpectrum):
    """Relative intensity noise dP/P of the trapping laser: one-sided PSD [1/Hz]."""

    psd_unit: ClassVar[str] = "1/Hz"
    psd: RelativeIntensityPSD | None = Field(
        default=None, ge=0, description="white level or level at reference_frequency [1/Hz]")


class RotationPhaseNoise(NoiseSpectrum):
    """Phase noise of the rotation angle theta: one-sided PSD [rad^2/Hz]."""

    psd_unit: ClassVar[str] = "rad^2/Hz"
    psd: PhasePSD | None = Field(
        default=None, ge=0, description="white level or level at reference_frequency [rad^2/Hz]")


class PointingNoise(NoiseSpectrum):
    """Transverse beam-pointing noise: one-sided PSD [m^2/Hz] of each listed lab axis.

    Each axis in ``axes`` gets an independent process with this PSD.
    """

    psd_unit: ClassVar[str] = "m^2/Hz"
    psd: PositionPSD | None = Field(
        default=None, ge=0, description="white level or level at reference_frequency [m^2/Hz] per axis")
    axes: tuple[Literal["x", "y"], ...] = Field(default=("x", "y"), min_length=1, max_length=2,
                                                description="lab axes that jitter")

    @field_validator("axes")
    @classmethod
    def _distinct(cls, axes):
        if len(set(axes)) != len(axes):
            raise ValueError(f"got {list(axes)}, expected distinct axes among x, y")
        return axes


class Noise(_Frozen):
    """Technical noise of the setup; every source is absent unless its section is given."""

    relative_intensity: RelativeIntensityNoise | None = Field(
        default=None, description="relative intensity noise dP/P, one-sided PSD [1/Hz]")
    rotation_phase: RotationPhaseNoise | None = Field(
        default=None, description="phase noise of the rotation angle theta, one-sided PSD [rad^2/Hz]")
    pointing: PointingNoise | None = Field(
        default=None, description="transverse beam position per axis, one-sided PSD [m^2/Hz]")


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
    noise: Noise = Field(default_factory=Noise)

    @model_validator(mode="before")
    @classmethod
    def _material_index(cls, data):
        """Give the particle its material's refractive index at the laser wavelength if it has none."""
        if not isinstance(data, dict):
            return data
        particle, laser = data.get("particle"), data.get("laser")
        if isinstance(particle, Particle):
            particle = particle.model_dump(exclude_unset=True)
        if not isinstance(particle, dict) or particle.get("refractive_index") is not None:
            return data
        material = find_material(str(particle.get("material", "SiO2")))
        try:
            wavelength = to_si(laser.get("wavelength"), "[length]", "m") if isinstance(laser, dict) \
                else laser.wavelength
        except (ValueError, AttributeError):
            return data  # laser.wavelength's own validation names the problem
        if material is None or not WAVELENGTH_BOUNDS_M[0] <= wavelength <= WAVELENGTH_BOUNDS_M[1]:
            return data  # _within_model_validity names the missing index, the field a bad wavelength
        if not material.in_range(wavelength):
            warnings.warn(f"particle.refractive_index: laser.wavelength {wavelength:.4g} m is outside "
                          f"the {material.describe_range()} of the {material.name} dispersion "
                          f"({material.source}); its n = {material.refractive_index(wavelength):.4f} "
                          "is extrapolated; give particle.refractive_index", ConfigWarning,
                          stacklevel=2)
        index = material.refractive_index(wavelength)
        return {**data, "particle": {**particle, "refractive_index": index}}

    @model_validator(mode="after")
    def _within_model_validity(self):
        """Refuse (or warn about) setups outside what the paraxial point-dipole model describes."""
        _check_material(self.particle, self.laser.wavelength)
        _check_focusing(self)
        lam, na = self.laser.wavelength, self.laser.numerical_aperture
        limit = lam / (math.pi * na)
        waist = self.laser.waist if self.laser.waist is not None else limit
        if waist < limit * (1 - 1e-12):
            raise ValueError(f"laser.waist: got {waist:.4g} m, below the diffraction limit "
                             f"wavelength/(pi NA) = {limit:.4g} m of laser.numerical_aperture = {na:g}; "
                             "expected at least that (or omit laser.waist)")
        if waist > MAX_WAIST_WAVELENGTHS * lam:
            key = "laser.waist" if self.laser.waist is not None else "laser.numerical_aperture"
            raise ValueError(f"{key}: the waist {waist:.4g} m is more than {MAX_WAIST_WAVELENGTHS:g} "
                             f"wavelengths ({lam:.4g} m); expected a focused beam (NA >= "
                             f"{1 / (math.pi * MAX_WAIST_WAVELENGTHS):.2g})")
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


def _check_material(particle: Particle, wavelength_m: float) -> None:
    """Refuse a particle without an index; warn where density or index stray from the material."""
    material = find_material(particle.material)
    if particle.refractive_index is None:
        raise ValueError(f"particle.refractive_index: material {show_value(particle.material)} has no "
                         f"dispersion data (known materials: {', '.join(MATERIALS)}); give "
                         "particle.refractive_index at laser.wavelength")
    if material is None:
        return
    ratio = particle.density / material.density_kg_m3
    if abs(ratio - 1) > MATERIAL_TOLERANCE:
        warnings.warn(f"particle.density: {particle.density:.4g} kg/m^3 (particle.radius "
                      f"{particle.radius:.4g} m, particle.mass {particle.mass:.4g} kg) is "
                      f"{abs(ratio - 1):.0%} {'above' if ratio > 1 else 'below'} the "
                      f"{material.name} density {material.density_kg_m3:g} kg/m^3; check "
                      "particle.material, particle.radius, particle.mass and particle.density",
                      ConfigWarning, stacklevel=3)
    if not material.in_range(wavelength_m):
        return  # an index outside the dispersion's range is the user's
    reference = material.refractive_index(wavelength_m)
    factor = clausius_mossotti_factor(particle.refractive_index) / clausius_mossotti_factor(reference)
    if abs(factor - 1) > MATERIAL_TOLERANCE:
        warnings.warn(f"particle.refractive_index: {particle.refractive_index:.4f} gives a "
                      f"polarisability (n^2-1)/(n^2+2) {abs(factor - 1):.0%} "
                      f"{'above' if factor > 1 else 'below'} that of {material.name} at "
                      f"laser.wavelength {wavelength_m:.4g} m (n = {reference:.4f}); check "
                      "particle.material and particle.refractive_index", ConfigWarning, stacklevel=3)


def _check_focusing(setup: Setup) -> None:
    """Warn when the paraxial model is used beyond its numerical aperture."""
    na, focusing = setup.laser.numerical_aperture, setup.beam.focusing
    if focusing.model == "paraxial" and na > focusing.paraxial_max_na:
        warnings.warn(f"laser.numerical_aperture {na:g} with beam.focusing.model: paraxial: the "
                      f"paraxial LG focus is only valid for NA <= {PARAXIAL_MAX_NA:g}"
                      + (f" (this setup accepts {focusing.paraxial_max_na:g})"
                         if focusing.paraxial_max_na != PARAXIAL_MAX_NA else "")
                      + "; use beam.focusing.model: vectorial", ConfigWarning, stacklevel=3)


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
            raise KeyError(f"{show_key('.'.join(parts[:depth + 1]))}: unknown key; allowed keys here: "
                           f"{', '.join(sorted(fields))}")
        info = fields[part]
        annotation = info.annotation
        if depth < len(parts) - 1:
            section = _section_model(annotation)
            if section is None:
                raise KeyError(f"{'.'.join(parts[:depth + 1])} is not a section with keys")
            node = section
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


def _section_model(annotation) -> type[BaseModel] | None:
    """The pydantic model of a section annotation ``X`` or ``X | None`` (None if not a section)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    args = [a for a in getattr(annotation, "__args__", ()) or () if a is not type(None)]
    if len(args) == 1 and isinstance(args[0], type) and issubclass(args[0], BaseModel):
        return args[0]
    return None
