"""Turn numpy-laden results into plain JSON values."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np


def to_jsonable(value, nonfinite: str = "null"):
    """Recursively convert mappings, sequences, numpy arrays and scalars to JSON-ready values.

    Parameters
    ----------
    value : object
        Anything made of dicts, lists, tuples, numpy arrays/scalars and Python scalars.
    nonfinite : {"null", "string"}
        How NaN and infinities are written: ``None`` (JSON null) or the strings ``"nan"``,
        ``"inf"``, ``"-inf"``. Complex arrays become ``{"real": ..., "imag": ...}``.
    """
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v, nonfinite) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v, nonfinite) for v in value]
    if isinstance(value, np.ndarray):
        if np.iscomplexobj(value):
            return {"real": to_jsonable(value.real, nonfinite),
                    "imag": to_jsonable(value.imag, nonfinite)}
        return to_jsonable(value.tolist(), nonfinite)
    if isinstance(value, np.bool_ | bool):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        value = float(value)
        if math.isfinite(value):
            return value
        if nonfinite == "null":
            return None
        return "-inf" if value == -math.inf else ("inf" if value == math.inf else "nan")
    return value
