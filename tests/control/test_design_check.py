"""Checks before a gain export: K against the Riccati solution, closed loops, and `saddlectl export-gains`.

The CLI cases run on a smoke run of ``studies/paper_fig9_lqg_cooling.yaml`` (continuous LTI LQG with
its X and P stored); each test copies its ``results.nc`` into a folder of its own. The design
fixtures are those of ``tests/test_gains.py`` (imported, hence F811 on their use as arguments).
"""

import json
import math
import re
import subprocess
import sys

import numpy as np
import pytest
from testkit import alter

from saddlectl.cli import export_checked_gains, main
from saddlectl.control.design import as_gain_design
from saddlectl.control.design_check import (
    DAMPING_FACTOR,
    CheckStatus,
    check_design,
    closed_loop_check,
    decay_rate_per_s,
    gain_consistency,
    riccati_residual,
)
from saddlectl.errors import ConfigError, SolverError

FORMATS = {"json": "gains.json", "npz": "gains.npz", "mat": "gains.mat", "c-header": "gains.h"}


def run_cli(capsys, *args):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def written(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("gains"))


def one_line(err, prefix):
    assert err.count("\n") == 1 and err.startswith(prefix), err
    assert "Traceback" not in err and "np.float64" not in err and "array(" not in err
    return err


# --------------------------------------------------------------------------------------------
# gains against the Riccati solutions
# --------------------------------------------------------------------------------------------

def test_stored_designs_are_consistent(lqg, sampled):
    (k_check, l_check) = gain_consistency(lqg)
    assert k_check.checked and l_check.checked
    assert k_check.consistent and l_check.consistent
    assert k_check.max_ratio <= k_check.tolerance == 8 * (6 + 3)
    for delay in (0, 1):
        (k_check,) = gain_consistency(sampled[delay])  # discrete: L is not recomputed (see the docs)
        assert k_check.checked and k_check.consistent and k_check.max_ratio < 10


@pytest.mark.parametrize(("gain", "entry", "expected"), [("K", (0, 3), "K[0, 3]"), ("L", (4, 1), "L[4, 1]")])
def test_altered_gain_is_found(lqg, gain, entry, expected):
    value = getattr(lqg, gain).copy()
    value[entry] *= 1 + 1e-9  # far below any effect on the loop, far above rounding
    design = as_gain_design(lqg, **{gain: value})
    found = {c.gain: c for c in gain_consistency(design)}[gain]
    assert not found.consistent and found.worst_entry == entry
    assert found.max_rel_deviation == pytest.approx(1e-9, rel=1e-3)
    check = check_design(design)
    assert [status for status, _ in check.problems] == [CheckStatus.ALTERED] and check.bad_input
    assert expected in check.message() and "\n" not in check.message()


def test_consistency_needs_the_riccati_solution(lqg):
    design = as_gain_design({k: getattr(lqg, k) for k in ("K", "L", "A", "B", "C", "omega_rad_s")})
    k_check, l_check = gain_consistency(design)
    assert not k_check.checked and "X, R" in k_check.reason and k_check.consistent
    assert not l_check.checked and "P" in l_check.reason
    assert check_design(design).ok


def test_periodic_gain_entry_names_the_sample(sampled):
    g = as_gain_design(sampled[1])
    k = g.K.copy()
    assert k[5, 1, 3] != 0
    k[5, 1, 3] *= 1.01
    (check,) = gain_consistency(g.replace(K=k))
    assert check.worst_entry == (5, 1, 3) and "K[5][1, 3] deviates by 0.01 (relative)" in check.message()


# --------------------------------------------------------------------------------------------
# closed loops
# --------------------------------------------------------------------------------------------

def test_decay_rates(lqg, sampled):
    exact = closed_loop_check(lqg)
    assert decay_rate_per_s(exact) == -exact["value"] > 0
    periodic = closed_loop_check(sampled[0])
    assert decay_rate_per_s(periodic) == pytest.approx(-math.log(np.abs(periodic["multipliers"]).max())
                                                       / as_gain_design(sampled[0]).period_s, rel=1e-12)
    assert decay_rate_per_s({"checked": False}) is None


