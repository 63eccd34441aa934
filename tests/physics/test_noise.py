"""laser.polarization (linear along an axis or at an angle, circular) and beam.focusing keys."""

import math

import pytest
from testkit import MODELS

from saddlectl import load_model
from saddlectl.errors import ConfigError
from saddlectl.physics.noise import recoil_axis_weights


@pytest.mark.parametrize("value,expected", [("x", "x"), ("circular", "circular"),
                                            ("45 deg", math.pi / 4), (0.3, 0.3)])
def test_polarization_values(value, expected):
    setup = load_model(MODELS / "paper_table1.yaml", {"laser.polarization": value}).setup
    assert setup.laser.polarization == pytest.approx(expected) if isinstance(expected, float) \
        else setup.laser.polarization == expected


@pytest.mark.parametrize("value", ["z", True, "3 m"])
def test_bad_polarization_is_one_line_naming_the_key(value):
    with pytest.raises(ConfigError, match=r"laser\.polarization: got") as info:
        load_model(MODELS / "paper_table1.yaml", {"laser.polarization": value})
    assert "\n" not in str(info.value)


def test_recoil_weights_of_any_polarisation():
    """<n n^T> = (2 I - p p^T)/5 of a dipole along p, plus the absorbed photon's kick along z."""
    assert recoil_axis_weights("x") == pytest.approx((0.2, 0.4, 1.4))
    assert recoil_axis_weights("y") == pytest.approx((0.4, 0.2, 1.4))
    assert recoil_axis_weights(math.pi / 4) == pytest.approx((0.3, 0.3, 1.4))
    assert recoil_axis_weights("circular") == pytest.approx((0.3, 0.3, 1.4))
    for psi in (0.1, 1.0, 2.5):  # the emitted share sums to 1 for every polarisation
        assert sum(recoil_axis_weights(psi)) == pytest.approx(2.0)


def test_focusing_keys():
    setup = load_model(MODELS / "paper_table1.yaml").setup
    assert setup.beam.focusing.model == "paraxial"
    with pytest.raises(ConfigError, match=r"beam\.focusing\.filling_factor"):
        load_model(MODELS / "paper_table1.yaml", {"beam.focusing.filling_factor": -1})
    with pytest.raises(ConfigError, match=r"beam\.focusing\.model"):
        load_model(MODELS / "paper_table1.yaml", {"beam.focusing.model": "exact"})
