"""The ``noise_tolerance`` kind: per-source results along a ``source`` dimension."""

import numpy as np
import pytest

from saddlectl.config.loading import validate
from saddlectl.quantum.gaussian_states import thermal_state
from saddlectl.quantum.normal_modes import normal_modes
from saddlectl.stability import noise_model as nm
from saddlectl.stability.tolerance import white_tolerances
from saddlectl.studies.registry import StudyContext, get_kind


@pytest.fixture(scope="module")
def result(table1):
    kind = get_kind("noise_tolerance")
    params = validate(kind.params_model, {"bands_per_decade": 2, "check": False,
                                          "reference_occupation": 0.0}, prefix="params.")
    ds = kind.compute(table1, params, StudyContext(seed=0, show_progress=False))
    return ds, kind.summarize(ds)


def test_sources_are_a_dimension(result):
    ds, _ = result
    assert ds["source"].values.tolist() == list(nm.SOURCES)
    assert ds["white_tolerance"].dims == ("source",)
    assert ds["white_heating_per_unit_psd"].dims == ("source", "mode")
    assert ds["band_tolerance"].dims == ("source", "band", "mode")
    assert ds["band_ms_limit"].dims == ("source", "band")
    assert not [name for name in ds.data_vars if name.split("_")[0] in ("relative", "rotation", "pointing")]
    assert not [key for key in ds.attrs if key.startswith(tuple(nm.SOURCES))]


def test_summary_keys_read_the_source_dimension(table1, result):
    ds, summary = result
    omega = ds.attrs["omega_rad_s"]
    white = white_tolerances(table1, omega, target_quanta_per_s=ds.attrs["target_heating_quanta_per_s"],
                             reference_covariance=_ground(table1, omega))
    assert summary["rin_tolerance_per_hz"] == white["relative_intensity"].tolerance
    assert summary["phase_noise_tolerance_rad2_per_hz"] == white["rotation_phase"].tolerance
    assert summary["pointing_tolerance_m2_per_hz"] == white["pointing"].tolerance
    assert summary["rin_ms_stability_limit_per_hz"] == white["relative_intensity"].ms_limit
    assert summary["limited_by"] == {s: white[s].limited_by for s in nm.SOURCES}
    assert set(summary["narrow_band_minimum_tolerance"]) == set(nm.SOURCES)


def _ground(model, omega):
    """The ground state of every mode (``reference_occupation: 0``)."""
    state = thermal_state(normal_modes(model, omega), occupations=np.zeros(3))
    return state.state_covariance(frame="rotating")
