import math
import warnings

import pytest
from testkit import MODELS, ROOT

from saddlectl.config.loading import (
    MAX_YAML_DEPTH,
    MAX_YAML_VALUES,
    apply_overrides,
    load_setup,
    parse_set_arguments,
    parse_yaml,
    read_yaml,
    validate,
    validate_setup,
)
from saddlectl.config.schema import Setup
from saddlectl.config.units import MAX_QUANTITY_CHARS, to_si
from saddlectl.errors import MAX_SHOWN_CHARS, ConfigError, ConfigWarning, show_value

TABLE1 = MODELS / "paper_table1.yaml"


def test_table1_values_in_si():
    s = load_setup(TABLE1)
    assert s.particle.radius == pytest.approx(150e-9, rel=1e-12)
    assert s.particle.mass == pytest.approx(26e-18, rel=1e-12)
    assert s.particle.density == pytest.approx(26e-18 / (4 / 3 * math.pi * 150e-9**3), rel=1e-12)
    assert s.particle.refractive_index == 1.4204  # given: kept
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
    ({"particle.radius": "-100 nm"}, r"^.*particle\.radius: got -1e-07 \(SI\), expected a value >= 1e-09"),
    ({"particle.radiuss": 1.0}, r"particle\.radiuss: unknown key; allowed keys here: .*radius"),
    ({"laser.power": "3 m"}, r"laser\.power: '3 m' has dimension \[length\], expected \[power\]"),
    ({"laser.power": "500"}, r"laser\.power: '500' has no units"),
    ({"laser.numerical_aperture": 1.0}, r"laser\.numerical_aperture: got 1 \(SI\), expected a value < 1"),
    ({"gas.pressure": "ten mbar"}, r"gas\.pressure: cannot parse 'ten mbar'"),
    ({"gas.species": "neon"}, r"gas\.species: got 'neon', expected one of"),
    ({"particle.density": "2200 kg/m^3", "particle.mass": "26 fg", "particle.radius": "150 nm"},
     r"particle: radius, mass and density disagree: .*give two of them"),
    ({"particle.material": "gold", "particle.refractive_index": None},
     r"particle\.refractive_index: material 'gold' has no dispersion data \(known materials: SiO2, "
     r"fused_silica, diamond"),
    ({"particle.material": "gold", "particle.mass": None},
     r"particle\.density: material 'gold' has no default density"),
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
    with pytest.warns(ConfigWarning, match=r"^particle\.mass follows: "):  # the mass follows the radius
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


def laughs(levels: int, width: int = 10) -> str:
    """A "billion laughs" text: each level a list of ``width`` aliases of the level below."""
    lines = ['l0: &l0 "lol"']
    lines += [f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * width)}]" for i in range(1, levels + 1)]
    return "\n".join(lines) + f"\nname: *l{levels}\n"


def test_alias_expansion_is_bounded():
    text = laughs(9)  # 10**9 strings from 600 bytes
    assert len(text) < 1000
    with pytest.raises(ConfigError, match=rf"^laughs\.yaml: line \d+, column \d+: more than "
                                          rf"{MAX_YAML_VALUES} values \(an alias counts"):
        parse_yaml(text, "laughs.yaml")
    # the bound counts what the aliases stand for: 1000 values behind one anchor, used 90 or 110 times
    base = "base: &b [" + ", ".join(["0"] * 999) + "]\n"
    assert len(parse_yaml(base + "uses: [" + ", ".join(["*b"] * 90) + "]\n")["uses"]) == 90
    with pytest.raises(ConfigError, match="more than"):
        parse_yaml(base + "uses: [" + ", ".join(["*b"] * 110) + "]\n")


def test_ordinary_aliases_still_load():
    data = parse_yaml("base: &b {p: 0, l: 1}\nmodes: [*b, *b, {p: 1, l: -1}]\n")
    assert data["modes"] == [{"p": 0, "l": 1}, {"p": 0, "l": 1}, {"p": 1, "l": -1}]