def test_damping_warning_and_quantised_instability(lqg):
    rate = decay_rate_per_s(closed_loop_check(lqg))
    # K scaled towards zero keeps the loop stable but slows it down (open loop marginal): warn;
    # beyond, unstable: a problem
    weak = check_design(lqg, quantized={"K": lqg.K * 1e-3}, quantized_label="the weak K")
    assert weak.ok and len(weak.warnings) == 1
    assert weak.quantized_decay_rate_per_s < rate / DAMPING_FACTOR
    assert weak.warnings[0].startswith("the weak K removes most of the damping")
    bad = check_design(lqg, quantized={"K": -lqg.K}, quantized_label="the bad K")
    assert [s for s, _ in bad.problems] == [CheckStatus.QUANTIZED_UNSTABLE] and not bad.bad_input
    assert "the bad K is unstable" in bad.message()
    assert check_design(lqg, quantized={"K": lqg.K}).warnings == ()
    with pytest.raises(ConfigError, match="damping_factor: got 1, expected a number > 1"):
        check_design(lqg, damping_factor=1)


def test_design_without_model_is_not_checkable(lti):
    t = np.arange(4) * 1e-7
    g = as_gain_design({"K": np.broadcast_to(lti.K, (4, 3, 6)), "L": np.broadcast_to(lti.L, (4, 6, 3)),
                        "t_grid": t, "omega_rad_s": lti.omega_rad_s})
    check = check_design(g)
    assert [s for s, _ in check.problems] == [CheckStatus.NOT_CHECKABLE] and check.bad_input
    assert "carries no model" in check.message()


# --------------------------------------------------------------------------------------------
# saddlectl export-gains
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("fmt", list(FORMATS))
def test_unstable_fixed_point_is_refused(capsys, results, fmt):
    code, out, err = run_cli(capsys, "export-gains", results, "--format", fmt, "--fixed-point", "Q0.2")
    assert code == 1 and out == ""
    one_line(err, "saddlectl: numerical failure: ")
    assert "--fixed-point 'Q0.2'" in err and "is unstable" in err and "nothing written" in err
    assert re.search(r"spectral abscissa \+[0-9.e+]+ /s", err)
    assert written(results) == []


@pytest.mark.parametrize("fmt", ["json", "c-header"])
def test_force_writes_with_one_warning(capsys, results, fmt):
    code, out, err = run_cli(capsys, "export-gains", results, "--format", fmt, "--fixed-point", "Q0.2",
                             "--force")
    assert code == 0 and f"wrote {results / FORMATS[fmt]}" in out
    one_line(err, "saddlectl: warning: ")
    assert "is unstable" in err and "written anyway (--force)" in err
    assert written(results) == sorted([FORMATS[fmt], "gains_fixed_point.json"])
    assert json.loads((results / "gains_fixed_point.json").read_text())["stable"] is False
    if fmt == "json":
        verification = json.loads((results / "gains.json").read_text())["verification"]
        assert verification["forced"] is True and not verification["ok"]
        assert [p["status"] for p in verification["problems"]] == ["quantized-unstable"]
    else:
        assert " * WARNING: written with --force although the closed loop with" in \
            (results / "gains.h").read_text()


@pytest.mark.parametrize("fmt", list(FORMATS))
def test_altered_design_is_refused(capsys, results, fmt):
    def one_entry(k):  # only K[0, 3] changes, so the reported entry does not depend on rounding
        k[..., 0, 3] *= 1.02
        return k

    alter(results, K=one_entry)  # still a stable loop
    code, out, err = run_cli(capsys, "export-gains", results, "--format", fmt)
    assert code == 2 and out == ""
    one_line(err, "saddlectl: error: ")
    assert "the stored K does not follow from the stored Riccati solution (K = R^-1 B' X)" in err
    assert "K[0, 3] deviates by 0.02 (relative)" in err and "nothing written" in err
    assert written(results) == []
    code, out, err = run_cli(capsys, "export-gains", results, "--format", fmt, "--force")
    assert code == 0 and written(results) == [FORMATS[fmt]]
    one_line(err, "saddlectl: warning: ")
    assert "the design was altered after it was computed" in err


def test_stored_plant_off_its_riccati_solution_is_refused(lqg):
    residual = riccati_residual(lqg)
    assert residual.checked and residual.consistent and residual.max_ratio < residual.tolerance / 10
    a = lqg.A.copy()
    a[3, 0] *= 1 + 1e-8  # the gains still follow from X: only the residual shows it
    check = check_design(as_gain_design(lqg, A=a))
    assert [status for status, _ in check.problems] == [CheckStatus.INCONSISTENT] and check.bad_input
    assert "stored design is inconsistent: the Riccati residual" in check.message()
    assert not riccati_residual(as_gain_design(lqg, X=None)).checked


