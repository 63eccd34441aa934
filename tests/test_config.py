import pytest

from saddlectl.config.loading import (
    apply_overrides,
    load_setup,
    parse_set_arguments,
    parse_yaml,
)
from saddlectl.config.units import to_si
from saddlectl.errors import ConfigError
from tests.conftest import MODELS

TABLE1 = MODELS / "paper_table1.yaml"


def test_table1_values_in_si():
    s = load_setup(TABLE1)
    assert s.particle.radius == pytest.approx(150e-9, rel=1e-12)
    assert s.particle.mass == pytest.approx(26e-18, rel=1e-12)
    assert s.particle.density is None
    assert s.laser.wavelength == pytest.approx(1550e-9, rel=1e-12)
    assert s.laser.power == pytest.approx(0.5, rel=1e-12)
    assert s.gas.pressure == pytest.approx(1000.0, rel=1e-12)  # 10 mbar
    assert [(m.p, m.l, m.complex_amplitude) for m in s.beam.modes] == [
        (0, 0, 1.0), (0, 2, 0.75), (0, -2, 0.75)]


def test_feedback_setup_has_detection():
    s = load_setup(MODELS / "paper_feedback.yaml")
    assert s.gas.pressure == pytest.approx(1e-3, rel=1e-12)  # 1e-5 mbar
    assert s.detection.efficiency.as_tuple() == pytest.approx((0.01, 0.01, 0.001))


@pytest.mark.parametrize(("value", "expected"), [
    ("150 nm", 150e-9), (1.5e-7, 1.5e-7), ("0.15 um", 150e-9), ("1.5e-4 mm", 150e-9)])
def test_lengths(value, expected):
    assert to_si(value, "[length]", "m", "k") == pytest.approx(expected, rel=1e-12)


def test_temperature_offset_units():
    assert to_si("20 degC", "[temperature]", "K", "t") == pytest.approx(293.15)


@pytest.mark.parametrize(("override", "match"), [
    ({"particle.radius": "-100 nm"}, r"^.*particle\.radius: got -1e-07 \(SI\), expected a value > 0"),
    ({"particle.radiuss": 1.0}, r"particle\.radiuss: unknown key; allowed keys here: .*radius"),
    ({"laser.power": "3 m"}, r"laser\.power: '3 m' has dimension \[length\], expected \[power\]"),
    ({"laser.power": "500"}, r"laser\.power: '500' has no units"),
    ({"laser.numerical_aperture": 1.0}, r"laser\.numerical_aperture: got 1 \(SI\), expected a value < 1"),
    ({"gas.pressure": "ten mbar"}, r"gas\.pressure: cannot parse 'ten mbar'"),
    ({"gas.species": "neon"}, r"gas\.species: got 'neon', expected one of"),
    ({"particle.density": "2200 kg/m^3"}, r"particle: give exactly one of mass or density"),
    ({"detection.efficiency": {"x": 1.5, "y": 0.1, "z": 0.1}},
     r"detection\.efficiency\.x: got 1\.5 \(SI\), expected a value <= 1"),
    ({"beam.modes.1.p": -1}, r"beam\.modes\.1\.p: got -1, expected a value >= 0"),
])
def test_bad_values_name_key_value_and_expectation(override, match):
    with pytest.raises(ConfigError, match=match) as info:
        load_setup(TABLE1, override)
    assert "\n" not in str(info.value)
    assert str(info.value).startswith(str(TABLE1))


def test_overrides_reach_nested_and_list_items():
    s = load_setup(TABLE1, {"particle.radius": "100 nm", "beam.modes.1.amplitude": 0.5})
    assert s.particle.radius == pytest.approx(100e-9)
    assert s.beam.modes[1].complex_amplitude == 0.5
    with pytest.raises(ConfigError, match=r"beam\.modes\.7: expected an index 0\.\.2"):
        apply_overrides({"beam": {"modes": [1, 2, 3]}}, {"beam.modes.7.p": 1})


def test_set_arguments_are_yaml_scalars():
    assert parse_set_arguments(["particle.radius=100 nm", "seed=3", "a.b='x'"]) == {
        "particle.radius": "100 nm", "seed": 3, "a.b": "x"}
    with pytest.raises(ConfigError, match="expected KEY=VALUE"):
        parse_set_arguments(["novalue"])


def test_bad_yaml_names_line():
    with pytest.raises(ConfigError, match=r"f\.yaml: line 3, column \d+: invalid YAML"):
        parse_yaml("a: 1\nb: [1, 2\nc: 3\n", "f.yaml")
    with pytest.raises(ConfigError, match="expected a mapping"):
        parse_yaml("- 1\n- 2\n", "f.yaml")


def test_setup_is_frozen():
    s = load_setup(TABLE1)
    with pytest.raises(Exception, match="frozen"):
        s.particle.radius = 1.0
