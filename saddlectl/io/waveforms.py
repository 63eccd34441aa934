"""Writing and reading the AOM waveforms of rotation protocols (CSV with a header row, or NPZ).

The columns are those of :meth:`saddlectl.protocols.protocol.Protocol.waveform` (times, Omega,
theta, the l = +-2 shifts and phases, ``feedback_on`` and ``power_scale``, the light's amplitude);
the constraint figures of :meth:`~saddlectl.protocols.protocol.Protocol.waveform_metadata`
(``light_off_s`` among them, NaN when the light stays on) are the CSV's first, commented line
(12 significant digits) or scalar entries of the NPZ; :func:`read_waveform_metadata` reads them back.
"""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np

from saddlectl.errors import ConfigError


def write_waveform(protocol, path: str | Path, *, sample_rate_hz: float = 100e6,
                   fmt: str | None = None) -> Path:
    """Write ``protocol.waveform(sample_rate_hz)`` and its constraint figures; return the path.

    Parameters
    ----------
    protocol : saddlectl.protocols.protocol.Protocol
        The protocol (checked against its constraints first: a violating one writes nothing).
    path : str or Path
        Output file; ``fmt`` defaults to its suffix.
    sample_rate_hz : float
        Sample rate of the waveform [Hz].
    fmt : {"csv", "npz"}, optional
        File format.
    """
    path = Path(path)
    fmt = (fmt or path.suffix.lstrip(".")).lower()
    if fmt not in ("csv", "npz"):
        raise ConfigError(f"waveform format: got {fmt!r}, expected csv or npz")
    protocol.check()
    wave = protocol.waveform(sample_rate_hz)
    meta = protocol.waveform_metadata()
    path.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "npz":
        np.savez(path, **wave, **{k: np.asarray(v) for k, v in meta.items()},
                 label=np.asarray(protocol.label))
    else:
        with path.open("w", newline="") as fh:
            fh.write(f"# saddlectl protocol {protocol.label}; " + "; ".join(
                f"{k} = {v:.12g}" for k, v in meta.items()) + "\n")
            writer = csv.writer(fh)
            writer.writerow(list(wave))
            for row in zip(*wave.values(), strict=True):
                writer.writerow([f"{v:.15g}" for v in row])
    return path


def read_waveform(path: str | Path) -> dict[str, np.ndarray]:
    """Read a waveform written by :func:`write_waveform` (CSV or NPZ): column name -> samples."""
    path = Path(path)
    if path.suffix == ".npz":
        with np.load(path) as data:
            return {k: data[k] for k in data.files}
    with path.open() as fh:
        lines = [line for line in fh if not line.startswith("#")]
    header = lines[0].strip().split(",")
    values = np.loadtxt(lines[1:], delimiter=",", ndmin=2)
    return {name: values[:, i] for i, name in enumerate(header)}


_META_ITEM = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*) = (\S+)\s*$")


def read_waveform_metadata(path: str | Path) -> dict[str, float]:
    """The constraint figures written with a waveform (SI units: s, rad/s, rad/s^2, rad, N).

    Parameters
    ----------
    path : str or Path
        A file written by :func:`write_waveform` (CSV or NPZ).

    Returns
    -------
    dict of float
        ``waveform_metadata()`` of the protocol: ``slew_limit_rad_s2``, ``omega_max_rad_s``,
        ``max_abs_domega_dt``, ``final_theta_rad``, ``force_limit_N`` and ``light_off_s`` [s]
        (NaN when none); from a CSV to its 12 significant digits.
    """
    path = Path(path)
    if path.suffix == ".npz":
        with np.load(path) as data:
            return {k: float(data[k]) for k in data.files
                    if data[k].ndim == 0 and data[k].dtype.kind == "f"}
    with path.open() as fh:
        first = fh.readline()
    if not first.startswith("# saddlectl protocol"):
        raise ConfigError(f"waveform {path}: expected a first line '# saddlectl protocol ...', got "
                          f"{first.strip()[:60]!r}")
    out = {}
    for item in first[1:].split(";"):  # the label (first item) may hold anything
        match = _META_ITEM.match(item)
        if match:
            out[match.group(1)] = float(match.group(2))
    return out