@pytest.mark.parametrize("text", [
    "name: " + "[" * 5000 + "]" * 5000 + "\n",
    "name: " + "{a: " * 5000 + "1" + "}" * 5000 + "\n",
    "".join(" " * i + "a:\n" for i in range(MAX_YAML_DEPTH + 5)) + " " * (MAX_YAML_DEPTH + 5) + "b: 1\n",
])
def test_deep_nesting_is_refused_on_one_line(text):
    with pytest.raises(ConfigError, match=rf"^deep\.yaml: line \d+, column \d+: lists and mappings "
                                          rf"nested more than {MAX_YAML_DEPTH} deep"):
        parse_yaml(text, "deep.yaml")
    # the bound itself: the top mapping is level 1, so MAX_YAML_DEPTH - 1 brackets below it load
    expected: list = []
    for _ in range(MAX_YAML_DEPTH - 2):
        expected = [expected]
    k = MAX_YAML_DEPTH - 1
    assert parse_yaml("name: " + "[" * k + "]" * k)["name"] == expected
    with pytest.raises(ConfigError, match="nested more than"):
        parse_yaml("name: " + "[" * (k + 1) + "]" * (k + 1))


@pytest.mark.parametrize(("text", "found"), [
    ("? [a, b]\n: 1\n", "got a list as a mapping key (['a', 'b'])"),
    ("x: 1\n? {a: 1}\n: 2\n", "got a dict as a mapping key ({'a': 1})"),
    ("a: &x [1, *x]\n", "a recursive alias"),
    ("r: " + "1" * 5000 + "\n", "an integer of 5000 characters"),
])
def test_keys_and_aliases_python_cannot_hold_are_refused(text, found):
    with pytest.raises(ConfigError) as info:
        parse_yaml(text, "f.yaml")
    message = str(info.value)
    assert message.startswith("f.yaml: line ") and found in message and "\n" not in message


def test_shipped_files_stay_within_the_bounds():
    files = sorted((ROOT / "models").glob("*.yaml")) + sorted((ROOT / "studies").glob("*.yaml")) \
        + sorted((ROOT / "examples").rglob("*.yaml"))
    assert len(files) > 20
    for path in files:
        assert isinstance(read_yaml(path), dict), path


@pytest.mark.parametrize(("value", "size"), [
    ("a" * 10**6, "(1000000 characters)"),
    (list(range(10**6)), "(a list of 1000000 items)"),
    ({f"k{i}": i for i in range(1000)}, "(a dict of 1000 items)"),
    ([[[[[[["deep"]]]]]]], ""),
    (10**5000, "an integer of about 5001 digits"),
], ids=["string", "list", "dict", "nested", "integer"])
def test_show_value_quotes_at_most_about_80_characters(value, size):
    shown = show_value(value)
    assert len(shown) <= MAX_SHOWN_CHARS + len(size) + 1 and "\n" not in shown
    assert shown.endswith(size)


@pytest.mark.parametrize(("key", "value"), [
    ("particle.radius", "a" * 10**6),
    ("particle.radius", "1" * 10**6 + " nm"),
    ("particle.radius", list(range(10**6))),
    ("laser.polarization", "x" * 10**6),
    ("name", ["a"] * 10**6),
    ("noise.relative_intensity.table", [["1", "x" * 10**6]] * 3),
], ids=["letters", "digits", "list", "polarization", "name", "table"])
def test_huge_values_give_short_messages(key, value):
    with pytest.raises(ConfigError) as info:
        validate_setup(read_yaml(TABLE1), {key: value})
    message = str(info.value)
    assert message.startswith(key) and "\n" not in message and len(message) < 500, message[:600]
    assert message.count("a" * (MAX_SHOWN_CHARS + 1)) == message.count("x" * (MAX_SHOWN_CHARS + 1)) == 0


