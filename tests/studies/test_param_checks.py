"""Whatever ``validate`` accepts, ``run`` finishes (issue 26, part 1).

Every study kind's parameters are checked against each other (windows inside ``duration_s``, rates
against the step, grids, levels, names): ``saddlectl validate`` (and ``run``, before computing)
refuses what the computation would crash on or turn into meaningless numbers, with one line naming
the key. A study whose batched tasks fail writes what succeeded, a status per task, and exits 1
with the count of failed tasks.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import xarray as xr
from testkit import STUDIES

from saddlectl.cli import main
from saddlectl.studies import map_tasks
from saddlectl.studies.registry import TaskStatus

#: (study file, --set item, key the one-line error must name)
BAD = [
    # psd: windows against duration_s, omega ratios, lists, plant names (the examples)
    ("paper_fig7_psd", "params.discard_s=5e-3", "params.discard_s"),
    ("paper_fig7_psd", "params.segment_s=5e-3", "params.segment_s"),
    ("paper_fig7_psd", "params.segment_s=3.6e-3", "params.segment_s"),  # > duration - discard
    ("paper_fig7_psd", "params.omega_ratios=[0]", "params.omega_ratios.0"),
    ("paper_fig7_psd", "params.omega_ratios=[1e300]", "params.omega_ratios.0"),
    ("paper_fig7_psd", "params.omega_ratios=[]", "params.omega_ratios"),
    ("paper_fig7_psd", "params.plants=[banana]", "params.plants.0"),
    ("paper_fig7_psd", "params.duration_s=1e-7", "params.duration_s"),
    # lqg: windows inside duration_s, in order, the sample rate against 1/dt_s, the plant
    ("paper_fig9_lqg_cooling", "params.stationary_after_s=1e-3", "params.stationary_after_s"),
    ("paper_fig9_lqg_cooling", "params.feedback_on_s=1e-3", "params.feedback_on_s"),
    ("paper_fig9_lqg_cooling", "params.feedback_on_s=0.4e-3", "params.feedback_on_s"),
    ("paper_fig9_lqg_cooling", "params.sample_rate_hz=1e12", "params.sample_rate_hz"),
    ("paper_fig9_lqg_cooling", "params.plant=banana", "params.plant"),
    ("paper_fig9_lqg_cooling", "params.omega_ratio=1e300", "params.omega_ratio"),
    ("paper_fig9_lqg_cooling", "params.sample_rate_hz=1e5", "params.sample_rate_hz"),  # < 2 Omega/pi
    # 2.5 steps of 5 ns per sample: the simulator samples only every whole number of steps
    ("paper_fig9_lqg_cooling", "params.sample_rate_hz=80e6", "params.sample_rate_hz"),
    ("expansion_mpc", "params.sample_rate_hz=3.3e6", "params.sample_rate_hz"),
    # stability: a finite upper bound
    ("quickstart", "params.omega_ratio_max=1e300", "params.omega_ratio_max"),
    ("quickstart", "params.omega_ratio_min=4", "params.omega_ratio_min"),
    # lens_vs_paraxial: polarisation names, distinct grids, the Monte Carlo run
    ("lens_vs_paraxial", "params.polarizations=[bogus]", "params.polarizations.0"),
    ("lens_vs_paraxial", "params.filling_factors=[0.5,0.5]", "params.filling_factors.1"),
    ("lens_vs_paraxial", "params.filling_factors=[100.0]", "params.filling_factors.0"),
    ("lens_vs_paraxial", "params.map_omega_ratios=[]", "params.map_omega_ratios"),
    ("lens_vs_paraxial", "params.monte_carlo.duration_s=1e-8", "params.monte_carlo.duration_s"),
    # radius_vs_omega, trajectories: the window at the end inside duration_s
    ("paper_fig5_radius_vs_omega", "params.average_last_s=1.0", "params.average_last_s"),
    ("paper_fig5_radius_vs_omega", "params.plants=[banana]", "params.plants.0"),
    ("paper_fig4_regimes", "params.show_last_s=1.0", "params.show_last_s"),
    ("paper_fig4_regimes", "params.plant=banana", "params.plant"),
    # field: angles and extents that make physical sense
    ("paper_fig2_fig3_field", "params.thetas_rad=[1e300]", "params.thetas_rad.0"),
    ("paper_fig2_fig3_field", "params.extent_waists=1e300", "params.extent_waists"),
    # step_convergence: distinct steps, a run of saved intervals
    ("step_convergence", "params.dts_s=[1e-8,1e-8]", "params.dts_s"),
    ("step_convergence", "params.duration_s=1e-6", "params.duration_s"),
    # lqg_compare: sample rate against the step, the run against the half-turn, the plant
    ("lqg_anisotropic_detection", "params.sample_rate_hz=1e9", "params.sample_rate_hz"),
    ("lqg_anisotropic_detection", "params.duration_s=1e-6", "params.duration_s"),
    ("lqg_anisotropic_detection", "params.plant=banana", "params.plant"),
    # expansion kinds: Omega levels from omega0 to 0 within omega_max, sampling of the MPC
    ("expansion_switching", "params.levels_omega_ratio=[]", "params.levels_omega_ratio"),
    ("expansion_switching", "params.levels_omega_ratio=[[1.5,1.0]]", "params.levels_omega_ratio.0"),
    ("expansion_switching", "params.levels_omega_ratio=[[1.5,3.0,0.0]]",
     "params.levels_omega_ratio.0.1"),
    ("expansion_ramp", "params.warm_start_levels_omega_ratio=[1.0,0.0]",
     "params.warm_start_levels_omega_ratio"),
    ("expansion_ramp", "params.omega0_ratio=3.0", "params.omega0_ratio"),
    ("expansion_ramp", "params.initial.kind=banana", "params.initial.kind"),
    ("expansion_mpc", "params.sample_rate_hz=1e10", "params.sample_rate_hz"),
    ("expansion_mpc", "params.ramp_duration_s=1e-7", "params.ramp_duration_s"),
    ("expansion_mpc", "params.sample_rate_hz=1e6", "params.sample_rate_hz"),  # < 2 Omega0/pi
    ("recovery", "params.levels_omega_ratio=[1.5]", "params.levels_omega_ratio"),
    ("recovery", "params.sample_rate_hz=1e10", "params.sample_rate_hz"),
    ("recovery", "params.peak_omega_ratios=[1e300]", "params.peak_omega_ratios.0"),
    ("recovery", "params.sample_rate_hz=1e6", "params.sample_rate_hz"),  # < 2 Omega_max/pi
    ("quantum_expansion", "params.mpc.ramp_duration_s=[20e-6]", "params.mpc.ramp_duration_s.0"),
    ("quantum_expansion", "params.mpc.sample_rate_hz=1e10", "params.mpc.sample_rate_hz"),
    ("quantum_expansion", "params.mpc.sample_rate_hz=1e6", "params.mpc.sample_rate_hz"),
    # stability_map: bounded, distinct grid values; the Monte Carlo run against its step
    ("map_ellipticity", "params.y.stop=1e300", "params.y"),
    ("map_ellipticity", "params.y.start=3.0", "params.y"),
    ("map_omega_pressure", "params.monte_carlo.duration_s=1e-9", "params.monte_carlo.duration_s"),
    # force_sensitivity, ground_state, noise_tolerance: omega bounds, names, windows
    ("force_sensitivity", "params.omega_ratio=1e300", "params.omega_ratio"),
    ("force_sensitivity", "params.check_plants=[banana]", "params.check_plants.0"),
    ("force_sensitivity", "params.min_frequency_hz=1e7", "params.max_frequency_hz"),
    ("ground_state_feasibility", "params.omega_ratio=1e300", "params.omega_ratio"),
    ("ground_state_feasibility", "params.monte_carlo.warmup_s=1.0", "params.monte_carlo.warmup_s"),
    ("noise_tolerance", "params.check_plants=[banana]", "params.check_plants.0"),
    ("noise_tolerance", "params.omega_ratio=1e300", "params.omega_ratio"),
    ("noise_tolerance", "params.min_frequency_hz=1e8", "params.min_frequency_hz"),
]


@pytest.mark.parametrize(("study", "item", "key"), BAD, ids=[f"{s}:{i}" for s, i, _ in BAD])
def test_validate_refuses_inconsistent_params(study, item, key, capsys):
    assert main(["validate", str(STUDIES / f"{study}.yaml"), "--set", item]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert err.startswith(f"saddlectl: error: {STUDIES / study}.yaml: {key}: "), err


def test_omega_axis_of_a_map_is_bounded_by_omega_c(capsys):
    """A rotation-rate axis in rad/s is checked against Omega_c of the setup (in ``check``)."""
    args = ["validate", str(STUDIES / "map_ellipticity.yaml"), "--set", "params.y.param=omega",
            "--set", "params.y.start=1e5"]
    assert main([*args, "--set", "params.y.stop=1e7"]) == 0
    capsys.readouterr()
    assert main([*args, "--set", "params.y.stop=1e12"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "params.y: omega up to 1e+12 rad/s" in err, err


def test_run_refuses_before_computing(tmp_path, capsys):
    """``run`` validates as ``validate`` does: nothing is computed, no results folder is made."""
    code = main(["run", str(STUDIES / "paper_fig9_lqg_cooling.yaml"), "--smoke", "--no-progress",
                 "--out", str(tmp_path), "--set", "params.sample_rate_hz=1e12"])
    assert code == 2
    assert "params.sample_rate_hz" in capsys.readouterr().err
    assert not (tmp_path / "paper_fig9_lqg_cooling").exists()


@pytest.mark.parametrize("study", ["paper_fig7_psd", "paper_fig9_lqg_cooling", "lens_vs_paraxial"])
def test_shipped_boundaries_still_validate(study, capsys):
    """Values at the edge of what is allowed pass: the checks are not stricter than the computation."""
    edge = {"paper_fig7_psd": ["params.discard_s=0.0", "params.segment_s=4.0e-3"],
            "paper_fig9_lqg_cooling": ["params.feedback_on_s=0.35e-3", "params.sample_rate_hz=5e7"],
            "lens_vs_paraxial": ["params.polarizations=[y]"]}[study]
    args = ["validate", str(STUDIES / f"{study}.yaml")]
    for item in edge:
        args += ["--set", item]
    assert main(args) == 0, capsys.readouterr().err


def test_failed_tasks_end_the_run_with_exit_1_and_keep_the_results(tmp_path, monkeypatch, capsys):
    """One column of a stability map raises: the others are written, each task has its status,
    and ``run`` exits 1 with one line counting the failed tasks after the results line."""
    evaluate = map_tasks.evaluate_column
    study = STUDIES / "map_ellipticity.yaml"
    x_values = [0.0, 0.25, 0.5]

    def failing(item):
        if item.x_value == x_values[1]:
            raise RuntimeError("injected failure")
        return evaluate(item)

    monkeypatch.setattr(map_tasks, "evaluate_column", failing)  # smoke runs in-process
    code = main(["run", str(study), "--smoke", "--no-progress", "--out", str(tmp_path),
                 "--set", "params.x.start=0.0", "--set", "params.x.stop=0.5",
                 "--set", "params.x.num=3"])
    out, err = capsys.readouterr()
    assert code == 1, err
    assert f"results written to {tmp_path / 'map_ellipticity'}/" in out
    last = err.strip().splitlines()[-1]
    match = re.fullmatch(r"saddlectl: 1 of (\d+) tasks failed \(first: map/1: RuntimeError: "
                         r"injected failure\)", last)
    assert match, err
    folder = tmp_path / "map_ellipticity"
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["tasks_failed"] == 1 and summary["tasks_total"] == int(match.group(1))
    with xr.open_dataset(folder / "results.nc") as ds:
        status = dict(zip(ds["task"].values.tolist(), ds["task_status"].values.tolist(), strict=True))
        assert set(status.values()) <= {s.value for s in TaskStatus}
        assert [k for k, s in status.items() if s == TaskStatus.FAILED.value] == ["map/1"]
        assert len(status) == int(match.group(1))
        assert ds["task_error"].sel(task="map/1").item() == "RuntimeError: injected failure"
        assert ds.attrs["tasks_failed"] == 1
        # what succeeded is kept; the failed column says so
        growth = ds["growth_rate_per_s"].values
        assert all(s.startswith("failed: task RuntimeError") for s in ds["status"].values[1])
        assert np.isfinite(growth[[0, 2]]).all() and np.isnan(growth[1]).all()


def test_run_without_failed_tasks_exits_0_with_every_task_ok(tmp_path, capsys):
    code = main(["run", str(STUDIES / "map_ellipticity.yaml"), "--smoke", "--no-progress",
                 "--out", str(tmp_path), "--set", "params.x.num=3"])
    assert code == 0, capsys.readouterr().err
    with xr.open_dataset(tmp_path / "map_ellipticity" / "results.nc") as ds:
        assert set(ds["task_status"].values.tolist()) == {TaskStatus.OK.value}
        assert ds.attrs["tasks_failed"] == 0
