"""Gain export: designs in datasets, JSON / NPZ / MAT / C-header round trips, fixed point, compensator."""

import json
import math
import re
import shutil
import subprocess

import control
import numpy as np
import pytest
import xarray as xr
from scipy.io import loadmat

from saddlectl import io as gains  # the io face (saddlectl.io.gains, a pre-1.0 shim, is gone)
from saddlectl.cli import export_checked_gains
from saddlectl.control.design import as_gain_design, lti_compensator
from saddlectl.control.design_check import closed_loop_check
from saddlectl.errors import ConfigError
from saddlectl.frames import frame_transform
from saddlectl.io.datasets import read_dataset, write_dataset

GCC = shutil.which("gcc")
needs_gcc = pytest.mark.skipif(GCC is None, reason="gcc not available")
RTOL = 1e-15


def _results(tmp_path_factory, design, name):
    folder = tmp_path_factory.mktemp(name)
    extra = xr.Dataset({"other": (("i",), np.arange(3.0), {"units": "m"})},
                       coords={"i": ("i", np.arange(3), {"units": "1"})}, attrs={"kind": "lqg"})
    ds = xr.merge([extra, gains.design_to_dataset(as_gain_design(design))], combine_attrs="no_conflicts")
    write_dataset(ds, folder / "results.nc")
    return folder


@pytest.fixture(scope="module")
def lti_dir(tmp_path_factory, lti):
    return _results(tmp_path_factory, lti, "lti")


def lab_frame_periodic(d, n_grid):
    """The rotating LTI design written in lab coordinates: a continuous-periodic design over 2 pi / Omega."""
    omega = d.omega_rad_s
    t = np.arange(n_grid) * (2 * np.pi / omega) / n_grid
    theta = d.theta0_rad + omega * t
    ks, ls, a_s, b_s, c_s = [], [], [], [], []
    for th in theta:
        big_t = frame_transform(th, omega)
        rot = big_t[:3, :3]
        c, s = np.cos(th), np.sin(th)
        d_rot = omega * np.array([[-s, -c, 0], [c, -s, 0], [0, 0, 0]])
        dd_rot = omega**2 * np.array([[-c, s, 0], [-s, -c, 0], [0, 0, 0]])
        d_big_t = np.block([[d_rot, np.zeros((3, 3))], [dd_rot, d_rot]])
        t_inv = np.linalg.inv(big_t)
        a_s.append(big_t @ d.A @ t_inv + d_big_t @ t_inv)
        b_s.append(big_t @ d.B @ rot.T)
        c_s.append(rot @ d.C @ t_inv)
        ks.append(rot @ d.K @ t_inv)
        ls.append(big_t @ d.L @ rot.T)
    return as_gain_design({"K": np.array(ks), "L": np.array(ls), "A": np.array(a_s), "B": np.array(b_s),
                                 "C": np.array(c_s), "t_grid": t, "omega_rad_s": omega,
                                 "theta0_rad": d.theta0_rad, "state_frame": "lab"})


def export(folder, fmt, fixed_point=None, *, force=False):
    """The files ``saddlectl export-gains`` writes (after its checks).

    The tests of this module export again and again into one results folder per design, so an
    earlier export is replaced (``overwrite``; the refusal is tested in ``test_results_kept.py``).
    """
    return export_checked_gains(folder, fmt, fixed_point=fixed_point, force=force, overwrite=True).paths


def read_back(path):
    fields, meta = gains.read_gains(path)
    return as_gain_design(fields), meta


def quantise_checked(design, q_format):
    """quantize_design with the closed-loop checks attached to its report (as export-gains does)."""
    fxp = gains.quantize_design(design, q_format)
    return fxp.with_closed_loop(closed_loop_check(design), closed_loop_check(design, quantized=fxp.values))


def _assert_same(actual, expected):
    np.testing.assert_allclose(np.asarray(actual, float), expected, rtol=RTOL, atol=0)
    assert np.asarray(actual).shape == np.asarray(expected).shape


# --------------------------------------------------------------------------------------------
# designs in datasets
# --------------------------------------------------------------------------------------------

