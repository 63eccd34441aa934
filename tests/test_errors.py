"""The statuses of the exception hierarchy: SolverError.status and the grid points' PointStatus."""

import pickle

import numpy as np
import pytest

from saddlectl.control import periodic_dare
from saddlectl.errors import ConfigError, PointStatus, SaddlectlError, SolverError, SolverStatus


def test_solver_error_carries_a_status():
    plain = SolverError("no luck")
    assert plain.status is SolverStatus.FAILED and str(plain) == "no luck"
    named = SolverError("did not converge", status="not converged")
    assert named.status is SolverStatus.NOT_CONVERGED
    assert isinstance(named, SaddlectlError) and isinstance(named, RuntimeError)
    with pytest.raises(ValueError, match="'sometimes'"):
        SolverError("x", status="sometimes")


def test_solver_error_keeps_its_status_through_pickling():
    """A worker process (local pool, Dask) sends the error back pickled."""
    back = pickle.loads(pickle.dumps(SolverError("singular pencil", status=SolverStatus.ILL_POSED)))
    assert type(back) is SolverError and back.status is SolverStatus.ILL_POSED
    assert str(back) == "singular pencil"


def test_a_riccati_failure_says_it_is_ill_posed():
    """An unstable mode that the input does not reach: no stabilising solution exists."""
    a = np.array([[2.0, 0.0], [0.0, 0.5]])
    b = np.array([[0.0], [1.0]])
    with pytest.raises(SolverError, match="not stabilisable") as info:
        periodic_dare([a] * 2, [b] * 2, [np.eye(2)] * 2, [np.eye(1)] * 2)
    assert info.value.status is SolverStatus.ILL_POSED


def test_point_status_texts_round_trip():
    assert PointStatus.OK.describe() == "ok" and PointStatus.OK == "ok"
    text = PointStatus.FAILED.describe("gas.pressure: got -1 (SI), expected a value >= 1e-15")
    assert text == "failed: gas.pressure: got -1 (SI), expected a value >= 1e-15"
    assert PointStatus.of(text) is PointStatus.FAILED
    assert PointStatus.of(PointStatus.NO_DESIGN.describe()) is PointStatus.NO_DESIGN
    assert len(PointStatus.FAILED.describe("x" * 1000)) == 300
    with pytest.raises(ConfigError, match=r"^status: got 'fine', expected one of ok, failed, no design"):
        PointStatus.of("fine")


def test_map_statuses_are_point_statuses():
    from saddlectl.studies.map_tasks import summarize_status

    status = np.array([[PointStatus.OK.describe(), PointStatus.FAILED.describe("task boom")],
                       [PointStatus.OK.describe(), PointStatus.OK.describe()]], dtype=object)
    assert summarize_status(status) == {"n_points": 4, "n_failed": 1, "first_failure": "failed: task boom"}
