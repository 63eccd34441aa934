"""Study kind lqg_delay: occupations against the loop latency (smoke run)."""

import json
from pathlib import Path

import numpy as np

from saddlectl.cli import main

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def test_smoke_run_predicts_and_simulates_every_latency(tmp_path):
    assert main(["run", str(STUDIES / "lqg_delay_fig9.yaml"), "--smoke", "--no-progress", "--out",
                 str(tmp_path)]) == 0
    summary = json.loads((tmp_path / "lqg_delay_fig9" / "summary.json").read_text())
    assert summary["delay_samples"] == [0, 4, 8]
    pred = np.array(summary["mode_occupations_predicted"])
    sim = np.array(summary["mode_occupations_simulated"])
    assert pred.shape == sim.shape == (3, 3) and summary["survived"] == [1.0] * 3
    # 6 particles over 50 us: each simulated occupation within a factor 2 of the prediction
    assert np.all((sim > pred / 2) & (sim < 2 * pred))
    assert (tmp_path / "lqg_delay_fig9" / "occupation_vs_delay.png").is_file()


def test_latency_beyond_a_half_turn_is_refused(capsys):
    assert main(["validate", str(STUDIES / "lqg_delay_fig9.yaml"), "--set",
                 "params.delay_samples=[0,100]"]) == 2
    assert "params.delay_samples: got 100, expected at most 59" in capsys.readouterr().err