def test_dataset_round_trip_and_units(tmp_path, lqg, lti):
    ds = gains.design_to_dataset(lti)
    assert all("units" in ds[name].attrs for name in list(ds.data_vars) + list(ds.coords))
    assert ds["design_K"].attrs["units"] == "N/m (columns x', y', z'); N*s/m (columns vx', vy', vz')"
    assert ds["design_L"].attrs["units"] == "1/s (rows x', y', z'); 1/s^2 (rows vx', vy', vz')"
    assert ds["design_V"].attrs["units"] == "m^2*s"
    assert ds.attrs["design_kind"] == "continuous-lti"
    frame = ds.attrs["design_frame"]
    assert frame.startswith("rotating frame co-rotating with the saddle; x_lab = T(theta) x'")
    assert "theta0 = 0.25 rad" in ds.attrs["design_frame"]
    write_dataset(ds, tmp_path / "results.nc")
    back = as_gain_design(gains.design_from_dataset(read_dataset(tmp_path / "results.nc")))
    assert back.kind == "continuous-lti" and back.theta0_rad == 0.25
    assert back.equilibrium_m == lti.equilibrium_m
    assert back.state_labels == ("x'", "y'", "z'", "vx'", "vy'", "vz'")
    for name, value in lti.arrays().items():
        np.testing.assert_array_equal(getattr(back, name), value)
    again = back.to_lqg_design()
    np.testing.assert_array_equal(again.closed_loop_matrix(), lqg.closed_loop_matrix())


def test_design_validation_messages(lqg):
    with pytest.raises(ConfigError, match=r"design.L: shape \(4, 3\) does not match K"):
        as_gain_design({"K": lqg.K, "L": lqg.L[:4], "A": lqg.A, "B": lqg.B, "C": lqg.C,
                              "omega_rad_s": 1.0})
    with pytest.raises(ConfigError, match="continuous-lti design needs A, B and C"):
        as_gain_design({"K": lqg.K, "L": lqg.L, "omega_rad_s": 1.0})
    with pytest.raises(ConfigError, match="unknown keys Kk"):
        as_gain_design({"Kk": lqg.K, "L": lqg.L, "omega_rad_s": 1.0})
    with pytest.raises(ConfigError, match="needs A_d, B_d, C_d and sample_rate_hz"):
        as_gain_design({"K": lqg.K, "L": lqg.L, "omega_rad_s": 1.0, "sample_rate_hz": 1e6})


# --------------------------------------------------------------------------------------------
# formats
# --------------------------------------------------------------------------------------------

def test_json_round_trip(lti_dir, lti):
    (path,) = export(lti_dir, "json")
    doc = json.loads(path.read_text())
    assert doc["kind"] == "continuous-lti" and doc["dimensions"]["n_state"] == 6
    assert doc["theta_reference"]["theta0_rad"] == 0.25
    assert doc["frame"].startswith("rotating frame co-rotating with the saddle")
    assert doc["arrays"]["K"]["units"] == lti.units_of("K")
    assert doc["signals"]["state"]["units"] == ["m", "m", "m", "m/s", "m/s", "m/s"]
    for name, value in lti.arrays().items():
        _assert_same(doc["arrays"][name]["data"], value)
    comp = doc["compensator"]["arrays"]
    _assert_same(comp["A"]["data"], lti.A - lti.B @ lti.K - lti.L @ lti.C)
    _assert_same(comp["C"]["data"], -lti.K)
    back, meta = read_back(path)
    assert meta["source"]["study_kind"] == "lqg"
    for name, value in lti.arrays().items():
        np.testing.assert_array_equal(getattr(back, name), value)


def test_npz_round_trip(lti_dir, lti):
    (path,) = export(lti_dir, "npz")
    with np.load(path, allow_pickle=False) as data:
        for name, value in lti.arrays().items():
            _assert_same(data[name], value)
        assert float(data["omega_rad_s"]) == lti.omega_rad_s
        assert str(data["kind"]) == "continuous-lti"
        meta = json.loads(str(data["metadata_json"]))
    assert meta["arrays"]["L"]["units"] == lti.units_of("L")
    back, _ = read_back(path)
    np.testing.assert_array_equal(back.K, lti.K)


def test_mat_round_trip(lti_dir, lti):
    (path,) = export(lti_dir, "mat")
    data = loadmat(path)
    for name, value in lti.arrays().items():
        _assert_same(data[name], value)
    assert data["omega_rad_s"].item() == lti.omega_rad_s
    assert str(data["kind"][0]) == "continuous-lti"
    assert str(data["units"]["K"][0, 0][0]) == lti.units_of("K")
    back, _ = read_back(path)
    np.testing.assert_array_equal(back.L, lti.L)


