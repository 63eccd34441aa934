"""Measured detector records for calibration: read ``.npz``, ``.csv``, ``.h5``/``.hdf5`` and ``.mat`` files.

A record holds a uniform time base (``t`` [s], or ``sample_rate_hz`` [Hz]), one or more detector
channels ``x``, ``y``, ``z`` [V] and optionally the measured rotation angle ``theta_rad`` [rad].
Every check (a missing or non-uniform time base, NaN samples, samples stuck on an ADC rail, a
channel that is not a detector) is made here, before anything is computed, and fails with one
:class:`~saddlectl.errors.ConfigError` line naming the file and the problem. ``h5py`` is imported
only when an HDF5 file is given.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from saddlectl.errors import ConfigError

__all__ = ["DETECTOR_CHANNELS", "DetectorRecord", "check_record", "read_detector_record"]

#: detector channel names (lab axes), in this order
DETECTOR_CHANNELS = ("x", "y", "z")
#: names a record may hold besides the channels
_OTHER = ("t", "sample_rate_hz", "theta_rad")
#: relative tolerance on the spacing of a uniform time base
_UNIFORM_RTOL = 1e-6
#: a record with more than this fraction (and at least _CLIP_COUNT) of its samples on one of its
#: extreme values is clipped (a continuous or finely digitised signal reaches each extreme once)
_CLIP_FRACTION = 1e-4
_CLIP_COUNT = 3
#: the least number of samples a record must hold
MIN_SAMPLES = 64


@dataclass(frozen=True, eq=False)
class DetectorRecord:
    """One measured record: detector voltages on a uniform time base.

    Attributes
    ----------
    sample_rate_hz : float
        Sampling rate [Hz].
    channels : dict of str to ndarray (n,)
        Detector signals by lab axis (a non-empty subset of :data:`DETECTOR_CHANNELS`) [V].
    theta_rad : ndarray (n,) or None
        Measured rotation angle [rad], if recorded.
    source : str
        Where the record came from (a file name), for messages.
    """

    sample_rate_hz: float
    channels: dict
    theta_rad: np.ndarray | None
    source: str

    @property
    def n_samples(self) -> int:
        """Number of samples per channel."""
        return next(iter(self.channels.values())).size

    @property
    def duration_s(self) -> float:
        """Record length [s]."""
        return self.n_samples / self.sample_rate_hz


def _clipped(v: np.ndarray) -> tuple[float, float]:
    """(fraction, value) of the samples sitting on the record's minimum or maximum (an ADC rail)."""
    counts = [(np.count_nonzero(v == rail), float(rail)) for rail in (v.min(), v.max())]
    count, rail = max(counts)
    return count / v.size, rail


def check_record(values: Mapping[str, Any], *, source: str) -> DetectorRecord:
    """Check the arrays of one record and return it as a :class:`DetectorRecord`.

    Parameters
    ----------
    values : mapping
        ``t`` [s] or ``sample_rate_hz`` [Hz], channels among ``x, y, z`` [V], optionally
        ``theta_rad`` [rad]; no other names.
    source : str
        Name of the record in messages (its file).

    Raises
    ------
    ConfigError
        One line naming ``source`` and the problem.
    """
    unknown = sorted(set(values) - set(DETECTOR_CHANNELS) - set(_OTHER))
    if unknown:
        raise ConfigError(f"{source}: channel {unknown[0]!r} is not a detector channel; expected "
                          f"x, y, z [V] (any of them), t [s] or sample_rate_hz [Hz], theta_rad [rad]")
    names = [c for c in DETECTOR_CHANNELS if c in values]
    if not names:
        raise ConfigError(f"{source}: no detector channel; expected at least one of x, y, z [V]")
    channels = {}
    for name in names:
        v = np.asarray(values[name], float).ravel()
        if v.size < MIN_SAMPLES:
            raise ConfigError(f"{source}: channel {name!r} has {v.size} samples, expected at least "
                              f"{MIN_SAMPLES}")
        if not np.all(np.isfinite(v)):
            bad = int(np.count_nonzero(~np.isfinite(v)))
            raise ConfigError(f"{source}: channel {name!r} has {bad} NaN or infinite samples; "
                              "expected finite voltages (cut the record instead)")
        fraction, rail = _clipped(v)
        if fraction > _CLIP_FRACTION and fraction * v.size >= _CLIP_COUNT:
            raise ConfigError(f"{source}: channel {name!r} is clipped ({fraction:.2%} of its samples "
                              f"on the rail {rail:.6g} V); expected an unsaturated signal (lower the "
                              "detector gain)")
        channels[name] = v
    sizes = {v.size for v in channels.values()}
    if len(sizes) > 1:
        raise ConfigError(f"{source}: channels of different lengths {sorted(sizes)}; expected one length")
    n = sizes.pop()
    rate = _sample_rate(values, n, source=source)
    theta = None
    if "theta_rad" in values:
        theta = np.asarray(values["theta_rad"], float).ravel()
        if theta.size != n or not np.all(np.isfinite(theta)):
            raise ConfigError(f"{source}: theta_rad: expected {n} finite angles [rad], got "
                              f"{theta.size} samples")
    return DetectorRecord(sample_rate_hz=rate, channels=channels, theta_rad=theta, source=source)


