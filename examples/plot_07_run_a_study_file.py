"""
Run a study file from Python
============================

The command line's ``saddlectl run studies/quickstart.yaml --smoke`` from Python: validate the
study and its setup (:func:`saddlectl.studies.runner.prepare`, nothing is computed), run it into a
results folder (:func:`saddlectl.studies.runner.run`), and read back what it wrote: ``results.nc``
(an :class:`xarray.Dataset` with units and provenance), ``summary.json`` and the figures. Here the
folder is a temporary one.
"""

# %%
import json
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

from saddlectl.io import read_dataset
from saddlectl.studies.runner import prepare, run

# the repository (this script is in examples/, where the gallery runs it without __file__)
ROOT = Path(__file__).resolve().parent.parent if "__file__" in globals() else Path.cwd().parent

with tempfile.TemporaryDirectory() as out:
    prepared = prepare(ROOT / "studies" / "quickstart.yaml", smoke=True)  # n_omega: 31
    folder = run(prepared, out, show_progress=False)
    print("written:", sorted(p.name for p in folder.iterdir() if not p.name.startswith(".")))
    summary = json.loads((folder / "summary.json").read_text())
    ds = read_dataset(folder / "results.nc").load()

print(f"Omega_c / 2 pi = {summary['omega_c_hz'] / 1e3:.1f} kHz; full linearisation at z_eq stable "
      f"from {summary['omega_c_linearised_ratio']:.3f} Omega_c")
print("provenance attributes:", [k for k in ("saddlectl_version", "git_revision", "created_utc", "smoke")
                                 if k in ds.attrs])

# %%
# The rotating-frame eigenvalues against Omega / Omega_c
# ------------------------------------------------------
fig, axes = plt.subplots(1, 2, figsize=(11, 4), constrained_layout=True)
for mode in ds.mode.values:
    axes[0].plot(ds.omega_ratio, ds.eigenvalue_real.sel(mode=mode), ".-", ms=3)
    axes[1].plot(ds.omega_ratio, ds.eigenvalue_imag.sel(mode=mode) / 1e6, ".", ms=3)
axes[0].axhline(0.0, color="k", lw=0.5)
axes[0].axvline(summary["omega_c_linearised_ratio"], color="gray", ls="--", lw=0.8)
axes[0].set(xlabel=r"$\Omega / \Omega_c$", ylabel="Re(eigenvalue) [1/s]", yscale="symlog",
            title="growth and damping")
axes[1].set(xlabel=r"$\Omega / \Omega_c$", ylabel="Im(eigenvalue) [1e6 rad/s]", title="frequencies")
plt.show()
