"""``export-mpc`` states what its C solver can do in real time (manifest) and ships the affine law."""

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from saddlectl.cli import main

STUDIES = Path(__file__).resolve().parents[2] / "studies"
COMPILER = shutil.which("cc") or shutil.which("gcc")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    root = tmp_path_factory.mktemp("mpc_rt")
    assert main(["run", str(STUDIES / "expansion_mpc.yaml"), "--smoke", "--no-progress", "--out",
                 str(root)]) == 0
    out = root / "c"
    assert main(["export-mpc", str(root / "expansion_mpc"), "--out", str(out)]) == 0
    return out, json.loads((out / "manifest.json").read_text())


def test_manifest_states_worst_case_times_and_real_time(exported):
    _, manifest = exported
    fs = 4e6  # studies/expansion_mpc.yaml
    assert manifest["sample_period_s"] == pytest.approx(1 / fs, rel=1e-12)
    assert 0.0 <= manifest["certified_fraction"] <= 1.0
    if COMPILER is None:
        assert manifest["worst_case_solve_s"] is None and manifest["real_time"] is None
        return
    worst = manifest["worst_case_solve_s"]
    assert {"certified", "affine"} <= set(worst)
    assert all(manifest["median_solve_s"][k] <= worst[k] for k in worst)
    solver = [v for k, v in worst.items() if k != "affine"]
    assert manifest["real_time"] is (max(solver) <= manifest["sample_period_s"])
    assert manifest["real_time_affine"] is (worst["affine"] <= manifest["sample_period_s"])


def test_affine_law_is_the_clipped_unconstrained_optimum(exported):
    if COMPILER is None:
        pytest.skip("no C compiler")
    out, manifest = exported
    exe = out / "mpc"
    subprocess.run([COMPILER, "-O2", "-std=c99", "-o", str(exe), str(out / "main.c"),
                    str(out / "saddlectl_mpc.c"), "-lm"], check=True)
    rng = np.random.default_rng(3)
    lines = []
    for k in range(0, manifest["samples"], max(1, manifest["samples"] // 10)):
        for scale in (1e-12, 1e-7):  # tiny states: certified; large: the force limit binds
            x = rng.standard_normal(6) * np.array([scale] * 3 + [scale * 1e6] * 3)
            lines.append(f"{k} " + " ".join(repr(float(v)) for v in x))
    text = "\n".join(lines) + "\n"
    full = subprocess.run([str(exe)], input=text, capture_output=True, text=True, check=True)
    affine = subprocess.run([str(exe), "--affine"], input=text, capture_output=True, text=True,
                            check=True)
    limit = manifest["force_limit_N"]
    assert len(full.stdout.splitlines()) == len(lines)
    statuses = set()
    for a, b in zip(full.stdout.splitlines(), affine.stdout.splitlines(), strict=True):
        fa, sa = np.array(a.split()[:3], float), int(a.split()[3])
        fb, sb = np.array(b.split()[:3], float), int(b.split()[3])
        statuses.add(sa)
        assert np.all(np.abs(fb) <= limit * (1 + 1e-12))
        if sa == 0:  # certified: both are the unconstrained optimum, bit for bit
            assert sb == 0 and np.array_equal(fa, fb)
        elif sa == 2:
            assert sb == 2
        else:
            assert sb == 3
    assert 0 in statuses and statuses & {1, -1}  # both paths exercised


@pytest.mark.skipif(not os.environ.get("SADDLECTL_DAQP_SRC"),
                    reason="set SADDLECTL_DAQP_SRC to DAQP's csrc folder (its sdist or GitHub)")
def test_daqp_build_solves_the_constrained_qps_as_the_interior_point(exported, tmp_path):
    out, manifest = exported
    daqp = Path(os.environ["SADDLECTL_DAQP_SRC"])
    run = subprocess.run(["make", "-C", str(out), "mpc", "mpc_daqp", f"DAQP={daqp}"],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    rng = np.random.default_rng(8)
    text = "".join(f"{k} " + " ".join(repr(float(v)) for v in
                                      rng.standard_normal(6) * np.array([3e-9] * 3 + [3e-3] * 3))
                   + "\n" for k in range(manifest["samples"]))
    ip = subprocess.run([str(out / "mpc")], input=text, capture_output=True, text=True).stdout
    dq = subprocess.run([str(out / "mpc_daqp"), "--daqp"], input=text, capture_output=True,
                        text=True).stdout
    solved = 0
    for a, b in zip(ip.splitlines(), dq.splitlines(), strict=True):
        if a.split()[3] == "1":  # the interior point converged: DAQP (status 4) agrees
            solved += 1
            assert b.split()[3] == "4"
            diff = np.abs(np.array(a.split()[:3], float) - np.array(b.split()[:3], float))
            assert np.max(diff) < 1e-6 * manifest["force_limit_N"]
    assert solved > 0
