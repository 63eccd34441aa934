"""The task payloads of ``lens_vs_paraxial`` (saddlectl.studies.lens_tasks)."""

import pickle

import numpy as np

from saddlectl.studies.lens_tasks import FOCUS_FIELDS, LensTask, lens_task


def test_a_point_whose_setup_is_refused_is_a_failed_status(table1):
    task = LensTask(table1.setup.model_dump_json(), (("beam.focusing.filling_factor", 100.0),),
                    (1.0, 1.5), True)
    out = lens_task(pickle.loads(pickle.dumps(task)))
    assert set(out) == set(FOCUS_FIELDS)
    assert out["status"].startswith("failed: beam.focusing.filling_factor")
    assert np.isnan(out["growth_per_s"]).all() and len(out["growth_per_s"]) == 2


def test_a_paraxial_point_is_the_rigid_closed_form(table1):
    out = lens_task(LensTask(table1.setup.model_dump_json(), (), (1.5,), True))
    assert out["status"] == "ok"
    assert out["omega_c_floquet_rad_s"] == out["omega_c_rad_s"] == table1.omega_c_closed_form()
