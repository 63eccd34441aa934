"""The setup values a calibration fits: dotted setup keys, checked numeric, and the models they give.

A free key is any numeric value of the setup's validated dump (``laser.power``, ``gas.pressure``,
``beam.modes.1.amplitude``, ``beam.focusing.filling_factor``, ``beam.ellipticity``,
``particle.radius``, ...), in SI. The fit moves ``log(value / start)``; the models at the points
it asks for are built through the config layer's overrides (so a radius drags the mass along as
in ``--set``) and memoised.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np

from saddlectl.config.loading import validate_setup
from saddlectl.errors import ConfigError, ConfigWarning
from saddlectl.model import TrapModel

__all__ = ["DEFAULT_FREE_KEYS", "FreeKeys"]

#: the setup keys fitted when none are named
DEFAULT_FREE_KEYS = ("laser.power", "gas.pressure")


def _lookup(data, key: str):
    node = data
    for part in key.split("."):
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        else:
            raise ConfigError(f"--free: {key!r} is not a key of the setup (at {part!r}); expected a "
                              "numeric setup key such as laser.power or beam.modes.1.amplitude")
    return node


class FreeKeys:
    """The free setup keys of a fit, their start values and the models at other values.

    Parameters
    ----------
    model : TrapModel
        The setup at the start values.
    keys : sequence of str
        Dotted setup keys, each numeric (and nonzero: the fit moves its logarithm).

    Raises
    ------
    ConfigError
        A key that is missing, repeated, not a number, or zero.
    """

    def __init__(self, model: TrapModel, keys: Sequence[str]):
        keys = tuple(keys)
        if not keys:
            raise ConfigError("--free: got no key, expected at least one numeric setup key")
        if len(set(keys)) != len(keys):
            raise ConfigError(f"--free: got {','.join(keys)}, expected each key once")
        self.base = model.setup.model_dump(mode="json")
        start = []
        for key in keys:
            value = _lookup(self.base, key)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ConfigError(f"--free: {key} is {value!r}, expected a numeric setup value")
            if value == 0 or not math.isfinite(value):
                raise ConfigError(f"--free: {key} is {value!r}, expected a finite nonzero value "
                                  "(the fit moves its logarithm; --set a start value)")
            start.append(float(value))
        self.keys = keys
        self.start = np.array(start)
        self._models: dict[bytes, TrapModel] = {np.zeros(len(keys)).tobytes(): model}

    def values(self, log_ratio) -> np.ndarray:
        """SI values at ``log(value / start)`` = ``log_ratio``."""
        return self.start * np.exp(np.asarray(log_ratio, float))

    def model(self, log_ratio) -> TrapModel:
        """The setup with the free keys at ``start * exp(log_ratio)`` (memoised).

        Raises
        ------
        ConfigError
            If the values make an invalid setup.
        """
        log_ratio = np.asarray(log_ratio, float)
        tag = log_ratio.tobytes()
        if tag not in self._models:
            overrides = dict(zip(self.keys, self.values(log_ratio).tolist(), strict=True))
            with warnings.catch_warnings():  # trial points of the fit: their notes are not the user's
                warnings.simplefilter("ignore", ConfigWarning)
                self._models[tag] = TrapModel(validate_setup(self.base, overrides, notify=False))
            if len(self._models) > 512:
                self._models.pop(next(iter(self._models)))
        return self._models[tag]

    def setup_data(self, log_ratio) -> dict:
        """The setup mapping (a validated dump) with the free keys at ``start * exp(log_ratio)``."""
        return self.model(log_ratio).setup.model_dump(mode="json")
