import json
import math
import re
import subprocess
import sys

import pytest
from matplotlib.figure import Figure
from matplotlib.text import Text
from testkit import MODELS, STUDIES

from saddlectl import load_model, open_results
from saddlectl.cli import main
from saddlectl.io.datasets import read_dataset

INFO_KEYS = {"waist_m", "rayleigh_range_m", "mass_kg", "polarizability_re", "polarizability_im",
             "extinction_cross_section_m2", "damping_rate_per_s", "omega_x_rad_s", "omega_y_rad_s",
             "omega_z_rad_s", "omega_c_rad_s", "z_eq_m", "peak_separation_x_m",
             "peak_separation_y_m", "thermal_velocity_m_s"}


#: what the figures no longer show: ASCII Greek names, SI pressure, plain Hz, "us" and "um"
ASCII_LABEL = re.compile(r"(?<![\\\w])(Omega|omega|eta|theta|lambda)(?![A-Za-z])"
                         r"|\[(Pa|Hz|us|um|rad/s)\]|\d us\b")


def run_cli(capsys, *args):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_info_json_has_the_documented_keys(capsys, table1):
    code, out, _ = run_cli(capsys, "info", MODELS / "paper_table1.yaml", "--json")
    assert code == 0
    data = json.loads(out)
    assert INFO_KEYS <= set(data)
    assert data["waist_m"] == pytest.approx(1550e-9 / (math.pi * 0.6), rel=1e-12)
    assert data["omega_c_rad_s"] / (2 * math.pi) == pytest.approx(280e3, rel=0.01)
    imperfections = data.pop("imperfections")
    assert data["focusing_model"] == "paraxial" and data["saddle"] == "yes"
    assert data == pytest.approx(table1.derived())
    assert imperfections["beam_ellipticity"] == 0.0 and imperfections["noise"] == {}
    assert [m["power_fraction"] for m in imperfections["modes"]] == pytest.approx([16 / 34, 9 / 34, 9 / 34])
    assert imperfections["l_pm2_power_imbalance"] == 0.0


def test_info_reports_imperfections_noise_and_heating(capsys, table1):
    """Issue 14 item 5: the setup's imperfections and noise, and with --omega-ratio the heating
    per source and mode (the exact white result of saddlectl.stability.noise_response)."""
    from saddlectl.stability.noise_model import NoiseLevels
    from saddlectl.stability.noise_response import white_response

    args = ("info", MODELS / "paper_table1.yaml", "--set", "noise.relative_intensity.psd=1e-9 1/Hz",
            "--set", "beam.modes.1.amplitude=0.8", "--omega-ratio", "1.5")
    code, out, _ = run_cli(capsys, *args, "--json")
    assert code == 0
    data = json.loads(out)
    assert data["imperfections"]["noise"] == {"relative_intensity": "white, 1e-09 1/Hz"}
    assert data["imperfections"]["l_pm2_power_imbalance"] == pytest.approx(
        (0.8**2 - 0.75**2) / (0.8**2 + 0.75**2), rel=1e-12)
    heating = data["noise_heating"]["heating_quanta_per_s"]["relative_intensity"]
    expected = white_response(load_model(MODELS / "paper_table1.yaml", {
        "noise.relative_intensity.psd": 1e-9, "beam.modes.1.amplitude": 0.8}),
        1.5 * load_model(MODELS / "paper_table1.yaml", {"beam.modes.1.amplitude": 0.8})
        .omega_c_closed_form(), NoiseLevels(relative_intensity=1e-9))
    assert list(heating.values()) == pytest.approx(
        expected.heating_rates_quanta_per_s["relative_intensity"].tolist(), rel=1e-9)
    assert set(data["heating"]["heating_quanta_per_s"]) == {"gas", "photon_recoil"}
    code, out, _ = run_cli(capsys, *args)
    assert code == 0 and "technical-noise heating at 1.5 Omega_c" in out
    assert "gas and photon-recoil heating at 1.5 Omega_c" in out
    code, _, err = run_cli(capsys, "info", MODELS / "paper_table1.yaml", "--omega-ratio", "0.5")
    assert code == 2 and err.count("\n") == 1 and "--omega-ratio: got 0.5" in err


