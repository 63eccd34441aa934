"""The ``field`` kind: one task per saddle angle through ctx.map, the maps of the field model."""

import numpy as np

from saddlectl.config.loading import validate
from saddlectl.physics.field import NUMPY, intensity
from saddlectl.studies.registry import StudyContext, get_kind


def test_each_angle_is_a_task_and_its_map_the_field_model(table1):
    kind = get_kind("field")
    params = validate(kind.params_model, {"thetas_rad": [0.0, 0.5], "n_grid": 11, "n_cut": 11},
                      prefix="params.")
    ctx = StudyContext(seed=0, show_progress=False)
    ds = kind.compute(table1, params, ctx)
    assert list(ctx.task_errors) == ["theta/0", "theta/1"]
    g = ds["x"].values
    xx, yy = np.meshgrid(g, g, indexing="xy")
    for k, theta in enumerate((0.0, 0.5)):
        np.testing.assert_array_equal(ds["intensity_plane"].values[k],
                                      intensity(table1.beam, xx, yy, 0.0, theta, NUMPY))
    # the pattern turns with theta: the two maps differ, the peak intensity does not
    assert not np.allclose(ds["intensity_plane"].values[0], ds["intensity_plane"].values[1])