_ARRAY_RE = re.compile(r"static const (\w+) (\w+)((?:\[\d+\])+) SADDLECTL_UNUSED = (\{.*?\});", re.S)
_NUMBER_RE = re.compile(r"-?\d+(?:\.\d*)?(?:e[-+]?\d+)?")


def parse_header(text):
    """{name: (ctype, array)} of every static array in a generated header."""
    out = {}
    for ctype, name, dims, body in _ARRAY_RE.findall(text):
        shape = tuple(int(d) for d in re.findall(r"\d+", dims))
        body = re.sub(r"INT64_C\(([^)]*)\)", r"\1", body)
        if ctype == "double":
            values = [float(v) for v in _NUMBER_RE.findall(body)]
        else:
            values = [int(a) - 1 if a else int(b) for a, b in re.findall(r"\((-?\d+) - 1\)|(-?\d+)", body)]
        out[name] = (ctype, np.array(values).reshape(shape))
    return out


def compile_and_run(folder, body, libs=()):
    src = folder / "check_gains.c"
    src.write_text("#include <math.h>\n#include <stdio.h>\n#include <stddef.h>\n#include \"gains.h\"\n"
                   "#define PRINT(a) do { const double *p_ = (const double *)(a); size_t i_; "
                   "for (i_ = 0; i_ < sizeof(a) / sizeof(double); i_++) printf(\"%.17g\\n\", p_[i_]); "
                   "} while (0)\nint main(void) {\n" + body + "\nreturn 0;\n}\n")
    exe = folder / "check_gains"
    cmd = [GCC, "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", str(src), "-o", str(exe), *libs]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 0, done.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=30, check=True)
    return np.array([float(v) for v in run.stdout.split()])