VECTORIAL_LOW_PRESSURE = ("--set", "laser.numerical_aperture=0.8", "--set", "beam.focusing.model=vectorial",
                          "--set", "laser.polarization=circular", "--set", "beam.focusing.filling_factor=0.6",
                          "--set", "gas.pressure=1e-3 mbar")
LG00_ONLY = ("--set", "beam.modes.1.amplitude=0", "--set", "beam.modes.2.amplitude=0")


def test_info_saddle_hz_twins_and_anti_trapping_axis(capsys, table1):
    """Issue 25 item 3: the saddle line, every angular frequency in Hz too, the anti-trapping axis."""
    from saddlectl.model import DERIVED_UNITS

    code, out, _ = run_cli(capsys, "info", MODELS / "paper_table1.yaml", "--json")
    assert code == 0
    data = json.loads(out)
    assert data["saddle"] == "yes" and data["anti_trapping_axis"].startswith("x' ")
    rad_s = [key for key in data if key.endswith("_rad_s")]
    assert {"omega_x_rad_s", "omega_y_rad_s", "omega_z_rad_s", "omega_z_eq_rad_s", "omega_c_rad_s",
            "omega_c_linearised_rad_s"} <= set(rad_s)
    for key in rad_s:
        assert data[key.removesuffix("_rad_s") + "_hz"] == pytest.approx(data[key] / (2 * math.pi),
                                                                          rel=1e-15)
    assert set(table1.derived()) <= set(DERIVED_UNITS)
    code, out, _ = run_cli(capsys, "info", MODELS / "paper_table1.yaml")
    assert code == 0
    lines = {line.split()[0]: line for line in out.splitlines() if line.startswith("  ")}
    assert lines["saddle"].split()[1:] == ["yes"]
    assert "(anti-trapping)" in lines["omega_x_rad_s"] and "anti-trapping" not in lines["omega_y_rad_s"]
    assert f"({data['omega_x_hz'] / 1e3:.6g} kHz)" in lines["omega_x_rad_s"]
    assert not any(key.endswith("_hz") for key in lines if key.startswith("omega_"))  # on the rad/s line


def test_info_without_a_saddle_says_why(capsys):
    code, out, err = run_cli(capsys, "info", MODELS / "paper_table1.yaml", "--json", *LG00_ONLY)
    assert code == 0 and err == ""
    data = json.loads(out)
    assert data["saddle"].startswith("no: the focal-plane curvature traps along both x' and y'")
    assert data["anti_trapping_axis"].startswith("none")
    for key in ("omega_c_rad_s", "omega_c_hz", "omega_c_linearised_rad_s", "peak_separation_x_m"):
        assert data[key] is None
    assert data["omega_y_hz"] == pytest.approx(data["omega_y_rad_s"] / (2 * math.pi), rel=1e-15)
    code, out, _ = run_cli(capsys, "info", MODELS / "paper_table1.yaml", *LG00_ONLY)
    assert code == 0 and "  saddle               no: the focal-plane curvature" in out
    assert "(anti-trapping)" not in out
    code, out, err = run_cli(capsys, "info", MODELS / "paper_table1.yaml", *LG00_ONLY, "--omega-ratio", "1.5")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert err.startswith("saddlectl: error: --omega-ratio 1.5: expected a setup with a saddle (an "
                          "Omega_c to scale), but the focal-plane curvature traps along both x' and y'")


