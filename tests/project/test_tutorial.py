"""The tutorial "Your own trap" (docs/tutorial.rst) runs as written, and its numbers are the code's.

Its shell commands run in order in an empty folder (the ``saddlectl`` of this environment), its
setup is the YAML block of the page, its Python block runs at the end; the numbers the text quotes
are checked against what the commands computed.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from testkit import ROOT

TUTORIAL = ROOT / "docs" / "tutorial.rst"


def blocks(language: str) -> list[str]:
    """The code blocks of the page in ``language``, dedented, in order."""
    text = TUTORIAL.read_text(encoding="utf-8")
    found = re.findall(rf"^\.\. code-block:: {language}\n\n((?:   .*\n|\n)+)", text, re.MULTILINE)
    return ["\n".join(line[3:] for line in block.rstrip("\n").splitlines()) for block in found]


def commands() -> list[str]:
    """Every shell command of the page (continuation lines joined)."""
    lines = "\n".join(blocks("bash")).replace("\\\n", " ").splitlines()
    return [line.strip() for line in lines if line.strip() and not line.lstrip().startswith("#")]


@pytest.fixture(scope="module")
def walked(tmp_path_factory):
    """Run the tutorial in an empty folder; the output of each command."""
    folder = tmp_path_factory.mktemp("tutorial")
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    assert shutil.which("saddlectl", path=env["PATH"]), "the saddlectl command of this environment"
    out = {}
    for i, command in enumerate(commands()):
        if i == 1:  # after init: the setup of section 2
            (folder / "mytrap" / "models" / "lab.yaml").write_text(blocks("yaml")[0] + "\n")
        proc = subprocess.run(["bash", "-c", command], cwd=folder, env=env, capture_output=True,
                              text=True, timeout=300)
        assert proc.returncode == 0, f"{command}: {proc.stderr}"
        out[command] = proc
    python = subprocess.run([sys.executable, "-c", blocks("python")[0]], cwd=folder, env=env,
                            capture_output=True, text=True, timeout=300)
    assert python.returncode == 0, python.stderr
    return folder, out


def test_the_tutorial_runs_as_written(walked):
    folder, out = walked
    assert len(out) == 9
    assert (folder / "mytrap" / "results" / "lab_stability" / "eigenvalues_vs_omega.png").is_file()
    assert any("only valid for NA <= 0.5" in p.stderr for p in out.values())
    assert any("saddle               no: the focal-plane curvature traps along both x' and y'" in p.stdout
               for p in out.values())


def test_the_numbers_it_quotes_are_the_codes(walked):
    folder, out = walked
    info = subprocess.run([sys.executable, "-m", "saddlectl.cli", "info", "--json",
                           str(folder / "mytrap" / "models" / "lab.yaml")],
                          capture_output=True, text=True, timeout=120)
    derived = json.loads(info.stdout)
    text = " ".join(TUTORIAL.read_text(encoding="utf-8").split())
    quoted = {
        "w0 = 753 nm": derived["waist_m"] * 1e9,
        "n = 1.4496": derived["refractive_index"],
        "7.75 fg": derived["mass_kg"] * 1e18,
        "γ = 4.13e3": derived["damping_rate_per_s"],
        "ω_x/2π = 159.6 kHz": derived["omega_x_hz"] / 1e3,
        "ω_y/2π = 266.2 kHz": derived["omega_y_hz"] / 1e3,
        "ω_z/2π = 47.9 kHz": derived["omega_z_hz"] / 1e3,
        "z_eq = 842 nm": derived["z_eq_m"] * 1e9,
        "Ω_c/2π = 266.2 kHz": derived["omega_c_hz"] / 1e3,
    }
    for phrase, value in quoted.items():
        assert phrase in text, phrase
        literal = re.findall(r"\d+\.?\d*(?:e\d+)?", phrase.split("=")[-1])[-1]
        number = float(literal)
        digits = len(literal.split("e")[0].replace(".", "").lstrip("0"))
        assert value == pytest.approx(number, rel=10 ** (1 - digits)), phrase  # to the digits quoted
    summary = json.loads((folder / "mytrap" / "results" / "lab_stability" / "summary.json").read_text())
    assert summary["first_stable_omega_ratio_on_grid"] == pytest.approx(0.67)
    na08 = next(p.stdout for c, p in out.items() if c.endswith("numerical_aperture=0.8"))
    omega_c = re.search(r"omega_c_rad_s +(\S+) rad/s", na08).group(1)
    assert float(omega_c) / (2e3 * math.pi) == pytest.approx(841, rel=2e-3)  # "Ω_c/2π = 841 kHz"
