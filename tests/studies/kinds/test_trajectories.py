"""Study kind ``trajectories``: a run that fails is a numerical failure of the CLI (exit 1, one line)."""

import importlib

from testkit import STUDIES

from saddlectl.cli import main


def test_failed_run_is_a_one_line_numerical_failure(capsys, tmp_path, monkeypatch):
    kind = importlib.import_module("saddlectl.studies.kinds.trajectories")

    def diverging(*args, **kwargs):
        raise FloatingPointError("the integrator diverged")

    monkeypatch.setattr(kind, "simulate", diverging)
    code = main(["run", str(STUDIES / "paper_fig4_regimes.yaml"), "--smoke", "--out", str(tmp_path),
                 "--no-progress"])
    err = capsys.readouterr().err
    assert code == 1
    assert "saddlectl: numerical failure: trajectories: the run" in err
    assert "FloatingPointError: the integrator diverged" in err
    assert "Traceback" not in err