def test_info_vectorial_focus_without_a_saddle(capsys):
    """The saddle line for the vectorial model too: LG00 alone through the lens, no Floquet threshold."""
    code, out, _ = run_cli(capsys, "info", MODELS / "paper_table1.yaml", "--json", *LG00_ONLY,
                           "--set", "beam.focusing.model=vectorial", "--set", "forces.scattering=false")
    assert code == 0
    data = json.loads(out)
    assert data["focusing_model"] == "vectorial" and data["saddle"].startswith("no: ")
    assert data["omega_c_rad_s"] is None and data["omega_c_floquet_rad_s"] is None
    assert data["peak_separation_x_m"] is None and data["omega_z_eq_hz"] > 0


def test_info_omega_ratio_refuses_a_focus_that_changes_shape(capsys):
    code, out, err = run_cli(capsys, "info", MODELS / "paper_table1.yaml", "--omega-ratio", "1.5",
                             "--set", "beam.focusing.model=vectorial",
                             "--set", "beam.focusing.filling_factor=0.6")
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "--omega-ratio 1.5: the heating per normal mode needs a focus that turns rigidly" in err


def test_info_omega_ratio_reports_gas_and_recoil_heating_per_mode(capsys, table1):
    """Without a noise section: gas and photon-recoil heating per normal mode, no technical noise."""
    from saddlectl.physics import noise
    from saddlectl.quantum.heating import mode_heating_rates
    from saddlectl.quantum.normal_modes import MODE_NAMES, normal_modes

    code, out, _ = run_cli(capsys, "info", MODELS / "paper_table1.yaml", "--json", "--omega-ratio", "1.5")
    assert code == 0
    data = json.loads(out)
    assert "noise_heating" not in data
    heating = data["heating"]
    omega = 1.5 * table1.omega_c_closed_form()
    assert heating["omega_rad_s"] == pytest.approx(omega, rel=1e-12)
    modes = normal_modes(table1, omega)
    gas = mode_heating_rates(modes, noise.thermal_force_psd(table1.mass_kg, table1.damping_rate_per_s,
                                                             table1.temperature_K))
    recoil = mode_heating_rates(modes, table1.recoil_force_psd_two_sided)
    rates = heating["heating_quanta_per_s"]
    assert list(rates["gas"]) == list(MODE_NAMES)
    assert list(rates["gas"].values()) == pytest.approx(gas.tolist(), rel=1e-9)
    assert list(rates["photon_recoil"].values()) == pytest.approx(recoil.tolist(), rel=1e-9)
    assert heating["photon_recoil_in_setup"] is False  # Table I simulates without recoil
    code, out, _ = run_cli(capsys, "info", MODELS / "paper_table1.yaml", "--omega-ratio", "1.5")
    assert code == 0 and "gas and photon-recoil heating at 1.5 Omega_c:" in out
    assert "technical-noise heating" not in out
    row = next(line for line in out.splitlines() if line.strip().startswith("gas [quanta/s]"))
    assert [float(v) for v in row.split()[-3:]] == pytest.approx(gas.tolist(), rel=1e-5)
    assert "photon_recoil [quanta/s] (forces.photon_recoil: false)" in out


def test_info_failure_keeps_what_came_before(capsys):
    """Issue 25: a vectorial circular focus at low pressure, whose rotating-frame linearisation is
    unstable at every rate: the quantities before Omega_c of the linearisation are printed, the
    failure is one line on stderr, exit 1 (text and JSON)."""
    code, out, err = run_cli(capsys, "info", MODELS / "paper_table1.yaml", *VECTORIAL_LOW_PRESSURE)
    assert code == 1
    assert err.count("\n") == 1 and err.startswith(
        "saddlectl: numerical failure: rotation threshold of the linearisation: the linearization "
        "is unstable even at Omega")
    lines = {line.split()[0]: line for line in out.splitlines() if line.startswith("  ")}
    assert lines["saddle"].split()[1:] == ["yes"] and lines["focusing_model"].split()[1] == "vectorial"
    assert {"omega_c_rad_s", "z_eq_m", "aperture_transmission", "beam_ellipticity"} <= set(lines)
    assert "omega_c_linearised_rad_s" not in lines and "omega_c_floquet_rad_s" not in lines
    code, out, err = run_cli(capsys, "info", MODELS / "paper_table1.yaml", *VECTORIAL_LOW_PRESSURE, "--json")
    assert code == 1 and err.count("\n") == 1
    data = json.loads(out)
    assert data["failed"]["quantity"] == "rotation threshold of the linearisation"
    assert data["saddle"] == "yes" and data["omega_c_rad_s"] > 0 and "omega_c_linearised_rad_s" not in data