@pytest.mark.parametrize("overrides", [
    {"k" * 10**6: 1}, {"particle." + "k" * 10**6: 1}, {"beam.modes." + "k" * 10**6 + ".p": 1},
    {"name." + "k" * 10**6: 1},
], ids=["top", "particle", "list-index", "value-as-section"])
def test_huge_keys_give_short_messages(overrides):
    with pytest.raises(ConfigError) as info:
        validate_setup(read_yaml(TABLE1), overrides)
    message = str(info.value)
    assert "\n" not in message and len(message) < 300 and "k" * (MAX_SHOWN_CHARS + 1) not in message


def test_quantity_strings_are_bounded_and_computed_in_floats():
    assert to_si("1550 nm", "[length]", "m") == pytest.approx(1550e-9, rel=1e-15)
    assert to_si("2 um**3", "[volume]", "m**3") == pytest.approx(2e-18, rel=1e-15)
    assert to_si("1E+5 Hz", "1/[time]", "Hz") == 1e5
    assert to_si("10**-9 m", "[length]", "m") == pytest.approx(1e-9, rel=1e-15)
    for power in ("10**10**10 nm", "9**9**9 nm", "2**(99*99*99*99*99) nm"):
        with pytest.raises(ConfigError, match=r"cannot parse .* as a quantity"):
            to_si(power, "[length]", "m")
    with pytest.raises(ConfigError, match=rf"at most {MAX_QUANTITY_CHARS} characters"):
        to_si("1" * MAX_QUANTITY_CHARS + " nm", "[length]", "m")


def test_setup_is_frozen():
    s = load_setup(TABLE1)
    with pytest.raises(Exception, match="frozen"):
        s.particle.radius = 1.0


# ------------------------------------------------------------- the particle: material and size
def _volume(radius):
    return 4 / 3 * math.pi * radius**3


def _setup_data(**particle):
    return {"particle": {"material": "SiO2", **particle},
            "laser": {"wavelength": "1064 nm", "power": "200 mW", "numerical_aperture": 0.5},
            "gas": {"pressure": "1 mbar", "temperature": "293 K"}}


def _quiet(call):
    """``call()`` with every ConfigWarning it raises returned as a list of messages."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = call()
    return result, [str(w.message) for w in caught if issubclass(w.category, ConfigWarning)]


@pytest.mark.parametrize(("given", "radius", "mass"), [
    ({"radius": "100 nm"}, 100e-9, 1850 * _volume(100e-9)),            # the material's density
    ({"mass": "10 fg"}, (10e-18 / (1850 * 4 / 3 * math.pi)) ** (1 / 3), 10e-18),
    ({"radius": "100 nm", "density": "2000 kg/m^3"}, 100e-9, 2000 * _volume(100e-9)),
    ({"mass": "10 fg", "density": "2000 kg/m^3"}, (10e-18 / (2000 * 4 / 3 * math.pi)) ** (1 / 3), 10e-18),
    ({"radius": "100 nm", "mass": "8 fg"}, 100e-9, 8e-18),
    ({"radius": "100 nm", "mass": "8 fg", "density": 8e-18 / _volume(100e-9) * 1.005}, 100e-9, 8e-18),
])
def test_any_two_of_radius_mass_density(given, radius, mass):
    setup, _ = _quiet(lambda: validate(Setup, _setup_data(**given)))
    p = setup.particle
    assert (p.radius, p.mass) == pytest.approx((radius, mass), rel=1e-12)
    # three that agree to 1 % are kept as given; otherwise the third follows exactly
    assert p.density == pytest.approx(mass / _volume(radius), rel=0.006 if len(given) == 3 else 1e-12)
    # the material gives the index at the wavelength: fused silica at 1064 nm (Malitson) is 1.4496
    assert p.refractive_index == pytest.approx(1.4496, abs=5e-5)
    assert validate(Setup, setup.model_dump()) == setup  # a validated setup validates to itself


def test_particle_without_size_is_refused():
    with pytest.raises(ConfigError, match=r"particle\.radius: the particle has no size"):
        validate(Setup, _setup_data(density="2000 kg/m^3"))


def test_unknown_material_with_index_and_mass_is_allowed():
    setup, notes = _quiet(lambda: validate(Setup, _setup_data(material="YLF", radius="100 nm",
                                                               mass="5 fg", refractive_index=1.45)))
    assert setup.particle.refractive_index == 1.45 and notes == []


def test_values_far_from_the_material_warn_naming_the_keys():
    """More than 10 % from the material's density or polarisability (n^2-1)/(n^2+2): one line."""
    _, notes = _quiet(lambda: validate(Setup, _setup_data(radius="100 nm", density="2000 kg/m^3",
                                                          refractive_index=1.44)))
    assert notes == []  # 8 % denser, 3 % less polarisable: within 10 %
    _, notes = _quiet(lambda: validate(Setup, _setup_data(radius="100 nm", density="2100 kg/m^3")))
    assert len(notes) == 1 and notes[0].startswith("particle.density: 2100 kg/m^3")
    assert "14% above the SiO2 density 1850 kg/m^3" in notes[0] and "\n" not in notes[0]
    _, notes = _quiet(lambda: validate(Setup, _setup_data(radius="100 nm", refractive_index=1.3)))
    assert len(notes) == 1 and notes[0].startswith("particle.refractive_index: 1.3000")
    assert "below that of SiO2" in notes[0] and "(n = 1.4496)" in notes[0]


