"""The fuzzed contract of every study kind (issue 26): what ``validate`` accepts, ``run`` finishes.

For every registered kind, hypothesis draws parameter sets from the kind's own parameter model
(:mod:`tests.fuzz_schema`): the shipped study's smoke parameters with one or two keys changed to a
valid, boundary, huge, tiny, non-finite, swapped, empty or wrongly typed value. ``saddlectl
validate --smoke`` either accepts the set (exit 0) or refuses it on one line naming a changed key
(exit 2), never with an exception escaping ``main``. For the run contract the changes stay cheap
(sizes and times within a factor two of the shipped smoke values, other numbers anywhere in their
range: :func:`tests.fuzz_schema.near_values`): what ``validate`` accepts, ``run --smoke`` finishes
with exit 0 and finite numbers in ``summary.json``, or fails with exit 1 and one line.

Budget: the ``ci`` profile of ``tests/conftest.py`` (derandomised: the same examples on every run)
draws :data:`VALIDATE_EXAMPLES` validate examples and :data:`RUN_EXAMPLES` runs per kind. For a
longer random search: ``python -m pytest --hypothesis-profile=long tests/test_fuzz_studies.py``.
"""

from __future__ import annotations

import json
import math
import tempfile
from functools import cache
from pathlib import Path

import pytest
import yaml
from fuzz_schema import assert_names_a_key, assert_one_line, leaves, near_values, set_item, values
from hypothesis import event, given, settings
from hypothesis import strategies as st
from testkit import STUDIES

from saddlectl.cli import main
from saddlectl.studies.registry import kinds

#: validate examples per kind (cheap: milliseconds each)
VALIDATE_EXAMPLES = 2 * settings.default.max_examples
#: run examples per kind (seconds each)
RUN_EXAMPLES = max(2, settings.default.max_examples // 10)
#: kinds whose smoke run takes ten seconds or more: one run example each (a third of the others')
EXPENSIVE_KINDS = ("lens_vs_paraxial", "quantum_expansion")


@cache
def study_of_kind() -> dict[str, Path]:
    """The first shipped study file (by name) of every kind."""
    found: dict[str, Path] = {}
    for path in sorted(STUDIES.glob("*.yaml")):
        found.setdefault(yaml.safe_load(path.read_text())["kind"], path)
    return found


def smoke_params(path: Path) -> dict:
    data = yaml.safe_load(path.read_text())
    return {**data["params"], **(data.get("smoke") or {})}


@cache
def kind_leaves(kind: str):
    path = study_of_kind()[kind]
    return tuple(leaves(kinds()[kind].params_model, smoke_params(path)))


KINDS = sorted(kinds())


def test_every_kind_has_a_shipped_study():
    assert set(study_of_kind()) == set(KINDS)


def changes(kind: str, draw_value) -> st.SearchStrategy:
    """One or two distinct keys of ``kind`` with a value each, as ``{key: value}``."""
    pool = kind_leaves(kind)

    @st.composite
    def draw(d):
        picked = d(st.lists(st.sampled_from(pool), min_size=1, max_size=2, unique_by=lambda leaf: leaf.key))
        return {f"params.{leaf.key}": d(draw_value(leaf)) for leaf in picked}

    return draw()


def set_arguments(change: dict) -> list[str]:
    return [arg for key, value in change.items() for arg in ("--set", set_item(key, value))]


def validate(study: Path, change: dict, capsys) -> tuple[int, str]:
    capsys.readouterr()
    code = main(["validate", str(study), "--smoke", "-q", *set_arguments(change)])
    return code, capsys.readouterr().err


def finite_numbers(value, where="summary"):
    """Every number of a JSON value, with its place (bools excluded)."""
    if isinstance(value, dict):
        for key, item in value.items():
            yield from finite_numbers(item, f"{where}.{key}")
    elif isinstance(value, list):
        for index, item in enumerate(value):
            yield from finite_numbers(item, f"{where}[{index}]")
    elif isinstance(value, float | int) and not isinstance(value, bool):
        yield where, value


def check_validate(study: Path, change: dict, capsys) -> int:
    code, err = validate(study, change, capsys)
    assert code in (0, 2), (code, err)
    if code == 2:
        assert_names_a_key(assert_one_line(err, "error: "), change)
    return code


@pytest.mark.parametrize("kind", KINDS)
@settings(max_examples=VALIDATE_EXAMPLES)
@given(data=st.data())
def test_validate_accepts_or_names_the_key(kind, data, capsys):
    change = data.draw(changes(kind, values), label="change")
    event(f"validate exit {check_validate(study_of_kind()[kind], change, capsys)}")


def check_run(kind: str, change: dict, capsys) -> None:
    """``validate`` and, if it accepts, ``run --smoke`` of ``kind``'s study with ``change``."""
    study = study_of_kind()[kind]
    if check_validate(study, change, capsys) != 0:
        event("refused by validate")
        return
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        code = main(["run", str(study), "--smoke", "--no-progress", "--out", str(out),
                     *set_arguments(change)])
        err = capsys.readouterr().err
        event(f"run exit {code}")
        assert code in (0, 1), (code, err)
        if code == 1:
            assert_one_line(err, "")
            return
        summary = json.loads(next(out.rglob("summary.json")).read_text())
        bad = [(where, v) for where, v in finite_numbers(summary) if not math.isfinite(v)]
        assert not bad, bad


@pytest.mark.slow
@pytest.mark.parametrize("kind", [k for k in KINDS if k not in EXPENSIVE_KINDS])
@settings(max_examples=RUN_EXAMPLES)
@given(data=st.data())
def test_what_validate_accepts_runs(kind, data, capsys):
    check_run(kind, data.draw(changes(kind, near_values), label="change"), capsys)


@pytest.mark.slow
@pytest.mark.parametrize("kind", EXPENSIVE_KINDS)
@settings(max_examples=max(1, RUN_EXAMPLES // 3))
@given(data=st.data())
def test_what_validate_accepts_runs_expensive_kinds(kind, data, capsys):
    check_run(kind, data.draw(changes(kind, near_values), label="change"), capsys)


# ------------------------------------------------------------------ what the fuzz found, as examples
def test_a_too_slow_rate_names_the_rate(capsys):
    """force_sensitivity: a segment with too few samples names the rate too (it may be the culprit)."""
    study = study_of_kind()["force_sensitivity"]
    code, err = validate(study, {"params.sample_rate_hz": 1e3}, capsys)
    assert code == 2
    assert "params.segment_s" in err and "params.sample_rate_hz = 1000 Hz" in err, err


def test_an_infinite_window_is_refused_on_one_line(capsys):
    """psd: ``segment_s: .inf`` is refused by the schema (it reached the window check: OverflowError)."""
    code, err = validate(study_of_kind()["psd"], {"params.segment_s": math.inf}, capsys)
    assert code == 2 and err.count("\n") == 1 and "params.segment_s: got inf" in err, err


def test_a_line_break_in_a_swept_key_stays_on_one_line(capsys):
    """stability_map: a swept setup key with a carriage return is shown escaped."""
    code, err = validate(study_of_kind()["stability_map"], {"params.x.param": "gas.\rpressure"}, capsys)
    assert code == 2 and "\r" not in err and err.count("\n") == 1, repr(err)
    assert "params.x: param gas.\\rpressure: unknown key" in err, err
