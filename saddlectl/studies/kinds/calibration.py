"""Study kind ``calibration``: fit the setup to measured detector records (what ``saddlectl fit`` runs).

Thin: the records are read by :mod:`saddlectl.io.detector_data`, fitted by
:func:`saddlectl.calibration.fit.fit_records`; the dataset holds the periodograms against the
fitted spectra, the summary is the ``fit.json`` content and the run also writes
``calibrated.yaml``. Data paths are absolute or relative to the study file's folder (a relative
path missing there but present among the shipped studies, the demonstration record of
``studies/calibration.yaml`` in a project made by ``saddlectl init``, is read from there).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import xarray as xr
from pydantic import BaseModel, ConfigDict, Field

from saddlectl.calibration.fit import check_fit_inputs, fit_records
from saddlectl.calibration.parameters import DEFAULT_FREE_KEYS
from saddlectl.calibration.spectra import AXES
from saddlectl.errors import ConfigError
from saddlectl.io.calibration_files import CALIBRATED_SETUP, calibration_files
from saddlectl.io.detector_data import read_detector_record
from saddlectl.io.jsonable import to_json
from saddlectl.io.shipped import shipped_folder
from saddlectl.studies.figures import Figures, new_figure
from saddlectl.studies.registry import StudyKind, register

__all__ = ["CalibrationParams", "fit_dataset"]


class CalibrationParams(BaseModel):
    """Parameters of a ``calibration`` study."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)
    data: tuple[str, ...] = Field(min_length=1, description="detector record files (.npz, .csv, .h5, "
                                  ".mat), relative to the study file's folder")
    omega_hz: float = Field(gt=0, le=1e9, description="rotation rate Omega / 2 pi of the drive [Hz]")
    free: tuple[str, ...] = Field(default=DEFAULT_FREE_KEYS, min_length=1,
                                  description="numeric setup keys to fit")
    n_bootstrap: int = Field(default=0, ge=0, description="parametric bootstrap refits")
    cross_talk: bool = Field(default=False, description="fit a full 3x3 detector gain matrix [V/m] "
                             "instead of one gain per channel")


def fit_dataset(fit) -> xr.Dataset:
    """The periodograms and fitted spectra of a :class:`CalibrationFit` as one dataset.

    The bins of every record follow one another along ``bin`` (``record`` gives each bin's record);
    a channel a record lacks is NaN. ``attrs["fit_json"]`` holds ``fit.to_json()``.
    """
    freq, rec, measured, fitted = [], [], [], []
    for r, (p, model) in enumerate(zip(fit.periodograms, fit.model_psd_V2_per_hz, strict=True)):
        n = p.frequency_hz.size
        freq.append(p.frequency_hz)
        rec.append(np.full(n, r))
        measured.append(np.stack([p.psd_V2_per_hz.get(c, np.full(n, np.nan)) for c in AXES]))
        fitted.append(np.stack([model.get(c, np.full(n, np.nan)) for c in AXES]))
    return xr.Dataset(
        {"psd_measured": (("channel", "bin"), np.concatenate(measured, axis=1),
                          {"units": "V^2/Hz", "long_name": "averaged periodogram, one-sided"}),
         "psd_fitted": (("channel", "bin"), np.concatenate(fitted, axis=1),
                        {"units": "V^2/Hz", "long_name": "fitted model spectrum, one-sided"})},
        coords={"channel": ("channel", list(AXES), {"units": "1"}),
                "frequency": ("bin", np.concatenate(freq), {"units": "Hz"}),
                "record": ("bin", np.concatenate(rec), {"units": "1"}),
                "n_segments": ("record_index", [p.n_segments for p in fit.periodograms],
                               {"units": "1"})},
        attrs={"fit_json": to_json(fit.to_json()), "status": fit.status,
               "sources": json.dumps([p.source for p in fit.periodograms])})


