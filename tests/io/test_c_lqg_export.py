"""``export-gains --format c``: reference C, test vectors and ROM images of the Fig. 9 design."""

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from saddlectl.cli import main
from saddlectl.io.c_lqg_export import C_LQG_FILES
from saddlectl.io.rom_images import mem_image, read_mem_image

STUDIES = Path(__file__).resolve().parents[2] / "studies"
COMPILER = shutil.which("cc") or shutil.which("gcc")
MAKE = shutil.which("make")


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("fig9")
    assert main(["run", str(STUDIES / "paper_fig9_lqg_cooling.yaml"), "--smoke", "--no-progress",
                 "--out", str(out)]) == 0
    return out / "paper_fig9_lqg_cooling"


@pytest.mark.parametrize("q_format", ["Q3.28", "Q1.18"])
@pytest.mark.parametrize("delay", [0, 4])
def test_make_check_reproduces_the_test_vectors(results, tmp_path, q_format, delay, capsys):
    out = tmp_path / "fw"
    argv = ["export-gains", str(results), "--format", "c", "--fixed-point", q_format, "--out",
            str(out)]
    assert main([*argv, "--delay-samples", str(delay)]) == 0
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()) == sorted(
        C_LQG_FILES)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["latency_samples"] == delay
    assert manifest["words"]["coefficient_format"] == q_format
    assert manifest["rom"]["G_v"]["depth"] == manifest["phases"] * 3 * (9 + 3 * delay)
    vectors = np.loadtxt(out / "test_vectors.csv", delimiter=",", skiprows=1, dtype=np.int64)
    assert vectors.shape[0] >= 2000
    assert np.array_equal(vectors[:, 1], vectors[:, 0] % manifest["phases"])
    # the ADC LSB puts the predicted rms measured motion at 2^8 counts: the simulated run's rms
    # must be of that order (well above 2^6 counts) on every axis
    assert np.std(vectors[:, 2:5], axis=0).min() > 2**6
    bits = manifest["rom"]["G_s"]["word_bits"]
    words = read_mem_image((out / "rom" / "G_s.mem").read_text(), bits)
    assert words.size == manifest["rom"]["G_s"]["depth"]
    if COMPILER is None or MAKE is None:
        pytest.skip("no C compiler or make")
    run = subprocess.run([MAKE, "-C", str(out), "check"], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    assert " 0 integer words differ" in run.stdout


def test_make_check_fails_on_an_altered_vector(results, tmp_path):
    if COMPILER is None or MAKE is None:
        pytest.skip("no C compiler or make")
    out = tmp_path / "fw"
    assert main(["export-gains", str(results), "--format", "c", "--fixed-point", "Q3.28", "--out",
                 str(out)]) == 0
    lines = (out / "test_vectors.csv").read_text().splitlines()
    fields = lines[100].split(",")
    fields[-1] = str(int(fields[-1]) + 1)
    lines[100] = ",".join(fields)
    (out / "test_vectors.csv").write_text("\n".join(lines) + "\n")
    run = subprocess.run([MAKE, "-C", str(out), "check"], capture_output=True, text=True, timeout=300)
    assert run.returncode != 0 and " 1 integer words differ" in run.stdout


def test_rom_image_round_trip():
    table = np.array([[-1, 0, 5], [-(2**17), 2**17 - 1, 3]])
    text = mem_image(table, 18)
    assert text.splitlines()[0] == "3ffff" and len(text.splitlines()) == 6
    assert read_mem_image(text, 18).tolist() == table.ravel().tolist()


@pytest.mark.parametrize("extra, message", [
    (["--fixed-point", "Q1.8"], "Q1.8 coefficients"),
    (["--fixed-point", "Q3.28", "--delay-samples", "1000"], "--delay-samples: got 1000"),
    (["--fixed-point", "Qx"], "--fixed-point: cannot parse"),
    ([], "expected --fixed-point Qm.n and --out DIR"),
])
def test_bad_input_is_one_line_and_writes_nothing(results, tmp_path, capsys, extra, message):
    out = tmp_path / "fw"
    argv = ["export-gains", str(results), "--format", "c", *extra]
    if extra:
        argv += ["--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1 and "Traceback" not in err
    assert not out.exists() or not any(out.iterdir())


def test_unusable_out_and_other_kind(results, tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["export-gains", str(results), "--format", "c", "--fixed-point", "Q3.28", "--out",
                 str(blocker)]) == 2
    assert "--out" in capsys.readouterr().err
    other = tmp_path / "other"
    assert main(["run", str(STUDIES / "quickstart.yaml"), "--smoke", "--no-progress", "--out",
                 str(other)]) == 0
    folder = next(p for p in other.iterdir() if p.is_dir())
    assert main(["export-gains", str(folder), "--format", "c", "--fixed-point", "Q3.28", "--out",
                 str(tmp_path / "fw")]) == 2
    assert "expects an lqg study" in capsys.readouterr().err


def _fit_json(path, gains_v_per_m):
    rows = {c: {"value": float(g), "stderr": 0.01 * float(g)} for c, g in
            zip("xyz", gains_v_per_m, strict=True)}
    path.write_text(json.dumps({"status": "converged", "detector_gain_V_per_m": rows}))
    return path


def test_calibration_carried_into_the_firmware_in_adc_and_dac_counts(results, tmp_path):
    """The ADC reads detector volts (V = g r) in counts of adc_range_v / 2^adc_bits, the DAC drives
    actuator volts in counts of dac_range_v / 2^dac_bits: the LSBs in metres and newtons follow
    from the calibration, and the integer step still reproduces the vectors bit for bit."""
    plain = tmp_path / "plain"
    base = ["export-gains", str(results), "--format", "c", "--fixed-point", "Q3.28"]
    assert main([*base, "--out", str(plain)]) == 0
    ref = json.loads((plain / "manifest.json").read_text())["units"]
    adc_bits, adc_range, dac_bits, dac_range = 14, 2.0, 12, 10.0
    # gains and actuator that put the LSBs at 0.7 times the default ones (motion above 8 bits)
    gains = adc_range / 2**adc_bits / (0.7 * np.array(ref["adc_lsb_m"]))
    n_per_v = 0.7 * min(ref["dac_lsb_N"]) / (dac_range / 2**dac_bits)
    fit = _fit_json(tmp_path / "fit.json", gains)
    out = tmp_path / "fw"
    assert main([*base, "--out", str(out), "--calibration", str(fit), "--adc-bits", str(adc_bits),
                 "--adc-range-v", str(adc_range), "--dac-bits", str(dac_bits), "--dac-range-v",
                 str(dac_range), "--actuator-n-per-v", str(n_per_v)]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["words"]["adc_bits"] == adc_bits and manifest["words"]["dac_bits"] == dac_bits
    lsb_v = adc_range / 2**adc_bits
    np.testing.assert_allclose(manifest["units"]["adc_lsb_m"], lsb_v / gains, rtol=1e-12)
    np.testing.assert_allclose(manifest["units"]["dac_lsb_N"], dac_range / 2**dac_bits * n_per_v,
                               rtol=1e-12)
    cal = manifest["calibration"]
    assert cal["file"] == str(fit) and np.allclose(cal["adc_lsb_V"], lsb_v, rtol=1e-12)
    # the conversions: three gains, the ADC, the actuator, the DAC
    assert "detector voltage" in manifest["units"]["adc"] and len(cal["conversions"]) == 6
    vectors = np.loadtxt(out / "test_vectors.csv", delimiter=",", skiprows=1, dtype=np.int64)
    assert np.abs(vectors[:, 2:5]).max() < 2 ** (adc_bits - 1)
    if COMPILER is None or MAKE is None:
        pytest.skip("no C compiler or make")
    run = subprocess.run([MAKE, "-C", str(out), "check"], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0 and " 0 integer words differ" in run.stdout, run.stdout + run.stderr


@pytest.mark.parametrize("extra, message", [
    (["--adc-bits", "14"], "--adc-bits: expected --calibration FIT_JSON too"),
    (["--calibration", "FIT", "--adc-bits", "14"], "--adc-bits and --adc-range-v: got one of them"),
    (["--calibration", "CROSS"], "a cross-talk matrix; the firmware export"),
])
def test_inconsistent_calibration_options_are_one_line(results, tmp_path, capsys, extra, message):
    _fit_json(tmp_path / "fit.json", [1e5, 1e5, 1e5])
    (tmp_path / "cross.json").write_text(json.dumps({"detector_gain_V_per_m": {
        "value": [[1e5, 0, 1e3], [0, 1e5, 0], [0, 0, 1e5]], "stderr": [[0] * 3] * 3,
        "rows": ["x", "y", "z"], "columns": ["x", "y", "z"]}}))
    extra = [{"FIT": str(tmp_path / "fit.json"), "CROSS": str(tmp_path / "cross.json")}.get(a, a)
             for a in extra]
    out = tmp_path / "fw"
    assert main(["export-gains", str(results), "--format", "c", "--fixed-point", "Q3.28", "--out",
                 str(out), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert not out.exists() or not any(out.iterdir())
