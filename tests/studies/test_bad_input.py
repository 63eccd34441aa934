"""Bad input is refused before computing, with one line naming the key; results are never lost.

CLI cases run the console script in a subprocess and check the exit code, a single line on stderr
and the absence of a traceback (issue 12 of the tracker).
"""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from pydantic import BaseModel
from testkit import MODELS, ROOT, STUDIES

from saddlectl.cli import main
from saddlectl.config.loading import parse_yaml
from saddlectl.errors import ConfigError, ConfigWarning
from saddlectl.studies import runner
from saddlectl.studies.executors import Checkpoint, check_scheduler_address
from saddlectl.studies.registry import kinds

TABLE1 = MODELS / "paper_table1.yaml"
QUICK = STUDIES / "quickstart.yaml"


def cli(*args, cwd=ROOT, timeout=120):
    """Run ``python -m saddlectl.cli ARGS``; returns (exit code, stdout, stderr)."""
    env = {**os.environ, "MPLBACKEND": "Agg"}
    done = subprocess.run([sys.executable, "-m", "saddlectl.cli", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout, env=env, check=False)
    return done.returncode, done.stdout, done.stderr


def assert_one_line_error(code, err, *needles, exit_code=2):
    assert code == exit_code, err
    assert "Traceback" not in err, err
    assert err.count("\n") == 1 and err.startswith("saddlectl: error: "), err
    for needle in needles:
        assert needle in err, (needle, err)


# ------------------------------------------------------------------ 1. one run per results folder
def test_second_run_into_a_busy_folder_refuses(tmp_path, capsys):
    study = STUDIES / "map_ellipticity.yaml"
    args = ["run", str(study), "--smoke", "--no-progress", "--out", str(tmp_path),
            "--set", "params.x.num=4"]
    assert main(args) == 0
    ck = tmp_path / "map_ellipticity" / runner.CHECKPOINT_FILE
    before = ck.read_text()
    # another run holds the folder (the lock a run takes, held here by this process)
    with runner.results_folder(tmp_path / "map_ellipticity"):
        code, _, err = cli(*args)
        assert_one_line_error(code, err, "--out:", "is in use by another run", f"pid {os.getpid()}")
    assert ck.read_text() == before  # the refused run touched nothing
    lines = before.splitlines()
    assert '"fingerprint"' in lines[0] and all('"key"' in line for line in lines[1:])
    # the folder is free again: --resume reuses every column of the finished run
    capsys.readouterr()
    assert main([*args, "--resume"]) == 0
    from saddlectl.io.datasets import read_dataset

    resumed = read_dataset(tmp_path / "map_ellipticity" / "results.nc").attrs["resumed_tasks"]
    assert resumed == len(lines) - 1 > 0


def test_checkpoint_header_and_corrupt_records(tmp_path):
    path = tmp_path / "c.jsonl"
    ck = Checkpoint(path, "abc")
    ck.record("a", 1.0)
    ck.record("b", [1, 2])
    lines = path.read_text().splitlines()
    assert lines[0].startswith('{"fingerprint": "abc"')
    # corrupt records (valid JSON, no value; a bad array; no checksum) are recomputed, with one
    # note that leaves out the last line cut short by an interruption; not a KeyError
    with path.open("a") as fh:
        fh.write('{"key": "c"}\n{"key": "d", "value": {"__ndarray__": [1]}}\n{"key": "e", "val')
    with pytest.warns(ConfigWarning, match=r"c\.jsonl: 2 of 5 task records are damaged or were "
                                           "edited"):
        back = Checkpoint(path, "abc", resume=True)
    assert back.done == {"a": 1.0, "b": [1, 2]} and back.loaded == 2
    assert path.read_text().splitlines()[1:] == lines[1:]  # rewritten without the damage
    for text, needle in (("", None), ("garbage\n", "no checkpoint header"),
                         ('{"key": "a", "value": 1}\n', "no checkpoint header")):
        path.write_text(text)
        if needle is None:
            assert Checkpoint(path, "abc", resume=True).done == {}
        else:
            with pytest.raises(Exception, match=needle):
                Checkpoint(path, "abc", resume=True)


# ---------------------------------------------------------------------- 2. the command line wins
def test_set_params_wins_over_smoke(tmp_path):
    prepared = runner.prepare(QUICK, {"params.n_omega": 7}, smoke=True)
    assert prepared.params.n_omega == 7
    assert runner.prepare(QUICK, {}, smoke=True).params.n_omega == 31
    nested = runner.prepare(STUDIES / "map_ellipticity.yaml", {"params.x.num": 3}, smoke=True)
    assert nested.params.x.num == 3 and nested.params.y.num == 11  # rest of the smoke block kept


# -------------------------------------------------------------------------- 3. an unusable --out
def test_unusable_out_is_refused_before_computing(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = cli("run", QUICK, "--smoke", "--no-progress", "--out", blocker)
    assert_one_line_error(code, err, "--out:", str(blocker), "is not a directory")
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "quickstart").write_text("in the way")
    code, _, err = cli("run", QUICK, "--smoke", "--no-progress", "--out", tmp_path / "out")
    assert_one_line_error(code, err, "--out:", "quickstart", "is not a directory")

    # a read-only file system (simulated: the write probe fails with EROFS): nothing computed
    computed = []
    prepared = runner.prepare(QUICK, smoke=True)
    prepared = dataclasses.replace(prepared, kind=dataclasses.replace(
        prepared.kind, compute=lambda *a: computed.append(1)))

    def read_only(self, data):
        raise OSError(30, "Read-only file system")

    monkeypatch.setattr(Path, "write_bytes", read_only)
    with pytest.raises(ConfigError, match=r"^--out: cannot write to .*ro/quickstart \(Read-only file"):
        runner.run(prepared, tmp_path / "ro", show_progress=False)
    assert not computed


def test_full_disk_at_the_final_write_keeps_the_checkpoint(tmp_path, monkeypatch, capsys):
    def full(ds, path):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(runner, "write_dataset", full)
    study = STUDIES / "map_ellipticity.yaml"
    assert main(["run", str(study), "--smoke", "--no-progress", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left on device" in err and "--resume" in err
    assert len((tmp_path / "map_ellipticity" / runner.CHECKPOINT_FILE).read_text().splitlines()) > 1


# ------------------------------------------------------------------------- 4. and 8. YAML reading
def test_yaml_numbers_duplicates_and_encoding(tmp_path):
    data = parse_yaml("a: 1e-3\nb: 1e-7\nc: 1.5e-7\nd: 2E+5\ne: '1e-3'\nf: .inf\n")
    assert data == {"a": 1e-3, "b": 1e-7, "c": 1.5e-7, "d": 2e5, "e": "1e-3", "f": float("inf")}
    assert runner.prepare(QUICK, {"gas.pressure": 1e-3}).setup.gas.pressure == 1e-3
    plain = tmp_path / "plain.yaml"
    plain.write_text(TABLE1.read_text(encoding="utf-8").replace("pressure: 10 mbar", "pressure: 1e-3"),
                     encoding="utf-8")
    code, _out, err = cli("info", plain, "--json", "--set", "particle.radius=1e-7")
    assert code == 0, err

    dup = tmp_path / "dup.yaml"
    dup.write_text(TABLE1.read_text(encoding="utf-8") + "name: again\n", encoding="utf-8")
    code, _, err = cli("info", dup)
    assert_one_line_error(code, err, "duplicate key 'name'")

    latin = tmp_path / "latin1.yaml"
    latin.write_bytes(TABLE1.read_text(encoding="utf-8").replace("Table I", "Tabl\u00e9").encode("latin-1"))
    code, _, err = cli("info", latin)
    assert_one_line_error(code, err, "latin1.yaml: not UTF-8 text")
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump({"name": "s", "kind": "stability", "model": str(latin)}))
    code, _, err = cli("validate", study)
    assert_one_line_error(code, err, "not UTF-8 text")


# ------------------------------------------------------- 5. and 6. validate checks what run needs
@pytest.mark.parametrize(("study", "override", "needles"), [
    ("map_ellipticity", "params.x.stop=0.95", ["params.x.stop", "beam.ellipticity = 0.95"]),
    ("map_omega_pressure", "params.x.start=-1 mbar", ["params.x", "positive"]),
    ("map_omega_pressure", "params.x.scale=linear", []),  # valid: control case
    ("paper_fig4_regimes", "params.omega_ratios=[0.5, .nan]", ["params.omega_ratios.1"]),
    ("paper_fig9_lqg_cooling", "params.input_weights=[100, -1]", ["params.input_weights.1"]),
    ("paper_fig9_lqg_cooling", "params.input_weights=[.nan]", ["params.input_weights.0"]),
    ("quickstart", "params.omega_ratio_min=4", ["params.omega_ratio_min", "omega_ratio_max"]),
    ("quickstart", "executor.kind=dask", ["executor.address"]),
    ("quickstart", "beam.modes=[{p: 0, l: 0, amplitude: 1}]", ["beam.modes", "no saddle"]),
    ("paper_fig4_regimes", "beam.modes.0.amplitude=0", ["beam.modes", "no saddle"]),
    ("quickstart", "particle.radius=600 nm", ["particle.radius", "waist"]),
    ("quickstart", "laser.waist=400 nm", ["laser.waist", "diffraction limit"]),
    ("quickstart", "laser.power=5 kW", ["laser.power", "at most"]),
    ("quickstart", "beam.modes.-1.amplitude=0.5", ["beam.modes.-1", "index 0..2"]),
    ("quickstart", "params.n_omega=-4", ["params.n_omega: got -4, expected"]),
])
def test_validate_refuses_what_run_cannot_use(study, override, needles):
    code, _out, err = cli("validate", STUDIES / f"{study}.yaml", "--set", override)
    if not needles:
        assert code == 0, err
        return
    assert_one_line_error(code, err, *needles)
    assert "np.float64" not in err


def test_smoke_infinity_is_refused(capsys):
    code = main(["validate", str(STUDIES / "paper_fig9_lqg_cooling.yaml"), "--smoke",
                 "--set", "params.duration_s=.inf"])
    err = capsys.readouterr().err
    assert code == 2 and "params.duration_s: got inf, expected a finite number" in err


def test_warnings_name_the_key_on_one_line():
    code, _, err = cli("validate", QUICK, "--set", "particle.radius=300 nm")
    assert code == 0
    size, follows = err.strip().splitlines()  # the dipole regime, and what the mass did
    assert size.startswith("saddlectl: warning: particle.radius: size parameter")
    assert follows.startswith("saddlectl: warning: particle.mass follows: 2.08e-16 kg from "
                              "particle.radius 3e-07 m at the file's density 1839 kg/m^3")


def _numeric_fields(model: type[BaseModel], prefix=""):
    for name, field in model.model_fields.items():
        ann = field.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            yield from _numeric_fields(ann, f"{prefix}{name}.")
        elif ann is float or ann == (float | None):
            yield prefix + name


@pytest.mark.parametrize("study", sorted(p.stem for p in STUDIES.glob("*.yaml")))
def test_every_study_validates_and_refuses_invalid_values(study, capsys):
    """Every shipped study validates, and refuses a set of invalid --set values, naming the key."""
    path = STUDIES / f"{study}.yaml"
    assert main(["validate", str(path)]) == 0
    assert main(["validate", str(path), "--smoke"]) == 0
    capsys.readouterr()
    kind = runner.prepare(path, smoke=True).kind
    bad = {"params.no_such_key": ("1", "params.no_such_key: unknown key"),
           "seed": ("-1", "seed"),
           "gas.pressure": ("-1 mbar", "gas.pressure"),
           "particle.radius": ("3 kg", "particle.radius"),
           "laser.power": ("nan", "laser.power"),
           "beam.modes.7.amplitude": ("1", "beam.modes.7")}
    for field in list(_numeric_fields(kind.params_model))[:6]:
        bad[f"params.{field}"] = (".nan", f"params.{field}")
    for key, (value, needle) in bad.items():
        code = main(["validate", str(path), "--smoke", "--set", f"{key}={value}"])
        err = capsys.readouterr().err
        assert code == 2, (key, value, err)
        assert needle in err and err.count("\n") == 1, (key, err)


# --------------------------------------------------------------------------------- 10. the rest
def test_malformed_scheduler_address_fails_at_once():
    for bad in ("tcp://", "localhost", "tcp://host:99999", "http//x:1"):
        with pytest.raises(Exception, match="expected a scheduler address"):
            check_scheduler_address(bad)
    start = time.monotonic()
    code, _, err = cli("run", QUICK, "--smoke", "--no-progress", "--scheduler", "tcp:/oops")
    assert_one_line_error(code, err, "--scheduler", "tcp:/oops")
    assert time.monotonic() - start < 30  # no 45 s connection attempt


def test_workers_are_used_under_smoke(tmp_path, capsys):
    study = STUDIES / "map_ellipticity.yaml"
    assert main(["run", str(study), "--smoke", "--no-progress", "--out", str(tmp_path),
                 "--workers", "2"]) == 0
    from saddlectl.io.datasets import read_dataset

    assert "local process pool (2 workers)" in read_dataset(
        tmp_path / "map_ellipticity" / "results.nc").attrs["executor"]


def test_sigterm_stops_a_pool_run_and_its_workers(tmp_path):
    study = STUDIES / "map_ellipticity.yaml"
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.Popen([sys.executable, "-m", "saddlectl.cli", "run", str(study), "--no-progress",
                             "--out", str(tmp_path), "--workers", "2", "--set", "params.x.num=40"],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    ck = tmp_path / "map_ellipticity" / runner.CHECKPOINT_FILE
    deadline = time.monotonic() + 120
    while not (ck.is_file() and len(ck.read_text().splitlines()) >= 2) and time.monotonic() < deadline:
        time.sleep(0.1)
    children = _children(proc.pid)
    assert children, "the pool has no worker processes"
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err
    deadline = time.monotonic() + 10
    while any(_alive(pid) for pid in children) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(pid) for pid in children)
    assert len(ck.read_text().splitlines()) >= 2  # finished columns stay on disk


def _children(pid: int) -> list[int]:
    """Descendant pids of ``pid`` (from /proc)."""
    found, frontier = [], [pid]
    while frontier:
        parent = frontier.pop()
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                fields = stat.read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == parent:
                child = int(stat.parent.name)
                found.append(child)
                frontier.append(child)
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_every_registered_kind_is_shipped():
    shipped = {yaml.safe_load((STUDIES / f).read_text())["kind"] for f in os.listdir(STUDIES)}
    assert shipped <= set(kinds())


# ------------------------------------------------------------- 7. the simulator's own arguments
@pytest.mark.parametrize(("override", "match"), [
    ({"omega": float("nan")}, "got nan, expected a finite"),
    ({"omega": float("inf")}, "got inf, expected a finite"),
    ({"dt_s": float("nan")}, r"^dt_s: got nan, expected a finite time > 0 s"),
    ({"dt_s": 1e-5, "duration_s": 1e-4}, r"^dt_s: got 1e-05 s, too large .* needs dt_s <= 1.1\de-07 s"),
    ({"n_particles": 2.5}, r"^n_particles: got 2.5, expected an integer >= 1"),
    ({"seed": -1}, r"^seed: got -1, expected an integer >= 0"),
    ({"duration_s": 1e-9}, r"^duration_s: got 1e-09 s, shorter than one step"),
])
def test_simulate_refuses_what_it_cannot_integrate(table1, override, match):
    import saddlectl

    args = {"omega": 1.5 * table1.omega_c_closed_form(), "duration_s": 1e-6, "dt_s": 2e-9,
            "n_particles": 2, "seed": 0, **override}
    with pytest.raises(ConfigError, match=match):
        saddlectl.simulate(table1, **args)


# ------------------------------------------------------ issue 26.5: study names stay inside --out
@pytest.mark.parametrize("name", ["..", ".", ".hidden", "-x", "a/b", "../escape", "a" * 101])
def test_a_study_name_cannot_leave_out(tmp_path, capsys, name):
    out = tmp_path / "out"
    code = main(["run", str(QUICK), "--smoke", "--out", str(out), "--set", f"name={name}"])
    err = capsys.readouterr().err
    assert_one_line_error(code, err, "quickstart.yaml: name: got ", "expected a folder name")
    assert list(tmp_path.iterdir()) == []  # nothing written, inside --out or beside it


@pytest.mark.parametrize("name", ["..", ".", "a/b", "../escape", "/absolute"])
def test_the_runner_checks_the_folder_itself(tmp_path, name):
    with pytest.raises(ConfigError, match=r"^name: got .*, expected a folder name inside --out"):
        runner.study_folder(tmp_path / "out", name)


def test_a_plain_study_name_is_accepted(tmp_path):
    prepared = runner.prepare(QUICK, {"name": "my.study-1_b"}, smoke=True)
    assert runner.study_folder(tmp_path, prepared.study.name) == tmp_path / "my.study-1_b"


# ------------------------------------------- issue 26.2: small files that used to hang the CLI
def test_small_files_that_expand_or_nest_are_refused_on_one_line(tmp_path):
    laughs = tmp_path / "laughs.yaml"  # 10**9 strings from 600 bytes
    laughs.write_text('l0: &l0 "lol"\n' + "".join(
        f"l{i}: &l{i} [{', '.join([f'*l{i - 1}'] * 10)}]\n" for i in range(1, 10)) + "name: *l9\n")
    deep = tmp_path / "deep.yaml"
    deep.write_text("name: " + "[" * 5000 + "]" * 5000 + "\n")
    key = tmp_path / "key.yaml"
    key.write_text(TABLE1.read_text(encoding="utf-8") + "? [a, b]\n: 1\n")
    for path, problem in [(laughs, "more than 100000 values"), (deep, "nested more than 100 deep"),
                          (key, "got a list as a mapping key")]:
        code, _, err = cli("info", path, timeout=60)
        assert_one_line_error(code, err, f"{path}: line ", problem)
        study = tmp_path / f"study_{path.stem}.yaml"
        study.write_text(yaml.safe_dump({"name": "s", "kind": "stability", "model": str(path)}))
        code, _, err = cli("validate", study, timeout=60)
        assert_one_line_error(code, err, problem)