def test_index_outside_the_dispersion_range_warns():
    data = _setup_data(material="polystyrene", radius="100 nm")
    data["laser"]["wavelength"] = "1550 nm"
    setup, notes = _quiet(lambda: validate(Setup, data))
    assert len(notes) == 1 and notes[0].startswith("particle.refractive_index: laser.wavelength")
    assert "437-1052 nm" in notes[0] and setup.particle.refractive_index > 1.5


def test_paper_setups_give_exactly_their_numbers_without_warnings():
    for name in ("paper_table1", "paper_feedback", "quantum_uhv"):
        setup, notes = _quiet(lambda name=name: load_setup(MODELS / f"{name}.yaml"))
        assert notes == [], name
        p = setup.particle
        assert (p.radius, p.mass) == pytest.approx((150e-9, 26e-18), rel=1e-15)
        assert p.refractive_index == 1.4204


def test_radius_override_keeps_the_files_density_and_says_so():
    """`--set particle.radius` on a file giving radius and mass: the mass follows at its density."""
    density = 26e-18 / _volume(150e-9)
    setup, notes = _quiet(lambda: load_setup(TABLE1, {"particle.radius": "100 nm"}))
    assert setup.particle.radius == pytest.approx(100e-9, rel=1e-12)
    assert setup.particle.mass == pytest.approx(density * _volume(100e-9), rel=1e-12)
    assert len(notes) == 1 and notes[0].startswith("particle.mass follows: 7.704e-18 kg from "
                                                   "particle.radius 1e-07 m at the file's density 1839")
    # the mass too: the radius follows at the same density; both: the density follows
    setup, notes = _quiet(lambda: load_setup(TABLE1, {"particle.mass": "10 fg"}))
    assert setup.particle.density == pytest.approx(density, rel=1e-12)
    assert notes[0].startswith("particle.radius follows:")
    setup, notes = _quiet(lambda: load_setup(TABLE1, {"particle.mass": "10 fg", "particle.radius": "100 nm"}))
    assert setup.particle.mass == pytest.approx(10e-18) and notes[-1].startswith("particle.density: ")
    # the density: the radius stays and the mass follows (no longer refused beside the mass)
    setup, notes = _quiet(lambda: load_setup(TABLE1, {"particle.density": "2000 kg/m^3"}))
    assert setup.particle.mass == pytest.approx(2000 * _volume(150e-9), rel=1e-12)
    assert notes == ["particle.mass follows: 2.827e-17 kg from particle.density 2000 kg/m^3 at the "
                     "file's radius 1.5e-07 m (the file gives 2.6e-17 kg); set particle.mass to keep "
                     "a mass"]


