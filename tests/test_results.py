"""Result classes as mappings, dataset variables and ragged series (saddlectl.results)."""

import numpy as np

from saddlectl.results import dataset_variable, padded


def test_padded_fills_after_the_end_of_shorter_arrays():
    out = padded([np.ones((2, 3)), 2 * np.ones((4, 3))])
    assert out.shape == (2, 4, 3)
    assert np.all(np.isnan(out[0, 2:])) and np.all(out[0, :2] == 1) and np.all(out[1] == 2)
    ints = padded([np.array([1, 2]), np.array([3])], fill=-1)
    assert ints.dtype.kind == "i" and ints.tolist() == [[1, 2], [3, -1]]


def test_dataset_variable_carries_units_and_an_optional_long_name():
    assert dataset_variable("x", [1.0], "m") == ("x", [1.0], {"units": "m"})
    assert dataset_variable(("x",), [1.0], long_name="size")[2] == {"units": "1", "long_name": "size"}
