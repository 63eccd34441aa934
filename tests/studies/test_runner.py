"""The runner's summary entry dt_s: the simulator's step of a study whose parameters set it."""

import json

from testkit import STUDIES

from saddlectl.cli import main
from saddlectl.studies.kinds.psd import PsdParams
from saddlectl.studies.kinds.stability_map import MapParams
from saddlectl.studies.runner import integrator_step


def test_the_step_of_the_parameters_or_of_a_group():
    assert integrator_step(PsdParams(dt_s=2.5e-8, save_every=4)) == {"dt_s": 2.5e-8}
    grouped = MapParams.model_validate({
        "x": {"param": "gas.pressure", "start": 1e-3, "stop": 1.0, "num": 2},
        "y": {"param": "omega_ratio", "start": 1.0, "stop": 2.0, "num": 2},
        "monte_carlo": {"dt_s": 2e-8}})
    assert integrator_step(grouped) == {"dt_s": 2e-8}


def test_a_smoke_summary_states_the_step(tmp_path):
    # (the psd kind's own summary has no dt_s: the runner's entry)
    assert main(["run", str(STUDIES / "paper_fig7_psd.yaml"), "--smoke", "--no-progress",
                 "--set", "params.dt_s=20e-9", "--set", "params.save_every=5",
                 "--set", "params.plants=[linear]", "--out", str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "paper_fig7_psd" / "summary.json").read_text())
    assert summary["dt_s"] == 20e-9