def test_mass_null_takes_the_materials_density():
    setup, notes = _quiet(lambda: load_setup(TABLE1, {"particle.mass": None}))
    assert setup.particle.radius == pytest.approx(150e-9)
    assert setup.particle.density == 1850.0 and notes == []
    # a new radius with the mass nulled: the file's implied density (1839 kg/m^3) goes with the mass
    setup, notes = _quiet(lambda: load_setup(TABLE1, {"particle.radius": "100 nm", "particle.mass": None}))
    assert setup.particle.density == 1850.0
    assert setup.particle.mass == pytest.approx(1850.0 * _volume(100e-9), rel=1e-12)


def test_wavelength_override_moves_a_given_index_along_the_dispersion():
    """The file's index keeps its ratio of (n^2-1)/(n^2+2) to fused silica's (published values)."""
    setup, notes = _quiet(lambda: load_setup(TABLE1, {"laser.wavelength": "1064 nm"}))

    def factor(n):
        return (n**2 - 1) / (n**2 + 2)

    expected = factor(1.4204) / factor(1.4440) * factor(1.4496)  # Malitson at 1550 and 1064 nm
    assert factor(setup.particle.refractive_index) == pytest.approx(expected, abs=2e-5)
    assert len(notes) == 1 and notes[0].startswith(
        "particle.refractive_index follows laser.wavelength 1.064e-06 m along the SiO2 dispersion: "
        "1.4204 -> 1.4257")
    kept, notes = _quiet(lambda: load_setup(TABLE1, {"laser.wavelength": "1064 nm",
                                                     "particle.refractive_index": 1.43}))
    assert kept.particle.refractive_index == 1.43 and notes == []


def test_overrides_of_a_validated_setup_follow_like_the_file():
    """The sweeps re-validate the dump of a setup (all values filled in): same rules as the file."""
    base = load_setup(TABLE1).model_dump()
    for over in ({"particle.radius": 1e-7}, {"particle.mass": 1e-17}, {"particle.density": 2000.0},
                 {"laser.wavelength": 1.3e-6}):
        from_file, _ = _quiet(lambda over=over: load_setup(TABLE1, over))
        from_dump = validate_setup(base, over, notify=False)
        numbers = ("radius", "mass", "density", "refractive_index")
        assert [getattr(from_dump.particle, k) for k in numbers] == pytest.approx(
            [getattr(from_file.particle, k) for k in numbers], rel=1e-12), over


def test_paraxial_focus_beyond_na_05_warns_unless_the_setup_accepts_it():
    _, notes = _quiet(lambda: load_setup(TABLE1, {"laser.numerical_aperture": 0.8}))
    assert notes == ["laser.numerical_aperture 0.8 with beam.focusing.model: paraxial: the paraxial "
                     "LG focus is only valid for NA <= 0.5 (this setup accepts 0.6); use "
                     "beam.focusing.model: vectorial"]
    data = _setup_data(radius="100 nm")
    data["laser"]["numerical_aperture"] = 0.6
    _, notes = _quiet(lambda: validate(Setup, data))
    assert len(notes) == 1 and "only valid for NA <= 0.5; use beam.focusing.model: vectorial" in notes[0]
    data["beam"] = {"focusing": {"model": "vectorial"}}
    assert _quiet(lambda: validate(Setup, data))[1] == []
    data["laser"]["numerical_aperture"] = 0.5
    data["beam"] = {"focusing": {"model": "paraxial"}}
    assert _quiet(lambda: validate(Setup, data))[1] == []
