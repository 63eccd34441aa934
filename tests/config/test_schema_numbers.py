"""Numbers of a setup that escape the schema (issue 26, part 3), and numpy override values.

Every float of every section must be finite: the test walks the pydantic models of the setup, so a
float field added later is covered without being listed here. Values that parse but make no
physical sense (an amplitude of 1e200, a radius of 1e-300 m, ...) are refused with the bound.
"""

from __future__ import annotations

import math
import typing

import numpy as np
import pytest
from pydantic import BaseModel
from testkit import MODELS, STUDIES

from saddlectl import load_model
from saddlectl.cli import main
from saddlectl.config.loading import read_yaml, validate_setup
from saddlectl.config.schema import Setup
from saddlectl.errors import ConfigError
from saddlectl.studies import runner

TABLE1 = MODELS / "paper_table1.yaml"
QUICK = STUDIES / "quickstart.yaml"


def _base() -> dict:
    """The feedback setup with every optional section and value given (so each float is in use)."""
    data = read_yaml(MODELS / "paper_feedback.yaml")
    data["laser"]["waist"] = "1 um"
    data["modulation"] = {"rotation_depth": 0.1, "rotation_frequency": "1 kHz", "power_depth": 0.1,
                          "power_frequency": "1 kHz"}
    data["noise"] = {"relative_intensity": {"psd": 1e-10, "band": [1.0, 1e6]},
                     "rotation_phase": {"psd": 1e-12, "exponent": -1.0, "reference_frequency": 10.0},
                     "pointing": {"psd": 1e-24}}
    return data


def _float_kind(annotation) -> str | None:
    """"number", "pair" or "table" for an annotation holding floats (None for anything else)."""
    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    if annotation is float:
        return "number"
    if typing.get_origin(annotation) is tuple:
        if any(_float_kind(a) == "pair" for a in args):
            return "table"
        if args and all(a is float or typing.get_origin(a) is typing.Annotated for a in args):
            return "pair"
    if typing.get_origin(annotation) is typing.Annotated:
        return _float_kind(args[0])
    kinds = {_float_kind(a) for a in args} - {None}
    return "number" if "number" in kinds else (kinds.pop() if kinds else None)


def _section(annotation) -> tuple[type[BaseModel] | None, bool]:
    """The section model of an annotation and whether it is a list of sections (``beam.modes``)."""
    for arg in (annotation, *typing.get_args(annotation)):
        if isinstance(arg, type) and issubclass(arg, BaseModel):
            return arg, False
        if typing.get_origin(arg) is tuple:
            inner = typing.get_args(arg)
            if inner and isinstance(inner[0], type) and issubclass(inner[0], BaseModel):
                return inner[0], True
    return None, False


def float_fields(model: type[BaseModel] = Setup, prefix: str = ""):
    """(dotted key, kind) of every float-holding field of the setup schema."""
    for name, info in model.model_fields.items():
        section, listed = _section(info.annotation)
        if section is not None:
            yield from float_fields(section, f"{prefix}{name}.{'0.' if listed else ''}")
            continue
        kind = _float_kind(info.annotation)
        if kind is not None:
            yield f"{prefix}{name}", kind


FIELDS = list(float_fields())


def test_the_walk_finds_the_float_fields():
    keys = dict(FIELDS)
    # a sample of each kind, so that the walk itself cannot silently find nothing
    assert keys["beam.modes.0.amplitude"] == "number"
    assert keys["particle.extinction_coefficient"] == "number"
    assert keys["noise.relative_intensity.band"] == "pair"
    assert keys["noise.pointing.table"] == "table"
    assert {"gas.pressure", "laser.polarization", "detection.efficiency.z",
            "modulation.power_frequency", "beam.focusing.filling_factor"} <= set(keys)


@pytest.mark.parametrize(("key", "kind"), FIELDS, ids=[key for key, _ in FIELDS])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf], ids=["nan", "inf", "-inf"])
def test_every_float_of_the_setup_must_be_finite(key, kind, bad):
    overrides = {key: bad}
    if kind == "pair":
        overrides = {key: [1.0, bad]}
    elif kind == "table":  # a table replaces the section's psd
        section = key.rsplit(".", 1)[0]
        overrides = {f"{section}.psd": None, key: [[1.0, 1e-10], [10.0, bad], [100.0, 1e-10]]}
    with pytest.raises(ConfigError) as info:
        validate_setup(_base(), overrides, notify=False)
    message = str(info.value)
    assert "\n" not in message and len(message) < 400, message
    assert key.split(".")[-1] in message and key.split(".")[0] in message, message


