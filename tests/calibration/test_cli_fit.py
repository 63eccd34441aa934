"""``saddlectl fit`` and ``export-gains --calibration`` exactly as issue 29 writes them."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
import xarray as xr
from calibration_records import SETUP, TRUTH, omega_rad_s

from saddlectl.cli import main
from saddlectl.model import load_model

FIT_KEYS = {"status", "parameters", "detector_gain_V_per_m", "imprecision_V2_per_hz", "derived",
            "correlations", "degenerate", "goodness_of_fit"}


def _save(path, record, **extra):
    np.savez(path, sample_rate_hz=record.sample_rate_hz, **record.channels, **extra)
    return str(path)


def _run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def fitted(tmp_path_factory, linear_records):
    """One ``saddlectl fit`` run on two records (``--data`` twice, ``--free`` and ``--set``)."""
    folder = tmp_path_factory.mktemp("fit")
    data = [_save(folder / f"r{i}.npz", r) for i, r in enumerate(linear_records[:2])]
    argv = ["fit", SETUP, "--data", data[0], "--data", data[1], "--omega-hz",
            repr(omega_rad_s() / (2 * math.pi)), "--out", folder / "out", "--free",
            "laser.power,gas.pressure", "--set", "gas.pressure=10 mbar"]
    code = main([str(a) for a in argv])
    return code, folder / "out"


def test_fit_writes_fit_json_calibrated_yaml_and_the_figure(fitted):
    code, out = fitted
    assert code == 0
    fit = json.loads((out / "fit.json").read_text())
    assert FIT_KEYS <= set(fit)
    assert fit["status"] == "converged"
    assert set(fit["parameters"]) == {"laser.power", "gas.pressure"}
    for block in ("parameters", "detector_gain_V_per_m", "imprecision_V2_per_hz", "derived"):
        for entry in fit[block].values():
            assert set(entry) == {"value", "stderr"}
    assert set(fit["detector_gain_V_per_m"]) == {"x", "y", "z"}
    assert {"damping_rate_per_s", "omega_c_rad_s", "rotating_mode_frequencies_rad_s"} \
        <= set(fit["derived"])
    assert len(fit["data"]) == 2
    power = fit["parameters"]["laser.power"]
    assert abs(power["value"] - TRUTH["laser.power"]) < 4 * power["stderr"]
    calibrated = load_model(out / "calibrated.yaml")  # loadable, with the fitted values
    assert calibrated.setup.laser.power == pytest.approx(power["value"], rel=1e-12)
    assert (out / "fit.png").stat().st_size > 10_000


def test_calibrated_setup_is_used_by_other_commands(fitted, capsys):
    code, out, err = _run(capsys, "info", fitted[1] / "calibrated.yaml", "--json")
    assert code == 0, err
    assert json.loads(out)


@pytest.mark.parametrize(("case", "match"), [
    ("channel", "channel 'w' is not a detector channel"),
    ("omega", "--omega-hz: got .* no stable trap"),
    ("free", "--free: laser.polarization is 'x', expected a numeric setup value"),
    ("short", "record too short to resolve the peaks"),
    ("time", "non-uniform time base"),
])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path, capsys, linear_records,
                                                            case, match):
    record = linear_records[0]
    omega_hz = omega_rad_s() / (2 * math.pi)
    free = "laser.power"
    path = tmp_path / "r.npz"
    if case == "channel":
        _save(path, record, w=record.channels["x"])
    elif case == "short":
        np.savez(path, sample_rate_hz=record.sample_rate_hz,
                 **{c: v[:3000] for c, v in record.channels.items()})
    elif case == "time":
        t = np.arange(record.n_samples) / record.sample_rate_hz
        t[50:] += 0.5 / record.sample_rate_hz
        np.savez(path, t=t, **record.channels)
    else:
        _save(path, record)
    if case == "omega":
        omega_hz *= 0.4
    if case == "free":
        free = "laser.polarization"
    code, _out, err = _run(capsys, "fit", SETUP, "--data", path, "--omega-hz", omega_hz, "--out",
                          tmp_path / "out", "--free", free)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("saddlectl: error: "), err
    assert re.search(match, lines[0]), lines[0]
    assert not (tmp_path / "out" / "fit.json").exists()


def test_calibration_study_kind(tmp_path, capsys, linear_records):
    data = _save(tmp_path / "r.npz", linear_records[0])
    study = tmp_path / "cal.yaml"
    study.write_text(f"name: cal\nkind: calibration\nmodel: {SETUP}\nset:\n  gas.pressure: 10 mbar\n"
                     f"params:\n  data: [{data}]\n  omega_hz: {omega_rad_s() / (2 * math.pi)!r}\n")
    code, out, err = _run(capsys, "run", study, "--out", tmp_path / "results", "--json")
    assert code == 0, err
    summary = json.loads(out)
    assert summary["status"] == "converged"
    folder = tmp_path / "results" / "cal"
    assert load_model(folder / "calibrated.yaml").setup.laser.power == pytest.approx(
        summary["parameters"]["laser.power"]["value"], rel=1e-12)
    ds = xr.open_dataset(folder / "results.nc")
    assert ds["psd_measured"].attrs["units"] == "V^2/Hz"


def test_export_gains_in_detector_volts_and_counts(fitted, tmp_path, capsys):
    """The LQG of calibrated.yaml exported for the detector volts and for 16-bit ADC / DAC counts:
    every matrix is the SI one rescaled by its row and column signals."""
    from saddlectl.control.design import as_gain_design
    from saddlectl.control.sampled import design_periodic_lqg
    from saddlectl.io.datasets import write_dataset
    from saddlectl.io.design_dataset import design_to_dataset

    model = load_model(fitted[1] / "calibrated.yaml")
    omega = omega_rad_s()
    design = as_gain_design(design_periodic_lqg(model, omega, 8 * omega / math.pi))
    results = tmp_path / "lqg"
    results.mkdir()
    ds = design_to_dataset(design)
    ds.attrs["kind"] = "lqg"
    write_dataset(ds, results / "results.nc")
    fit_json = fitted[1] / "fit.json"
    g = {c: e["value"] for c, e in json.loads(fit_json.read_text())["detector_gain_V_per_m"].items()}
    code, _out, err = _run(capsys, "export-gains", results, "--format", "json", "--calibration",
                          fit_json, "--adc-bits", 16, "--adc-range-v", 2.0, "--dac-bits", 16,
                          "--dac-range-v", 10.0, "--actuator-n-per-v", 1e-14)
    assert code == 0, err
    doc = json.loads((results / "gains_hardware.json").read_text())
    manifest = doc["manifest"]
    assert manifest["output_unit"] == "count" and manifest["input_unit"] == "count"
    assert len(manifest["conversions"]) == 6  # 3 detector gains, the ADC, the actuator, the DAC
    adc = 2**16 / 2.0
    dac = 2**16 / 10.0 / 1e-14  # counts per newton
    s_y = np.array([g[c] * adc for c in "xyz"])  # outputs y_x, y_y, y_z
    assert manifest["output_labels"] == ["y_x", "y_y", "y_z"]
    np.testing.assert_allclose(doc["arrays"]["L"], design.L / s_y, rtol=1e-12)
    np.testing.assert_allclose(doc["arrays"]["C_d"], s_y[:, None] * design.C_d, rtol=1e-12)
    np.testing.assert_allclose(doc["arrays"]["K"], dac * design.K, rtol=1e-12)
    np.testing.assert_allclose(doc["arrays"]["B_d"], design.B_d / dac, rtol=1e-12)
    np.testing.assert_allclose(doc["arrays"]["A_d"], design.A_d, rtol=1e-12)
    # volts only: the detector gains and nothing else
    code, _out, err = _run(capsys, "export-gains", results, "--format", "json", "--calibration",
                          fit_json, "--overwrite")
    assert code == 0, err
    doc = json.loads((results / "gains_hardware.json").read_text())
    np.testing.assert_allclose(doc["arrays"]["K"], design.K, rtol=1e-12)
    assert doc["manifest"]["output_unit"] == "V" and doc["manifest"]["input_unit"] == "N"


@pytest.mark.parametrize(("extra", "match"), [
    (["--adc-bits", "12"], "--adc-bits and --adc-range-v: got one of them"),
    (["--dac-bits", "12", "--dac-range-v", "5"], "--dac-bits: expected --actuator-n-per-v"),
    (["--adc-bits", "0", "--adc-range-v", "2"], "--adc-bits: got 0.0, expected a whole number"),
])
def test_export_gains_calibration_bad_input(fitted, tmp_path, capsys, extra, match):
    code, _out, err = _run(capsys, "export-gains", tmp_path, "--format", "json", "--calibration",
                          fitted[1] / "fit.json", *extra)
    assert code == 2 and match in err, err


def test_export_gains_converter_options_need_a_calibration(tmp_path, capsys):
    code, _out, err = _run(capsys, "export-gains", tmp_path, "--format", "json", "--adc-bits", "12")
    assert code == 2 and "--adc-bits: expected --calibration FIT_JSON too" in err, err


def test_fit_cross_talk_writes_the_matrix_and_the_counts_undo_it(cross_talk_record, tmp_path,
                                                                  capsys):
    """``saddlectl fit ... --cross-talk``: fit.json holds G as a matrix with its errors;
    export-gains --calibration then writes L_hw = L S_y^-1 with the full S_y = G (ADC counts)."""
    from saddlectl.control.design import as_gain_design
    from saddlectl.control.sampled import design_periodic_lqg
    from saddlectl.io.datasets import write_dataset
    from saddlectl.io.design_dataset import design_to_dataset

    data = _save(tmp_path / "r.npz", cross_talk_record[0])
    code, _out, err = _run(capsys, "fit", SETUP, "--data", data, "--omega-hz",
                           repr(omega_rad_s() / (2 * math.pi)), "--out", tmp_path / "out",
                           "--set", "gas.pressure=10 mbar", "--cross-talk")
    assert code == 0, err
    block = json.loads((tmp_path / "out" / "fit.json").read_text())["detector_gain_V_per_m"]
    assert block["rows"] == ["x", "y", "z"] and block["columns"] == ["x", "y", "z"]
    g, err_g = np.array(block["value"]), np.array(block["stderr"])
    assert g.shape == err_g.shape == (3, 3) and g[0, 1] == 0 and err_g[0, 1] == 0
    assert np.all(err_g[np.arange(3), np.arange(3)] > 0)
    model = load_model(tmp_path / "out" / "calibrated.yaml")
    omega = omega_rad_s()
    design = as_gain_design(design_periodic_lqg(model, omega, 8 * omega / math.pi))
    results = tmp_path / "lqg"
    results.mkdir()
    ds = design_to_dataset(design)
    ds.attrs["kind"] = "lqg"
    write_dataset(ds, results / "results.nc")
    code, _out, err = _run(capsys, "export-gains", results, "--format", "json", "--calibration",
                           tmp_path / "out" / "fit.json", "--adc-bits", 16, "--adc-range-v", 2.0)
    assert code == 0, err
    doc = json.loads((results / "gains_hardware.json").read_text())
    s_y = g * 2**16 / 2.0
    np.testing.assert_allclose(doc["arrays"]["L"], design.L @ np.linalg.inv(s_y), rtol=1e-10)
    np.testing.assert_allclose(doc["arrays"]["C_d"], s_y @ design.C_d, rtol=1e-10)
    assert "cross-talk matrix" in doc["manifest"]["conversions"][0]