def _sample_rate(values: Mapping[str, Any], n: int, *, source: str) -> float:
    if "sample_rate_hz" in values:
        rate = np.asarray(values["sample_rate_hz"], float).ravel()
        if rate.size != 1 or not np.isfinite(rate[0]) or rate[0] <= 0:
            raise ConfigError(f"{source}: sample_rate_hz: got {rate.tolist()}, expected one rate > 0 Hz")
        return float(rate[0])
    if "t" not in values:
        raise ConfigError(f"{source}: no time base; expected t [s] (uniform) or sample_rate_hz [Hz]")
    t = np.asarray(values["t"], float).ravel()
    if t.size != n or not np.all(np.isfinite(t)):
        raise ConfigError(f"{source}: t: expected {n} finite times [s] (one per sample), got {t.size}")
    dt = np.diff(t)
    step = float(np.median(dt))
    if step <= 0 or np.max(np.abs(dt - step)) > _UNIFORM_RTOL * step:
        worst = int(np.argmax(np.abs(dt - step)))
        raise ConfigError(f"{source}: t: non-uniform time base (step {dt[worst]:.6g} s at sample "
                          f"{worst}, median {step:.6g} s); expected uniform sampling")
    return 1.0 / step


def _read_npz(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as data:
        return {k: data[k] for k in data.files}


def _read_csv(path: Path) -> dict:
    with path.open() as handle:
        header = [h.strip() for h in handle.readline().split(",")]
    try:
        table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:
        raise ConfigError(f"{path}: expected a header row then numbers separated by commas ({exc})") \
            from None
    if table.shape[1] != len(header):
        raise ConfigError(f"{path}: {table.shape[1]} columns but {len(header)} header names")
    return {name: table[:, i] for i, name in enumerate(header)}


def _read_h5(path: Path) -> dict:
    try:
        import h5py
    except ImportError:
        raise ConfigError(f"{path}: reading HDF5 needs h5py (pip install h5py), which is not "
                          "installed") from None
    with h5py.File(path, "r") as handle:
        return {k: np.asarray(handle[k]) for k in handle if isinstance(handle[k], h5py.Dataset)}


def _read_mat(path: Path) -> dict:
    from scipy.io import loadmat

    return {k: v for k, v in loadmat(path).items() if not k.startswith("__")}


_READERS = {".npz": _read_npz, ".csv": _read_csv, ".h5": _read_h5, ".hdf5": _read_h5,
            ".mat": _read_mat}


def read_detector_record(path: str | Path) -> DetectorRecord:
    """Read and check one detector record (module docstring).

    Parameters
    ----------
    path : str or Path
        ``.npz``, ``.csv`` (header row), ``.h5``/``.hdf5`` or ``.mat``.

    Returns
    -------
    DetectorRecord

    Raises
    ------
    ConfigError
        A missing file, an unknown suffix, or any check of :func:`check_record`.
    """
    path = Path(path)
    reader = _READERS.get(path.suffix.lower())
    if reader is None:
        raise ConfigError(f"--data: got {path.name!r}, expected a .npz, .csv, .h5, .hdf5 or .mat file")
    if not path.is_file():
        raise ConfigError(f"--data: {path}: no such file")
    try:
        values = reader(path)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: cannot be read as {path.suffix} ({exc})") from None
    return check_record(values, source=str(path))
