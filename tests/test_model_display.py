"""Issue 25 item 8, at home in Python and Jupyter: open_results, figures as objects, the model's
reprs, ``run --json`` and the verbosity flags."""

import html
import json
import math
import re

import pytest
import xarray as xr
from matplotlib.figure import Figure
from testkit import MODELS, STUDIES

import saddlectl
from saddlectl.cli import main
from saddlectl.errors import ConfigError, SolverError
from saddlectl.io.datasets import read_dataset
from saddlectl.model import DERIVED_UNITS
from saddlectl.model_display import format_value

QUICKSTART = STUDIES / "quickstart.yaml"


@pytest.fixture(scope="module")
def quickstart(tmp_path_factory):
    """The results folder of a smoke run of studies/quickstart.yaml."""
    out = tmp_path_factory.mktemp("quickstart")
    assert main(["run", str(QUICKSTART), "--smoke", "--no-progress", "-q", "--out", str(out)]) == 0
    return out / "quickstart"


def run_cli(capsys, *args):
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


# ------------------------------------------------------------------------------- open_results
def test_open_results_unpacks_into_dataset_and_summary(quickstart):
    ds, summary = saddlectl.open_results(quickstart)
    assert summary == json.loads((quickstart / "summary.json").read_text())
    xr.testing.assert_identical(ds, read_dataset(quickstart / "results.nc"))
    results = saddlectl.open_results(str(quickstart))
    assert isinstance(results, saddlectl.Results)
    assert results.folder == quickstart and results.kind == "stability" == summary["kind"]
    assert results.summary == summary and set(results.dataset.data_vars) == set(ds.data_vars)
    with pytest.raises(AttributeError):
        results.kind = "psd"  # frozen


def test_figures_are_objects_named_like_the_saved_files(quickstart):
    import matplotlib.pyplot as plt

    before = plt.get_fignums()
    figures = saddlectl.open_results(quickstart).figures()
    assert plt.get_fignums() == before  # not registered with pyplot: nothing to close, no window
    assert {f"{stem}.png" for stem in figures} == {p.name for p in quickstart.glob("*.png")}
    fig = figures["eigenvalues_vs_omega"]
    assert isinstance(fig, Figure)
    ax = fig.axes[0]
    assert ax.get_xlabel() == r"$\Omega/\Omega_c$"
    ax.set_title("restyled")  # a notebook restyles and saves it itself
    fig.canvas.draw()


@pytest.mark.parametrize(("make", "message"), [
    (lambda tmp: tmp / "nowhere", "does not exist; expected the results folder of a study"),
    (lambda tmp: _touch(tmp / "results.nc"), "is a file, not a folder"),
    (lambda tmp: tmp, "no results.nc here; expected the results folder of a study"),
])
def test_open_results_errors_name_the_path(tmp_path, make, message):
    path = make(tmp_path)
    with pytest.raises(ConfigError, match=re.escape(message)) as info:
        saddlectl.open_results(path)
    assert str(path) in str(info.value) and "\n" not in str(info.value)


def test_open_results_needs_the_summary(quickstart, tmp_path):
    (tmp_path / "results.nc").write_bytes((quickstart / "results.nc").read_bytes())
    with pytest.raises(ConfigError, match=r"no summary\.json here"):
        saddlectl.open_results(tmp_path)
    (tmp_path / "summary.json").write_text('{"kind": "nonsense"}')
    with pytest.raises(ConfigError, match=r"summary.json: kind: unknown study kind 'nonsense'"):
        saddlectl.open_results(tmp_path)


def _touch(path):
    path.write_text("not a folder")
    return path


# ------------------------------------------------------------------------------- read_dataset
def test_read_dataset_of_a_folder_names_open_results(quickstart):
    with pytest.raises(ConfigError) as info:
        saddlectl.io.read_dataset(quickstart)
    message = str(info.value)
    assert "\n" not in message and "saddlectl.open_results" in message
    assert message.startswith(f"{quickstart}: is a folder")


def test_read_dataset_missing_or_not_netcdf_is_one_line(tmp_path):
    with pytest.raises(ConfigError, match=r"missing.nc: no such file") as info:
        saddlectl.io.read_dataset(tmp_path / "missing.nc")
    assert "\n" not in str(info.value)
    junk = tmp_path / "junk.nc"
    junk.write_text("name: not netcdf\n")
    with pytest.raises(ConfigError, match=r"junk.nc: cannot read it as a NetCDF dataset") as info:
        saddlectl.io.read_dataset(junk)
    assert "\n" not in str(info.value) and info.value.__cause__ is None


# ------------------------------------------------------------------------------- reprs
def test_model_repr_is_one_line_with_the_threshold(table1):
    text = repr(table1)
    khz = table1.omega_c_closed_form() / (2e3 * math.pi)
    assert 279 < khz < 282  # Table I: Omega_c / 2 pi = 280 kHz
    assert text == (f"TrapModel('paper_table1', paraxial, radius 150 nm, 500 mW at 1550 nm, 10 mbar, "
                    f"Omega_c/2pi = {khz:.4g} kHz)")