def _data_path(path: str, study_dir) -> Path:
    """``path`` against the study's folder; a relative path found only among the shipped studies
    (the demonstration record, in a project made by ``saddlectl init``) is taken from there."""
    base = Path.cwd() if study_dir is None else Path(study_dir)
    found = base / path
    if not found.is_file() and not Path(path).is_absolute():
        shipped = shipped_folder() / "studies" / path
        if shipped.is_file():
            return shipped
    return found


def check(params: CalibrationParams, setup_data: dict) -> None:
    """The records against the setup and the drive, as the fit checks them (files found from the
    working directory or among the shipped studies; a file found only next to the study file is
    checked when the study runs)."""
    from saddlectl.config.loading import validate_setup
    from saddlectl.model import TrapModel

    paths = [_data_path(path, None) for path in params.data]
    records = [read_detector_record(path) for path in paths if path.is_file()]
    model = TrapModel(validate_setup(setup_data, notify=False))
    try:
        check_fit_inputs(model, records, omega_rad_s=2 * np.pi * params.omega_hz)
    except ConfigError as exc:  # the fit names the command's option; a study has the key
        message = str(exc).replace("--omega-hz", "params.omega_hz")
        if "params.omega_hz" not in message:  # a record against the peaks of this drive
            message = f"params.omega_hz = {params.omega_hz:g} Hz: {message}"
        raise ConfigError(message) from None


def compute(model, params: CalibrationParams, ctx) -> xr.Dataset:
    records = [read_detector_record(_data_path(path, ctx.study_dir)) for path in params.data]
    fit = fit_records(model, records, omega_rad_s=2 * np.pi * params.omega_hz, free=params.free,
                      n_bootstrap=params.n_bootstrap, seed=ctx.seed, cross_talk=params.cross_talk)
    files = calibration_files(fit)
    ctx.export(CALIBRATED_SETUP, lambda path: path.write_text(files[CALIBRATED_SETUP]))
    return fit_dataset(fit)


def summarize(ds: xr.Dataset) -> dict:
    return json.loads(ds.attrs["fit_json"])


def plot(ds: xr.Dataset) -> Figures:
    """Per channel: measured periodogram and fitted spectrum, and below the normalised residual P / S."""
    present = [c for c in AXES if np.isfinite(ds["psd_measured"].sel(channel=c).values).any()]
    fig, axes = new_figure(figsize=(7.5, 2.6 * len(present)), nrows=2 * len(present), ncols=1,
                           squeeze=False, sharex=True,
                           gridspec_kw={"height_ratios": [3, 1] * len(present)})
    sources = json.loads(ds.attrs["sources"])
    for i, c in enumerate(present):
        top, bottom = axes[2 * i, 0], axes[2 * i + 1, 0]
        for r, name in enumerate(sources):
            sel = ds["record"].values == r
            f_khz = ds["frequency"].values[sel] / 1e3
            p = ds["psd_measured"].sel(channel=c).values[sel]
            s = ds["psd_fitted"].sel(channel=c).values[sel]
            if not np.isfinite(p).any():
                continue
            label = "" if len(sources) == 1 else f" ({name})"
            top.semilogy(f_khz, p, lw=0.6, label=f"measured{label}")
            top.semilogy(f_khz, s, "k-", lw=1.0, label=f"fitted{label}")
            bottom.plot(f_khz, p / s, ".", ms=1.5)
        bottom.axhline(1.0, color="k", lw=0.8)
        top.set_ylabel(f"$S_{{V,{c}}}$ [V$^2$/Hz]")
        bottom.set_ylabel("P / S")
        top.legend(fontsize=7, loc="upper right")
    axes[0, 0].set_title(f"calibration: {ds.attrs['status']}", fontsize=9)
    axes[-1, 0].set_xlabel("lab frequency [kHz]")
    return {"fit": fig}


register(StudyKind("calibration", "fit the setup, detector gains and imprecision floors to measured "
                   "detector records (saddlectl fit)", CalibrationParams, compute, summarize, plot,
                   check=check))
