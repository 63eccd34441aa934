"""The files of a calibration: ``fit.json`` (the estimates) and ``calibrated.yaml`` (the fitted setup).

``fit.json`` holds :meth:`saddlectl.calibration.fit.CalibrationFit.to_json` (SI, errors as
``{"value", "stderr"}``); ``calibrated.yaml`` is the setup with the fitted values, loadable by every
command. :func:`read_calibration` reads ``fit.json`` back for ``export-gains --calibration``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import yaml

from saddlectl.errors import ConfigError
from saddlectl.io.jsonable import to_json

__all__ = ["CALIBRATED_SETUP", "FIT_FIGURE", "FIT_JSON", "calibration_files", "read_calibration"]

#: the fit's numbers with their errors
FIT_JSON = "fit.json"
#: the setup with the fitted values (loadable by every command)
CALIBRATED_SETUP = "calibrated.yaml"
#: data against the fitted spectra per channel, with the residuals
FIT_FIGURE = "fit.png"


def calibration_files(fit) -> dict[str, str]:
    """``{file name: text}`` of ``fit.json`` and ``calibrated.yaml`` for a :class:`CalibrationFit`."""
    setup = dict(fit.setup)
    setup["description"] = (f"{setup.get('description', '')} - calibrated by saddlectl fit "
                            f"({fit.status})").lstrip(" -")
    header = "# Written by saddlectl fit: the setup with the fitted values (see fit.json).\n"
    return {FIT_JSON: to_json(fit.to_json(), indent=2) + "\n",
            CALIBRATED_SETUP: header + yaml.safe_dump(setup, sort_keys=False)}


def read_calibration(path: str | Path) -> dict:
    """Read a ``fit.json`` and check that it holds detector gains.

    Returns
    -------
    dict
        The file's contents; ``detector_gain_V_per_m`` maps channels x, y, z to
        ``{"value": V/m, "stderr": V/m}`` (nonzero; y negative when its sign is inverted against
        x), or (a cross-talk fit) holds the matrix
        ``{"value": [[V/m]], "stderr": [[V/m]], "rows": [...], "columns": ["x", "y", "z"]}``.

    Raises
    ------
    ConfigError
        A missing or unreadable file, or no positive gain per channel.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except OSError as exc:
        raise ConfigError(f"--calibration: cannot read {path} ({exc.strerror})") from None
    except ValueError as exc:
        raise ConfigError(f"--calibration: {path} is not JSON ({exc})") from None
    gains = data.get("detector_gain_V_per_m") if isinstance(data, dict) else None
    if not isinstance(gains, dict) or not gains:
        raise ConfigError(f"--calibration: {path} has no detector_gain_V_per_m; expected the fit.json "
                          "of saddlectl fit")
    if "rows" in gains:
        value = gains.get("value")
        ok = isinstance(value, list) and all(isinstance(r, list) and len(r) == 3 for r in value) \
            and len(value) == len(gains["rows"]) and set(gains["rows"]) <= {"x", "y", "z"} \
            and all(isinstance(v, int | float) for r in value for v in r)
        if not ok:
            raise ConfigError(f"--calibration: {path}: detector_gain_V_per_m is {gains!r}, expected "
                              "a matrix of numbers [V/m] with one row per channel of rows and 3 columns")
        return data
    for channel, entry in gains.items():
        value = entry.get("value") if isinstance(entry, dict) else None
        if channel not in ("x", "y", "z") or not isinstance(value, int | float) or value == 0 \
                or not math.isfinite(value):
            raise ConfigError(f"--calibration: {path}: detector_gain_V_per_m.{channel} is {entry!r}, "
                              "expected {\"value\": V/m, finite and nonzero, ...} for a channel x, "
                              "y or z")
    return data