def test_model_repr_without_a_saddle_does_not_raise():
    plain = saddlectl.load_model(MODELS / "paper_table1.yaml",
                                 {"beam.modes": [{"p": 0, "l": 0, "amplitude": 1.0}]})
    with pytest.raises(ConfigError):
        plain.require_saddle()
    assert repr(plain).endswith(", no saddle)")
    assert "omega_c_rad_s" in plain._repr_html_()


def test_model_repr_of_a_vectorial_focus_builds_nothing():
    lens = saddlectl.load_model(MODELS / "paper_table1.yaml", {"beam.focusing.model": "vectorial"})
    assert repr(lens).endswith("vectorial, radius 150 nm, 500 mW at 1550 nm, 10 mbar, "
                               "Omega_c not computed yet (vectorial focus))")
    assert "symbolic" not in vars(lens)  # its CasADi model (seconds to build) was not built


def test_model_html_shows_every_derived_quantity_with_its_unit(table1):
    page = table1._repr_html_()
    derived = table1.derived()
    for key, value in derived.items():
        if key.endswith("_hz") and key[:-3] + "_rad_s" in derived:  # shown beside its rad/s twin
            twin = key[:-3] + "_rad_s"
            row = re.search(rf"<tr><td><code>{twin}</code></td><td>[^<]*</td><td>([^<]*)</td>", page)
            assert row is not None, key
            assert f"({value / 1e3:.6g} kHz)" in row.group(1), key
            continue
        row = re.search(rf"<tr><td><code>{key}</code></td><td>([^<]*)</td><td>([^<]*)</td></tr>", page)
        assert row is not None, key
        assert row.group(1) == html.escape(format_value(value))
        if isinstance(value, float):
            assert row.group(2).startswith(DERIVED_UNITS[key]), key
    assert "(anti-trapping)" in page
    assert "<code>focusing_model</code></td><td>paraxial" in page
    for key in table1.imperfections():
        assert f"<code>{key}</code>" in page
    assert "l 2, amplitude" in page  # the LG components, one line each


def test_model_reprs_survive_a_failing_quantity(monkeypatch):
    model = saddlectl.load_model(MODELS / "paper_table1.yaml")

    def fail(*args, **kwargs):
        raise SolverError("no equilibrium")

    monkeypatch.setattr(model, "derived", fail)
    monkeypatch.setattr(model, "focal_stiffness", fail)
    assert repr(model).endswith("Omega_c unavailable (SolverError))")
    page = model._repr_html_()
    assert "unavailable: SolverError: no equilibrium" in page
    assert "<code>beam_ellipticity</code>" in page  # the imperfections are still shown


# ------------------------------------------------------------------------------- CLI
def test_run_json_prints_the_summary_and_nothing_else(tmp_path, capsys):
    code, out, _ = run_cli(capsys, "run", QUICKSTART, "--smoke", "--no-progress", "--json",
                           "--out", tmp_path)
    assert code == 0
    assert json.loads(out) == json.loads((tmp_path / "quickstart" / "summary.json").read_text())


def test_quiet_and_verbose(tmp_path, capsys):
    code, out, err = run_cli(capsys, "run", QUICKSTART, "--smoke", "-q", "--out", tmp_path / "q")
    assert code == 0 and out == "" and err == ""  # no progress bars either
    assert (tmp_path / "q" / "quickstart" / "summary.json").is_file()
    for i, args in enumerate((["-v", "run", QUICKSTART], ["run", QUICKSTART, "-v"])):
        out_dir = tmp_path / f"v{i}"
        code, out, err = run_cli(capsys, *args, "--smoke", "--no-progress", "--out", out_dir)
        assert code == 0 and out.startswith("results written to")
        assert "saddlectl: running study quickstart (kind stability, smoke)" in err
        assert (f"saddlectl: wrote {out_dir / 'quickstart'}: results.nc, summary.json, "
                "eigenvalues_vs_omega.png") in err
    code, out, err = run_cli(capsys, "-q", "run", QUICKSTART, "-v", "--smoke", "--out", tmp_path)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "-q/--quiet and -v/--verbose: got both" in err


def test_quiet_hides_warnings_but_not_errors_or_the_asked_output(capsys):
    hot = ("--set", "laser.power=6 W")
    code, out, err = run_cli(capsys, "validate", QUICKSTART, *hot)
    assert code == 0 and "ok (kind stability" in out
    assert err.startswith("saddlectl: warning: laser.power: 6 W is above 5 W")
    code, out, err = run_cli(capsys, "-q", "validate", QUICKSTART, *hot)
    assert code == 0 and out == "" and err == ""
    code, out, err = run_cli(capsys, "info", MODELS / "paper_table1.yaml", "--json", "-q")
    assert code == 0 and json.loads(out)["name"] == "paper_table1" and err == ""
    code, out, err = run_cli(capsys, "-q", "validate", QUICKSTART, "--set", "params.n_omega=-4")
    assert code == 2 and out == "" and "params.n_omega: got -4" in err


def test_verbose_logging_leaves_no_handler_behind(capsys):
    import logging

    logger = logging.getLogger("saddlectl")
    before = (list(logger.handlers), logger.level, logger.propagate)
    assert run_cli(capsys, "-vv", "validate", QUICKSTART)[0] == 0
    assert (list(logger.handlers), logger.level, logger.propagate) == before