def test_info_set_overrides(capsys):
    code, out, _ = run_cli(capsys, "info", MODELS / "paper_table1.yaml", "--json",
                           "--set", "laser.power=250 mW")
    assert code == 0
    assert json.loads(out)["power_W"] == pytest.approx(0.25)


@pytest.mark.parametrize(("args", "message"), [
    (["info", MODELS / "paper_table1.yaml", "--set", "laser.power=3 m"],
     "laser.power: '3 m' has dimension [length], expected [power]"),
    (["info", MODELS / "paper_table1.yaml", "--set", "particle.colour=red"],
     "particle.colour: unknown key"),
    (["info", MODELS / "missing.yaml"], "missing.yaml: cannot read file"),
    (["validate", STUDIES / "quickstart.yaml", "--set", "params.n_omega=-4"],
     "params.n_omega: got -4, expected a value >= 2"),
    (["validate", STUDIES / "quickstart.yaml", "--set", "kind=nonsense"],
     "kind: unknown study kind 'nonsense'"),
    (["validate", STUDIES / "quickstart.yaml", "--set", "params.bogus=1"],
     "params.bogus: unknown key; allowed keys here: n_omega"),
])
def test_bad_input_exits_2_with_one_line(capsys, args, message):
    code, _, err = run_cli(capsys, *args)
    assert code == 2
    assert message in err
    assert err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.parametrize(("args", "needle"), [
    (["--bogus"], "unrecognized arguments: --bogus (see: saddlectl --help)"),
    (["info"], "the following arguments are required: model (see: saddlectl info --help)"),
    (["run", STUDIES / "quickstart.yaml", "--workers", "x"],
     "argument --workers: invalid int value: 'x' (see: saddlectl run --help)"),
    (["frobnicate"], "invalid choice: 'frobnicate'"),
    (["info", MODELS / "paper_table1.yaml", "--omega-ratio"], "argument --omega-ratio: expected one"),
    (["-q", "-v", "info", MODELS / "paper_table1.yaml"], "not allowed with argument -q/--quiet"),
    (["y" * 10**5], "(100000 characters)"),
])
def test_argparse_misuse_is_one_line(capsys, args, needle):
    code, out, err = run_cli(capsys, *args)
    assert code == 2 and out == ""
    assert err.startswith("saddlectl: error: ") and err.count("\n") == 1 and needle in err, err[:300]
    assert len(err) < 400 and "usage:" not in err


