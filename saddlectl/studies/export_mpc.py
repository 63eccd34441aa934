"""``saddlectl export-mpc RESULTS_DIR --out DIR [--force]``: the C solver of an ``expansion_mpc`` study's MPC.

The controller is rebuilt from what the results folder records (the setup, and the study's
parameters after ``--smoke`` and ``--set``), its horizon QPs condensed for every sample
(:meth:`~saddlectl.control.mpc.MpcController.condensed_problems`) and written as C
(:func:`~saddlectl.io.mpc_c_export.write_mpc_c`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from saddlectl.config.loading import check_finite
from saddlectl.config.schema import Setup
from saddlectl.control.mpc import MpcController, predict_closed_loop
from saddlectl.errors import ConfigError
from saddlectl.io.datasets import read_attribute, read_results_folder
from saddlectl.io.mpc_c_export import MPC_FILES, measure_mpc_c, write_mpc_c
from saddlectl.io.output_folder import refuse_overwrite, writable_folder
from saddlectl.linalg.gaussian_samples import gaussian_samples
from saddlectl.model import TrapModel
from saddlectl.studies.expansion_setup import MpcParams, mpc_problem
from saddlectl.studies.registry import get_kind


def export_mpc(results_dir: str | Path, out_dir: str | Path, *, force: bool = False,
               daqp_dir: str | Path | None = None) -> list[Path]:
    """Write the C solver of the MPC of an ``expansion_mpc`` results folder; the paths written.

    Parameters
    ----------
    results_dir : str or Path
        Results folder of an ``expansion_mpc`` study (holds ``results.nc``).
    out_dir : str or Path
        Folder to write the C files to (created).
    force : bool
        Replace the files of an earlier export in ``out_dir`` (``saddlectl_mpc.c``, ``.h``,
        ``main.c``, ``Makefile``, ``manifest.json``); without it such a folder is refused before
        the MPC is rebuilt.
    daqp_dir : str or Path, optional
        DAQP's C sources (the ``csrc`` folder of its sdist or GitHub repository): the constrained
        path by DAQP is timed too (``make mpc_daqp DAQP=...`` builds it).

    Raises
    ------
    ConfigError
        No ``results.nc``, not an ``expansion_mpc`` study, an unusable ``out_dir`` or one holding
        an earlier export (without ``force``), or recorded parameters or setup (``params_json``,
        ``setup_yaml``) that are missing or were edited into invalid ones: all before the MPC is
        rebuilt.
    OutputError
        A file cannot be written (one line naming it and the reason); then none is.
    """
    results_dir = Path(results_dir)
    nc, ds = read_results_folder(results_dir, expected="an expansion_mpc study")
    kind = str(ds.attrs.get("kind", ""))
    if kind != "expansion_mpc":
        raise ConfigError(f"{nc}: kind {kind!r}; export-mpc expects an expansion_mpc study")
    if daqp_dir is not None and not (Path(daqp_dir) / "include" / "api.h").is_file():
        raise ConfigError(f"--daqp: {daqp_dir} holds no include/api.h; expected DAQP's csrc folder "
                          "(from its sdist or GitHub repository)")
    writable_folder(out_dir, option="--out")
    if not force:
        refuse_overwrite(out_dir, MPC_FILES, option="--out", flag="--force")
    model, params = _stored_problem(ds, nc)
    lgm, setup, _, protocol, _, settings, _ = mpc_problem(model, params)
    controller = MpcController(lgm, protocol, settings, 1, setup.covariance0)
    data = controller.condensed_problems()
    manifest = {
        "what": "MPC of the feedback forces during the stop of the rotation (expansion_mpc)",
        "source": str(nc), "study": results_dir.name,
        "saddlectl_version": str(ds.attrs.get("saddlectl_version", "")),
        "git_revision": str(ds.attrs.get("git_revision", "")),
        "units": {"state": "m, m, m, m/s, m/s, m/s (lab, relative to the equilibrium (0, 0, z_eq))",
                  "force": "N (lab axes)", "sample": "k = t fs, t [s] from the start of the protocol"},
        "equilibrium_m": lgm.equilibrium[:3].tolist(), "horizon": settings.horizon,
        "force_limit_N": controller.force_limit_N, "position_limit_m": settings.position_limit_m,
    }
    paths = write_mpc_c(out_dir, manifest=manifest, **data)
    timing = measure_mpc_c(out_dir, *_closed_loop_states(lgm, protocol, settings, setup.covariance0),
                           sample_rate_hz=settings.sample_rate_hz, daqp_dir=daqp_dir)
    manifest.update(timing, certified_fraction=_certified_fraction(ds), affine_law=(
        "saddlectl_mpc_force_affine: the certified affine law of each sample clipped to the force "
        "limit; certified_fraction = share of the study's closed-loop solves it covers"))
    write_mpc_c(out_dir, manifest=manifest, **data)  # the same files, the timing in the manifest
    return paths


def _closed_loop_states(lgm, protocol, settings, covariance0, per_sample: int = 2):
    """(samples, states) drawn from the predicted closed-loop covariance of every sample (seed 0)."""
    n = math.ceil(protocol.duration_s * settings.sample_rate_hz)
    cov = predict_closed_loop(lgm, protocol, settings, covariance0, n)
    rng = np.random.default_rng(0)
    ks = np.repeat(np.arange(n), per_sample)
    states = np.stack([gaussian_samples(cov[k][:6, :6], 1, seed=rng)[0] for k in ks])
    return ks, states


def _certified_fraction(ds) -> float | None:
    """Certified share of the study's closed-loop solves (variable ``mpc_statuses`` of protocol ``mpc``)."""
    text = str(ds["mpc_statuses"].sel(protocol="mpc").item()) if "mpc_statuses" in ds else ""
    counts = dict(part.split(": ") for part in text.split(", ") if ": " in part)
    total = sum(int(v) for v in counts.values())
    return int(counts.get("certified", 0)) / total if total else None


def _stored_problem(ds, nc: Path) -> tuple[TrapModel, MpcParams]:
    """The model and parameters recorded in ``nc``, checked as ``saddlectl validate`` checks a study.

    Raises
    ------
    ConfigError
        One line naming ``nc``, the attribute (``params_json``, ``setup_yaml``) and the first
        value refused.
    """
    kind = get_kind("expansion_mpc")
    params = read_attribute(ds, "params_json", where=nc, model=kind.params_model)
    setup_data = read_attribute(ds, "setup_yaml", where=nc, fmt="yaml")
    model = TrapModel(read_attribute(ds, "setup_yaml", where=nc, fmt="yaml", model=Setup))
    try:
        check_finite(params.model_dump(), prefix="params.")
    except ConfigError as exc:
        raise ConfigError(f"{nc}: attribute params_json: {exc}") from None
    kind.check_setup(params, setup_data, model, params_where=f"{nc}: attribute params_json",
                     setup_where=f"{nc}: attribute setup_yaml")
    return model, params
