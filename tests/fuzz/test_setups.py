"""The fuzzed contract of setup files (issue 26): ``saddlectl info`` answers, refuses or fails on one line.

Hypothesis draws setups from the setup schema (:class:`saddlectl.config.schema.Setup`, walked by
:mod:`tests.fuzz_schema`): ``models/paper_table1.yaml`` with one or two keys changed to a valid,
boundary, huge, tiny, non-finite, wrongly dimensioned or wrongly typed value (optional sections such
as ``detection`` and ``noise.*`` are created by setting one of their keys). ``saddlectl info --json``
exits 0 with strict JSON (no NaN or infinity tokens), or 2 with one line naming a changed key, or 1
with one "numerical failure" line; never with an exception escaping ``main``.

``beam.focusing.model`` is drawn among the paraxial choice and wrong values only: the vectorial
model costs seconds per ``info`` (its field tables), too much for the suite's budget; its numbers
go through the same checks as the paraxial ones.

Budget: the ``ci`` profile of ``tests/conftest.py`` (derandomised) runs :data:`SETUP_EXAMPLES`
examples; ``--hypothesis-profile=long`` searches longer.
"""

from __future__ import annotations

import json

from fuzz_schema import assert_names_a_key, assert_one_line, leaves, set_item, values
from hypothesis import event, given, settings
from hypothesis import strategies as st
from testkit import MODELS

from saddlectl.cli import main
from saddlectl.config.loading import read_yaml
from saddlectl.config.schema import Setup

MODEL = MODELS / "paper_table1.yaml"
#: info calls (about 0.1 s each)
SETUP_EXAMPLES = 4 * settings.default.max_examples
#: keys left out of the draw, with why
LEFT_OUT = {"beam.focusing.model"}  # vectorial: seconds per call (see the module docstring)
LEAVES = tuple(leaf for leaf in leaves(Setup, read_yaml(MODEL)) if leaf.key not in LEFT_OUT)


@st.composite
def setup_changes(draw):
    """One or two distinct setup keys with a value each, as ``{key: value}``."""
    picked = draw(st.lists(st.sampled_from(LEAVES), min_size=1, max_size=2, unique_by=lambda leaf: leaf.key))
    change = {leaf.key: draw(values(leaf)) for leaf in picked}
    if draw(st.booleans()):
        change["beam.focusing.model"] = draw(st.sampled_from(["paraxial", "banana", 1]))
    return change


def strict_json(text: str):
    def refuse(token):
        raise ValueError(f"not JSON: {token}")

    return json.loads(text, parse_constant=refuse)


@settings(max_examples=SETUP_EXAMPLES)
@given(change=setup_changes())
def test_info_answers_refuses_or_fails_on_one_line(change, capsys):
    args = [a for key, value in change.items() for a in ("--set", set_item(key, value))]
    capsys.readouterr()
    code = main(["info", str(MODEL), "--json", "-q", *args])
    out, err = capsys.readouterr()
    event(f"info exit {code}")
    assert code in (0, 1, 2), (code, err)
    if code == 0:
        strict_json(out)
    elif code == 2:
        assert_names_a_key(assert_one_line(err, "error: "), change)
    else:
        assert_one_line(err, "numerical failure: ")