@pytest.mark.parametrize(("value", "needle"), [
    (".nan", "got nan"), (".inf", "got inf"), ("1e200", "got 1e+200"), ("[1e200, 0]", "got 1e+200"),
])
def test_info_refuses_a_mode_amplitude_that_is_not_a_number(capsys, value, needle):
    code = main(["info", str(TABLE1), "--set", f"beam.modes.1.amplitude={value}"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert "beam.modes.1.amplitude: " + needle in err and "at most 1e+06" in err


@pytest.mark.parametrize(("override", "needle"), [
    ({"particle.extinction_coefficient": ".inf"}, "particle.extinction_coefficient: got inf"),
    ({"particle.extinction_coefficient": "20"}, "particle.extinction_coefficient: got 20 (SI), "
                                                "expected a value <= 10"),
    ({"particle.radius": "1e400 m"}, "particle.radius: got '1e400 m', expected a finite value"),
    ({"particle.radius": "1e400"}, "particle.radius: got inf"),
    ({"particle.radius": "1e-300 m"}, "particle.radius: got 1e-300 (SI), expected a value >= 1e-09"),
    ({"particle.radius": "1e-300 m", "particle.mass": "null"}, "particle.radius: got 1e-300 (SI)"),
    ({"particle.mass": "1e-300 kg"}, "particle.radius: 5.063e-102 m follows from mass 1e-300 kg"),
    ({"particle.density": "1e300"}, "particle.density: got 1e+300 (SI), expected a value <= 100000"),
    ({"laser.wavelength": "1e200"}, "laser.wavelength: got 1e+200 (SI), expected a value <= 0.001"),
    ({"laser.numerical_aperture": "1e-300"}, "laser.numerical_aperture: the waist 4.934e+293 m is "
                                             "more than 1000 wavelengths"),
    ({"gas.pressure": "1e-300"}, "gas.pressure: got 1e-300 (SI), expected a value >= 1e-15"),
    ({"gas.temperature": "1e200"}, "gas.temperature: got 1e+200 (SI), expected a value <= 10000"),
])
def test_info_refuses_numbers_beyond_the_physical_bounds(capsys, override, needle):
    args = [arg for key, value in override.items() for arg in ("--set", f"{key}={value}")]
    code = main(["info", str(TABLE1), *args])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert needle in err, err


def test_the_bounds_keep_the_shipped_setups_and_their_edges():
    for path in sorted(MODELS.glob("*.yaml")):
        load_model(path)
    # the edges themselves are admissible (a 1 nm sphere, 1e-15 Pa, a 10 k extinction)
    model = load_model(TABLE1, {"particle.radius": "1 nm", "particle.mass": None,
                                "gas.pressure": 1e-15, "particle.extinction_coefficient": 10})
    assert model.setup.particle.radius == 1e-9 and model.setup.gas.pressure == 1e-15


def test_a_nan_amplitude_through_a_study_is_refused_at_validation(capsys):
    with pytest.raises(ConfigError, match=r"beam\.modes\.0\.amplitude: got nan") as info:
        runner.prepare(QUICK, {"beam.modes.0.amplitude": math.nan})
    assert "no saddle" not in str(info.value)
    code = main(["validate", str(QUICK), "--set", "beam.modes.0.amplitude=.nan"])
    err = capsys.readouterr().err
    assert code == 2 and "beam.modes.0.amplitude: got nan" in err and "no saddle" not in err


def test_numpy_scalars_are_numbers_as_override_values():
    model = load_model(TABLE1, {"gas.pressure": np.float32(250.0), "particle.radius": np.int64(100) * 1e-9,
                                "particle.mass": None, "beam.modes.1.amplitude": np.array([0.5, 0.25])})
    assert model.setup.gas.pressure == 250.0
    assert model.setup.particle.radius == pytest.approx(1e-7, rel=1e-15)
    assert model.setup.beam.modes[1].amplitude == (0.5, 0.25)
    assert runner.prepare(QUICK, {"params.n_omega": np.int64(100)}).params.n_omega == 100
    with pytest.raises(ConfigError, match=r"laser\.numerical_aperture: got 2 \(SI\)") as info:
        load_model(TABLE1, {"laser.numerical_aperture": np.float32(2.0)})
    assert "np." not in str(info.value) and "float32" not in str(info.value)
    with pytest.raises(ConfigError, match=r"gas\.pressure: cannot parse 'ten'") as info:
        load_model(TABLE1, {"gas.pressure": np.str_("ten")})
    assert "np." not in str(info.value)