@needs_gcc
def test_c_header_round_trip_and_compiles(lti_dir, lti):
    (path,) = export(lti_dir, "c-header")
    text = path.read_text()
    arrays = parse_header(text)
    for name, value in lti.arrays().items():
        if name in "KLABC":
            assert arrays[f"saddlectl_{name}"][0] == "double"
            _assert_same(arrays[f"saddlectl_{name}"][1], value)
    assert "saddlectl_W" not in arrays
    _assert_same(arrays["saddlectl_compensator_A"][1], lti.A - lti.B @ lti.K - lti.L @ lti.C)
    assert "#define SADDLECTL_N_STATE 6" in text and "#define SADDLECTL_KIND_CONTINUOUS_LTI 1" in text
    assert f"#define SADDLECTL_OMEGA_RAD_S {lti.omega_rad_s!r}" in text
    assert "units N/m (columns x', y', z'); N*s/m (columns vx', vy', vz')" in text
    # a header-only include with nothing used must not warn (static arrays marked unused)
    (lti_dir / "only.c").write_text('#include "gains.h"\nint f(void);\nint f(void) { return 0; }\n')
    done = subprocess.run([GCC, "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-fsyntax-only",
                           str(lti_dir / "only.c")], capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 0, done.stderr
    out = compile_and_run(lti_dir, "PRINT(saddlectl_K); PRINT(saddlectl_L); "
                                   "printf(\"%.17g %d\\n\", SADDLECTL_OMEGA_RAD_S, SADDLECTL_N_OUTPUT);")
    np.testing.assert_array_equal(out[:18], lti.K.ravel())
    np.testing.assert_array_equal(out[18:36], lti.L.ravel())
    assert out[36] == lti.omega_rad_s and out[37] == 3


# --------------------------------------------------------------------------------------------
# fixed point
# --------------------------------------------------------------------------------------------

def test_parse_q_format():
    q = gains.parse_q_format("Q3.28")
    assert (q.int_bits, q.frac_bits, q.word_bits, q.c_type) == (3, 28, 32, "int32_t")
    assert gains.parse_q_format("q15") == gains.QFormat(0, 15)
    assert gains.parse_q_format("Q1.40").c_type == "int64_t"
    with pytest.raises(ConfigError, match=r"cannot parse 'Q3,28'; expected Qm.n"):
        gains.parse_q_format("Q3,28")
    with pytest.raises(ConfigError, match=r"needs 1 \+ 10 \+ 60 = 71 bits; at most 64"):
        gains.parse_q_format("Q10.60")
    with pytest.raises(ConfigError, match="no fractional bits"):
        gains.parse_q_format("Q3.0")


def test_fixed_point_error_bound_and_stability(lti):
    q = gains.parse_q_format("Q3.28")
    fxp = quantise_checked(lti, q)
    rep = fxp.report
    assert rep["quantised"] == ["K", "L"]
    for name in ("K", "L"):
        exact = getattr(lti, name)
        s = fxp.matrix_exponents[name]
        full_scale = np.ldexp(fxp.signal_scale(name), s)  # SI value of 1.0 in the scaled matrix
        assert np.all(np.abs(fxp.values[name] - exact) <= 2.0 ** -(q.frac_bits + 1) * full_scale)
        assert np.abs(exact / full_scale).max() <= 1.0 < 2 * np.abs(exact / full_scale).max()
        assert np.abs(fxp.integers[name]).max() <= 2**q.frac_bits and fxp.integers[name].dtype == np.int32
        np.testing.assert_array_equal(np.ldexp(fxp.integers[name].astype(float), s - q.frac_bits)
                                      * fxp.signal_scale(name), fxp.values[name])
        assert 0 < rep["matrices"][name]["max_rel_error"] <= 2.0**-29
        assert rep["matrices"][name]["max_rel_error_entrywise"] < 1e-5
    exact_cl, quant_cl = rep["closed_loop"]["exact"], rep["closed_loop"]["quantised"]
    assert exact_cl["stable"] and quant_cl["stable"] and rep["stable"] is True
    np.testing.assert_allclose(quant_cl["value"], exact_cl["value"], rtol=1e-6)
    abscissa = np.linalg.eigvals(lti.to_lqg_design().closed_loop_matrix()).real.max()
    assert exact_cl["value"] == pytest.approx(abscissa, rel=1e-12)


def test_too_coarse_fixed_point_is_reported_unstable(lti_dir):
    paths = export(lti_dir, "json", fixed_point="Q0.1", force=True)
    assert [p.name for p in paths] == ["gains.json", "gains_fixed_point.json"]
    report = json.loads(paths[1].read_text())
    assert report["closed_loop"]["exact"]["stable"] is True
    assert report["stable"] is False and report["closed_loop"]["quantised"]["value"] > 0
    assert json.loads(paths[0].read_text())["fixed_point"]["stable"] is False


@needs_gcc
def test_fixed_point_header_reconstructs_the_quantised_gains(lti_dir, lti):
    paths = export(lti_dir, "c-header", fixed_point="Q3.28")
    text = paths[0].read_text()
    fxp = gains.quantize_design(lti, "Q3.28")
    arrays = parse_header(text)
    assert arrays["saddlectl_K_q"][0] == "int32_t" and "saddlectl_K" not in arrays
    np.testing.assert_array_equal(arrays["saddlectl_K_q"][1], fxp.integers["K"])
    np.testing.assert_array_equal(arrays["saddlectl_e_state"][1], fxp.exponents["state"])
    assert "#define SADDLECTL_FIXED_POINT_CLOSED_LOOP_STABLE 1" in text
    body = ("int i, j;\nfor (i = 0; i < SADDLECTL_N_INPUT; i++) for (j = 0; j < SADDLECTL_N_STATE; j++)\n"
            "printf(\"%.17g\\n\", ldexp((double)saddlectl_K_q[i][j], SADDLECTL_K_EXP - SADDLECTL_Q_FRAC_BITS"
            " + saddlectl_e_input[i] - saddlectl_e_state[j]));\n"
            "for (i = 0; i < SADDLECTL_N_STATE; i++) for (j = 0; j < SADDLECTL_N_OUTPUT; j++)\n"
            "printf(\"%.17g\\n\", ldexp((double)saddlectl_L_q[i][j], SADDLECTL_L_EXP - SADDLECTL_Q_FRAC_BITS"
            " + saddlectl_e_state[i] - saddlectl_e_output[j]));")
    out = compile_and_run(lti_dir, body, libs=("-lm",))
    np.testing.assert_array_equal(out, np.concatenate([fxp.values["K"].ravel(), fxp.values["L"].ravel()]))
    # the firmware's gains are close to the design entry by entry (zeros stay zeros)
    np.testing.assert_allclose(out, np.concatenate([lti.K.ravel(), lti.L.ravel()]), rtol=1e-6, atol=0)


@needs_gcc
def test_fixed_point_int64_header(lti_dir, lti):
    fxp = gains.quantize_design(lti, "Q2.45")
    text = export(lti_dir, "c-header", fixed_point="Q2.45")[0].read_text()
    arrays = parse_header(text)
    assert arrays["saddlectl_L_q"][0] == "int64_t" and "INT64_C(" in text
    np.testing.assert_array_equal(arrays["saddlectl_L_q"][1], fxp.integers["L"])
    assert fxp.integers["L"].dtype == np.int64 and np.abs(fxp.integers["L"]).max() > 2**40
    out = compile_and_run(lti_dir, "printf(\"%lld\\n\", (long long)saddlectl_L_q[3][1]);")
    assert out[0] == fxp.integers["L"][3, 1]


def test_fixed_point_in_npz_and_mat(lti_dir, lti):
    fxp = gains.quantize_design(lti, "Q1.14")
    npz, report = export(lti_dir, "npz", fixed_point="Q1.14")
    with np.load(npz, allow_pickle=False) as data:
        np.testing.assert_array_equal(data["K_q"], fxp.integers["K"])
        assert int(data["L_exp"]) == fxp.matrix_exponents["L"] and int(data["q_frac_bits"]) == 14
        _assert_same(data["K"], lti.K)  # the exact gains stay alongside
    mat, _ = export(lti_dir, "mat", fixed_point="Q1.14")
    data = loadmat(mat)
    np.testing.assert_array_equal(data["L_q"], fxp.integers["L"])
    np.testing.assert_array_equal(data["e_state"].ravel(), fxp.exponents["state"])
    assert json.loads(report.read_text())["q_format"] == "Q1.14"


# --------------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------------

def test_bad_input_messages(tmp_path, lti_dir):
    def one_line(exc):
        assert "\n" not in str(exc.value)

    with pytest.raises(ConfigError, match=r"no results\.nc here") as exc:
        export(tmp_path, "json")
    one_line(exc)
    ds = xr.Dataset({"x": (("i",), np.zeros(2), {"units": "m"})})
    write_dataset(ds, tmp_path / "results.nc")
    with pytest.raises(ConfigError, match="holds no controller design") as exc:
        export(tmp_path, "npz")
    one_line(exc)
    with pytest.raises(ConfigError, match="--format: got 'yaml', expected one of json, npz, mat, c-header"):
        export(lti_dir, "yaml")
    with pytest.raises(ConfigError, match=r"--fixed-point: cannot parse 'Q3\.x'"):
        export(lti_dir, "c-header", fixed_point="Q3.x")


# --------------------------------------------------------------------------------------------
# compensator
# --------------------------------------------------------------------------------------------

def test_lti_compensator_frequency_response_and_closed_loop(lqg):
    comp = lti_compensator(lqg)
    assert isinstance(comp, control.StateSpace) and comp.dt == 0
    assert (comp.ninputs, comp.noutputs, comp.nstates) == (3, 3, 6)
    a_c = lqg.A - lqg.B @ lqg.K - lqg.L @ lqg.C
    for w in (1e3, 3e5, 2.6e6, 4e7):
        direct = -lqg.K @ np.linalg.solve(1j * w * np.eye(6) - a_c, lqg.L)
        np.testing.assert_allclose(comp(1j * w), direct, rtol=1e-9, atol=1e-12 * np.abs(direct).max())
    plant = control.ss(lqg.A, lqg.B, lqg.C, np.zeros((3, 3)))
    loop = control.feedback(plant, comp, sign=1)  # u = comp(y): the minus sign is inside -K
    expected = np.linalg.eigvals(lqg.closed_loop_matrix())
    poles = loop.poles()
    np.testing.assert_allclose(np.sort_complex(poles), np.sort_complex(expected), rtol=1e-7)


def test_periodic_design_has_no_lti_compensator(sampled):
    with pytest.raises(ConfigError, match="time-varying compensator"):
        lti_compensator(sampled[0])


# --------------------------------------------------------------------------------------------
# periodic designs
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("delay", [0, 1])
def test_sampled_periodic_design_closed_loop(sampled, delay):
    design = sampled[delay]
    g = as_gain_design(design)
    assert g.kind == "discrete-periodic" and g.n_samples == 8 and g.state_frame == "lab"
    assert g.estimator_form == ("current" if delay == 0 else "predictor")
    np.testing.assert_array_equal(g.L, design.M if delay == 0 else design.L)
    assert g.frame_convention().startswith("lab frame; state [x, y, z, vx, vy, vz] = x_lab - x_eq")
    check = closed_loop_check(g)
    # independent: the multipliers sampled.py computes from its closed-loop covariance maps
    np.testing.assert_allclose(np.sort(np.abs(check["multipliers"])),
                               np.sort(np.abs(design.closed_loop_multipliers)), rtol=1e-9)
    assert check["stable"]
    fxp = quantise_checked(g, "Q3.28")
    assert fxp.report["quantised"] == ["K", "L", "A_d", "B_d", "C_d"]
    assert fxp.report["max_rel_error"] <= 2.0**-29 and fxp.report["stable"]
    assert abs(fxp.report["closed_loop"]["value_change"]) < 1e-6


def test_sampled_periodic_design_export(tmp_path_factory, sampled):
    g = as_gain_design(sampled[0])
    folder = _results(tmp_path_factory, sampled[0], "sampled")
    back = as_gain_design(gains.design_from_dataset(read_dataset(folder / "results.nc")))
    assert back.sample_rate_hz == g.sample_rate_hz and back.estimator_form == "current"
    np.testing.assert_array_equal(back.A_d, g.A_d)
    for fmt in ("json", "npz", "mat"):
        read, meta = read_back(export(folder, fmt)[0])
        assert meta["sample_rate_hz"] == g.sample_rate_hz and meta["estimator_form"] == "current"
        for name, value in g.arrays().items():
            _assert_same(getattr(read, name), value)
    data = loadmat(folder / "gains.mat")
    assert data["K"].shape == (3, 6, 8)  # MATLAB layout: K(:, :, k + 1) is K_k
    np.testing.assert_array_equal(data["K"][:, :, 5], g.K[5])
    if GCC is not None:
        path = export(folder, "c-header")[0]
        text = path.read_text()
        arrays = parse_header(text)
        _assert_same(arrays["saddlectl_K"][1], g.K)
        _assert_same(arrays["saddlectl_A_d"][1], g.A_d)
        assert "#define SADDLECTL_N_SAMPLES 8" in text and "#define SADDLECTL_ESTIMATOR_CURRENT 1" in text
        out = compile_and_run(folder, "PRINT(saddlectl_L); PRINT(saddlectl_t_grid); "
                                      "printf(\"%.17g\\n\", SADDLECTL_SAMPLE_RATE_HZ);")
        np.testing.assert_array_equal(out, np.concatenate([g.L.ravel(), g.t_grid, [g.sample_rate_hz]]))


def test_discrete_lti_compensator(model, lqg):
    from saddlectl.control.sampled import design_periodic_lqg

    omega = lqg.omega_rad_s
    for delay in (0, 1):
        g = as_gain_design(design_periodic_lqg(model, omega, omega / math.pi, delay_samples=delay))
        comp = lti_compensator(g)
        assert comp.dt == pytest.approx(1 / g.sample_rate_hz, rel=1e-15)
        plant = control.ss(g.A_d[0], g.B_d[0], g.C_d, np.zeros((3, 3)), comp.dt)
        poles = control.feedback(plant, comp, sign=1).poles()
        np.testing.assert_allclose(np.sort(np.abs(poles)), np.sort(np.abs(closed_loop_check(g)
                                                                            ["multipliers"])), rtol=1e-8)


def test_continuous_periodic_design(tmp_path_factory, lti):
    g = lab_frame_periodic(lti, 128)
    assert g.kind == "continuous-periodic" and g.period_s == pytest.approx(2 * np.pi / lti.omega_rad_s)
    # the lab-frame loop is the rotating LTI loop seen through T(theta): multipliers exp(lambda T),
    # approached to second order in the grid step by the check's trapezoidal factors
    abscissa = np.linalg.eigvals(lti.to_lqg_design().closed_loop_matrix()).real.max()
    check = closed_loop_check(g)
    assert check["checked"] and check["stable"]
    error = check["growth_rate_per_s"] / abscissa - 1
    finer = closed_loop_check(lab_frame_periodic(lti, 256))["growth_rate_per_s"] / abscissa - 1
    assert abs(error) < 3e-4 and 3.5 < error / finer < 4.5
    folder = _results(tmp_path_factory, g, "periodic")
    paths = export(folder, "json", fixed_point="Q3.28")
    read, meta = read_back(paths[0])
    for name, value in g.arrays().items():
        _assert_same(getattr(read, name), value)
    _assert_same(read.t_grid, g.t_grid)
    assert meta["fixed_point"]["stable"] is True
    assert meta["frame"].startswith("lab frame")