def test_console_script_misuse_is_one_line():
    proc = subprocess.run([sys.executable, "-m", "saddlectl.cli", "run", "--workers", "x", "s.yaml"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr == ("saddlectl: error: argument --workers: invalid int value: 'x' "
                           "(see: saddlectl run --help)\n")


def test_help_still_shows_the_usage(capsys):
    code, out, _ = run_cli(capsys, "run", "--help")
    assert code == 0 and out.startswith("usage: saddlectl run") and "--workers N" in out
    code, out, _ = run_cli(capsys)
    assert code == 2 and out.startswith("usage: saddlectl")


def test_bad_yaml_file(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nparticle: {radius: [1, 2\n")
    code, _, err = run_cli(capsys, "info", bad)
    assert code == 2 and "invalid YAML" in err and err.count("\n") == 1


def test_console_script_error_has_no_traceback():
    proc = subprocess.run([sys.executable, "-m", "saddlectl.cli", "info",
                           str(MODELS / "paper_table1.yaml"), "--set", "gas.pressure=1 kg"],
                          capture_output=True, text=True, check=False)
    assert proc.returncode == 2
    assert proc.stderr.strip() == (
        f"saddlectl: error: {MODELS / 'paper_table1.yaml'}: gas.pressure: '1 kg' has dimension "
        "[mass], expected [pressure] (e.g. '1.0 Pa')")


@pytest.mark.parametrize("study", sorted(STUDIES.glob("*.yaml")), ids=lambda p: p.stem)
def test_every_study_runs_in_smoke_mode(study, tmp_path, capsys):
    code, _, err = run_cli(capsys, "run", study, "--smoke", "--out", tmp_path, "--no-progress")
    assert code == 0, err
    folders = list(tmp_path.iterdir())
    assert len(folders) == 1
    folder = folders[0]
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["smoke"] is True
    ds = read_dataset(folder / "results.nc")
    for name in list(ds.data_vars) + list(ds.coords):
        assert "units" in ds[name].attrs, name
    assert ds.attrs["study_yaml"] == study.read_text()
    assert ds.attrs["saddlectl_version"]
    assert list(folder.glob("*.png"))
    # issue 25 item 8: the kind's plot returns its figures (the runner saved them), in lab units
    figures = open_results(folder).figures()
    assert {f"{stem}.png" for stem in figures} == {p.name for p in folder.glob("*.png")}
    for stem, fig in figures.items():
        assert isinstance(fig, Figure), stem
        texts = [t.get_text() for t in fig.findobj(Text)]
        ascii_units = [t for t in texts if ASCII_LABEL.search(t)]
        assert not ascii_units, (stem, ascii_units)
    if summary["kind"] == "lqg":  # the stored design exports in every format
        for fmt, name in (("json", "gains.json"), ("npz", "gains.npz"), ("mat", "gains.mat"),
                          ("c-header", "gains.h")):
            code, out, err = run_cli(capsys, "export-gains", folder, "--format", fmt)
            assert code == 0, err
            assert (folder / name).is_file() and name in out


def test_export_gains_errors(tmp_path, capsys):
    code, _, err = run_cli(capsys, "export-gains", tmp_path, "--format", "json")
    assert code == 2 and "no results.nc here" in err and err.count("\n") == 1


def test_validate_accepts_every_study(capsys):
    for study in STUDIES.glob("*.yaml"):
        code, out, err = run_cli(capsys, "validate", study)
        assert code == 0, err
        assert out.startswith(f"{study}: ok")


# ---------------------------------------------------- issue 25: a consistent particle, validity
def _sphere(radius):
    return 4 / 3 * math.pi * radius**3


@pytest.mark.parametrize("radius", ["100 nm", '"100 nm"'])  # after the shell's quoting, and as typed
def test_info_radius_override_keeps_the_density(capsys, radius):
    """`saddlectl info models/paper_table1.yaml --set particle.radius="100 nm"`: the mass follows."""
    code, out, err = run_cli(capsys, "info", MODELS / "paper_table1.yaml", "--set",
                             f"particle.radius={radius}", "--json")
    assert code == 0
    data = json.loads(out)
    density = 26e-18 / _sphere(150e-9)  # the file's 150 nm, 26 fg sphere
    assert data["density_kg_m3"] == pytest.approx(density, rel=1e-12)
    assert data["mass_kg"] == pytest.approx(density * _sphere(100e-9), rel=1e-12)
    assert err == ("saddlectl: warning: particle.mass follows: 7.704e-18 kg from particle.radius "
                   "1e-07 m at the file's density 1839 kg/m^3 (the file gives 2.6e-17 kg); set "
                   "particle.mass to keep a mass\n")


def test_info_paper_setup_is_quiet(capsys):
    code, _, err = run_cli(capsys, "info", MODELS / "paper_table1.yaml")
    assert code == 0 and err == ""


def test_info_density_beside_mass_and_far_from_the_material(capsys):
    code, out, err = run_cli(capsys, "info", MODELS / "paper_table1.yaml", "--set",
                             "particle.density=2500 kg/m^3", "--json")
    assert code == 0
    assert json.loads(out)["mass_kg"] == pytest.approx(2500 * _sphere(150e-9), rel=1e-12)
    density, follows = err.splitlines()
    assert density.startswith("saddlectl: warning: particle.density: 2500 kg/m^3 (particle.radius "
                              "1.5e-07 m, particle.mass 3.534e-17 kg) is 35% above the SiO2 density")
    assert follows.startswith("saddlectl: warning: particle.mass follows: 3.534e-17 kg")


@pytest.mark.parametrize(("sets", "message"), [
    (["particle.density=2500 kg/m^3", "particle.mass=26 fg", "particle.radius=150 nm"],
     "particle: radius, mass and density disagree: radius 1.5e-07 m and mass 2.6e-17 kg give 1839 "
     "kg/m^3, density is 2500 kg/m^3; give two of them (e.g. mass: null)"),
    (["particle.material=gold", "particle.refractive_index=null"],
     "particle.refractive_index: material 'gold' has no dispersion data (known materials: SiO2, "
     "fused_silica, diamond, silicon_nitride, polystyrene)"),
])
def test_info_impossible_particle_exits_2(capsys, sets, message):
    code, _, err = run_cli(capsys, "info", MODELS / "paper_table1.yaml",
                           *[a for s in sets for a in ("--set", s)])
    assert code == 2 and message in err and err.count("\n") == 1


def test_info_wavelength_override_moves_the_index(capsys):
    code, out, err = run_cli(capsys, "info", MODELS / "paper_table1.yaml", "--set",
                             "laser.wavelength=1300 nm", "--json")
    assert code == 0 and json.loads(out)["wavelength_m"] == pytest.approx(1.3e-6)
    assert err.startswith("saddlectl: warning: particle.refractive_index follows laser.wavelength "
                          "1.3e-06 m along the SiO2 dispersion: 1.4204 -> 1.42")
    assert err.count("\n") == 1


def test_info_paraxial_at_na_08_warns(capsys, tmp_path):
    code, _, err = run_cli(capsys, "info", MODELS / "paper_table1.yaml", "--set",
                           "laser.numerical_aperture=0.8")
    assert code == 0
    assert err == ("saddlectl: warning: laser.numerical_aperture 0.8 with beam.focusing.model: "
                   "paraxial: the paraxial LG focus is only valid for NA <= 0.5 (this setup accepts "
                   "0.6); use beam.focusing.model: vectorial\n")
    # a setup that does not accept the paper's NA 0.6 hears about it too
    plain = tmp_path / "plain.yaml"
    plain.write_text((MODELS / "paper_table1.yaml").read_text(encoding="utf-8")
                     .replace("paraxial_max_na: 0.6", "paraxial_max_na: 0.5"), encoding="utf-8")
    code, _, err = run_cli(capsys, "info", plain)
    assert code == 0 and err.startswith("saddlectl: warning: laser.numerical_aperture 0.6 with "
                                        "beam.focusing.model: paraxial") and err.count("\n") == 1


def test_a_closed_pipe_ends_quietly():
    """``saddlectl info ... | head -1``: the reader has gone before the output comes; no traceback,
    exit 0 (without the handling: a BrokenPipeError traceback, or exit 120 from the final flush)."""
    proc = subprocess.Popen([sys.executable, "-m", "saddlectl.cli", "info",
                             str(MODELS / "paper_table1.yaml")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader leaves before anything is written
    with proc.stderr:
        err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0, err
    assert "Traceback" not in err and "BrokenPipe" not in err
