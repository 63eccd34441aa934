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


def test_a_latency_whose_task_fails_is_nan_and_the_others_are_kept(tmp_path, monkeypatch, capsys):
    """Each latency is one task: one that raises leaves NaN for its latency, the run exits 1."""
    from saddlectl.studies.kinds import lqg_delay

    task = lqg_delay.latency_task

    def failing(run):
        if run.delay_samples == 4:
            raise RuntimeError("injected failure")
        return task(run)

    monkeypatch.setattr(lqg_delay, "latency_task", failing)  # smoke runs in-process
    code = main(["run", str(STUDIES / "lqg_delay_fig9.yaml"), "--smoke", "--no-progress", "--out",
                 str(tmp_path), "--set", "params.delay_samples=[0,4]"])
    assert code == 1, capsys.readouterr().err
    summary = json.loads((tmp_path / "lqg_delay_fig9" / "summary.json").read_text())
    assert summary["tasks_total"] == 2 and summary["tasks_failed"] == 1
    assert summary["first_task_failure"] == "delay/4: RuntimeError: injected failure"
    pred = np.array(summary["mode_occupations_predicted"], dtype=float)
    assert np.all(np.isfinite(pred[0])) and np.all(np.isnan(pred[1]))
