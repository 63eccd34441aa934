"""What the expansion kinds share (saddlectl.studies.expansion_setup)."""

from __future__ import annotations

import math

import pytest
from pydantic import ValidationError

from saddlectl.studies.expansion_setup import InitialParams, ObjectiveParams


def test_direction_is_within_one_turn():
    """A direction beyond a turn (fuzz: 1e300 rad) is refused by the schema, not by the search."""
    assert ObjectiveParams(direction_rad=-2 * math.pi).direction_rad == -2 * math.pi
    with pytest.raises(ValidationError, match="direction_rad"):
        ObjectiveParams(direction_rad=1e300)


def test_a_thermal_start_needs_its_temperature():
    """Refused by the schema (fuzz: validate accepted it, the run refused it)."""
    assert InitialParams(kind="thermal", temperature_K=300.0).temperature_K == 300.0
    with pytest.raises(ValidationError, match="temperature_K: got None"):
        InitialParams(kind="thermal")