@pytest.mark.parametrize("fmt", ["json", "c-header"])
def test_altered_stored_plant_is_refused(capsys, results, fmt):
    def one_entry(a):  # the rotating-frame curvature along x', 1 % off
        a[..., 3, 0] *= 1.01
        return a

    alter(results, A=one_entry)
    code, out, err = run_cli(capsys, "export-gains", results, "--format", fmt)
    assert code == 2 and out == ""
    one_line(err, "saddlectl: error: ")
    assert "stored design is inconsistent: the Riccati residual (A' X + X A - X B R^-1 B' X + Q = 0) " \
           "of the stored plant" in err and "nothing written" in err
    assert "does not follow" not in err  # K still follows from X
    assert written(results) == []


def test_unstable_stored_design_exits_1(capsys, results):
    # without X and P nothing says the gains were altered, but the loop itself is unstable
    alter(results, K=lambda k: -k, X=None, P=None)
    code, _, err = run_cli(capsys, "export-gains", results, "--format", "json")
    assert code == 1
    one_line(err, "saddlectl: numerical failure: ")
    assert "the closed loop of the stored design is unstable (spectral abscissa +" in err
    assert written(results) == []


def test_q3_is_q0_3_and_most_damping_is_gone(capsys, results):
    code, _, err = run_cli(capsys, "export-gains", results, "--format", "c-header", "--fixed-point", "Q3")
    assert code == 0 and written(results) == ["gains.h", "gains_fixed_point.json"]
    one_line(err, "saddlectl: warning: ")
    assert "--fixed-point 'Q3' (read as Q0.3: 0 integer and 3 fractional bits, 12 nonzero entries " \
           "rounded to zero) removes most of the damping" in err
    rates = [float(v) for v in re.findall(r"from ([0-9.e+-]+) /s to ([0-9.e+-]+) /s", err)[0]]
    assert rates[0] == pytest.approx(3.64e4, rel=0.01) and 0 < rates[1] < 0.1
    report = json.loads((results / "gains_fixed_point.json").read_text())
    assert report["q_format"] == "Q0.3" and report["stable"] is True and report["n_entries_zeroed"] == 12


@pytest.mark.parametrize("spec", ["Q3.x", "3.28", "Q10.60", "Q3.0", "Q"])
def test_bad_fixed_point_spec(capsys, results, spec):
    code, out, err = run_cli(capsys, "export-gains", results, "--format", "npz", "--fixed-point", spec)
    assert code == 2 and out == ""
    one_line(err, "saddlectl: error: --fixed-point: ")
    assert repr(spec) in err and "Qm.n" in err and "'Q3.28'" in err
    assert written(results) == []


def test_a_good_export_has_no_warning(capsys, results):
    code, out, err = run_cli(capsys, "export-gains", results, "--format", "json", "--fixed-point", "Q3.28")
    assert code == 0 and err == ""
    assert "closed loop with the quantised gains stable: True" in out
    verification = json.loads((results / "gains.json").read_text())["verification"]
    assert verification["ok"] and not verification["forced"] and verification["closed_loop_stable"]
    assert [c["checked"] for c in verification["gain_consistency"]] == [True, True]


def test_library_call_raises_the_documented_errors(results):
    with pytest.raises(SolverError, match=r"is unstable .*nothing written"):
        export_checked_gains(results, "mat", fixed_point="Q0.2")
    result = export_checked_gains(results, "mat", fixed_point="Q0.2", force=True)
    assert [p.name for p in result.paths] == ["gains.mat", "gains_fixed_point.json"]
    assert len(result.warnings) == 1 and not result.check.ok
    alter(results, K=lambda k: 2 * k)
    with pytest.raises(ConfigError, match=r"the stored K does not follow"):
        export_checked_gains(results, "json")


def test_console_script_exit_code_and_one_line(results):
    proc = subprocess.run([sys.executable, "-m", "saddlectl.cli", "export-gains", str(results), "--format",
                           "c-header", "--fixed-point", "Q0.2"], capture_output=True, text=True, check=False)
    assert proc.returncode == 1 and proc.stdout == ""
    one_line(proc.stderr, "saddlectl: numerical failure: ")
    assert written(results) == []
