"""The ``stability`` kind: the rotating-frame eigenvalues per rate, one task each through ctx.map."""

import numpy as np

from saddlectl.config.loading import validate
from saddlectl.studies.executors import LocalPoolExecutor
from saddlectl.studies.kinds.stability import EigenvaluePoint, eigenvalue_task
from saddlectl.studies.payloads import setup_json
from saddlectl.studies.registry import StudyContext, get_kind


def test_each_rate_is_a_task_and_the_eigenvalues_are_the_direct_ones(table1):
    kind = get_kind("stability")
    params = validate(kind.params_model, {"omega_ratio_min": 0.5, "omega_ratio_max": 2.0, "n_omega": 7},
                      prefix="params.")
    ctx = StudyContext(seed=0, show_progress=False)
    ds = kind.compute(table1, params, ctx)
    assert list(ctx.task_errors) == [f"omega/{i}" for i in range(7)]
    assert all(error is None for error in ctx.task_errors.values())
    for i, ratio in enumerate(ds["omega_ratio"].values):
        values = np.linalg.eigvals(table1.rotating_frame_matrices(ratio * table1.omega_c_closed_form())[0])
        np.testing.assert_array_equal(ds["eigenvalue_real"].values[i], np.sort(values.real)[::-1])
    assert ds["stable"].values.tolist() == (ds["max_real_part"].values < 0).tolist()
    assert not ds["stable"].values[0] and ds["stable"].values[-1]  # 0.5 and 2 Omega_c


def test_a_rate_computed_in_a_worker_is_the_same(table1):
    point = EigenvaluePoint(setup_json(table1), 1.5 * table1.omega_c_closed_form())
    with LocalPoolExecutor(1) as pool:
        (_, remote), = pool.run(eigenvalue_task, [point])
    np.testing.assert_array_equal(remote, eigenvalue_task(point))
