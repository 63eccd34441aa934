"""Detector records: the four file formats and every bad input named in one line."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from saddlectl.errors import ConfigError
from saddlectl.io.detector_data import check_record, read_detector_record

RATE = 1e6


def _signals(n=4096, seed=0):
    rng = np.random.default_rng(seed)
    return {"x": rng.normal(size=n), "z": rng.normal(size=n)}


def _write(path, values):
    suffix = path.suffix
    if suffix == ".npz":
        np.savez(path, **values)
    elif suffix == ".csv":
        names = list(values)
        np.savetxt(path, np.column_stack([values[k] for k in names]), delimiter=",",
                   header=",".join(names), comments="")
    elif suffix == ".mat":
        from scipy.io import savemat

        savemat(path, values)
    else:
        h5py = pytest.importorskip("h5py")
        with h5py.File(path, "w") as handle:
            for k, v in values.items():
                handle[k] = v
    return path


@pytest.mark.parametrize("suffix", [".npz", ".csv", ".mat", ".h5", ".hdf5"])
def test_each_format_reads_the_same_record(tmp_path, suffix):
    sig = _signals()
    t = np.arange(sig["x"].size) / RATE
    rec = read_detector_record(_write(tmp_path / f"rec{suffix}", {"t": t, **sig}))
    assert set(rec.channels) == {"x", "z"}
    assert rec.sample_rate_hz == pytest.approx(RATE, rel=1e-9)
    np.testing.assert_allclose(rec.channels["x"], sig["x"], rtol=1e-12)


def test_sample_rate_instead_of_time_and_a_measured_angle(tmp_path):
    sig = _signals()
    theta = 2 * np.pi * 1e3 * np.arange(sig["x"].size) / RATE
    rec = read_detector_record(_write(tmp_path / "r.npz", {"sample_rate_hz": RATE, "theta_rad": theta,
                                                           **sig}))
    assert rec.sample_rate_hz == RATE and rec.theta_rad is not None


def test_h5_without_h5py_says_how_to_install_it(tmp_path, monkeypatch):
    path = tmp_path / "r.h5"
    path.write_bytes(b"not read")
    monkeypatch.setitem(sys.modules, "h5py", None)
    with pytest.raises(ConfigError, match="needs h5py"):
        read_detector_record(path)


@pytest.mark.parametrize(("edit", "match"), [
    (lambda v: v.pop("t"), "no time base"),
    (lambda v: v["t"].__setitem__(100, v["t"][100] + 0.3 / RATE), "non-uniform time base"),
    (lambda v: v["x"].__setitem__(7, np.nan), "'x' has 1 NaN"),
    (lambda v: v.__setitem__("x", np.clip(v["x"], -1.0, 1.0)), "'x' is clipped"),
    (lambda v: v.__setitem__("w", v["x"]), "channel 'w' is not a detector channel"),
    (lambda v: [v.pop("x"), v.pop("z")], "no detector channel"),
    (lambda v: v.__setitem__("z", v["z"][:100]), "different lengths"),
])
def test_bad_records_are_refused_in_one_line(edit, match):
    values = {"t": np.arange(4096) / RATE, **_signals()}
    edit(values)
    with pytest.raises(ConfigError, match=match) as info:
        check_record(values, source="rec.npz")
    assert "\n" not in str(info.value) and str(info.value).startswith("rec.npz: ")


def test_unknown_suffix_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match=r"--data: got 'r.txt', expected a .npz"):
        read_detector_record(tmp_path / "r.txt")
    with pytest.raises(ConfigError, match="no such file"):
        read_detector_record(tmp_path / "r.npz")
