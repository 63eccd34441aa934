"""The JSON codec of saddlectl.

* :func:`to_jsonable` / :func:`to_json`: numpy-laden results to plain JSON for people and other
  programs (summaries, gain files); non-finite numbers become null or strings, dtypes are dropped;
* :func:`dumps_lossless` / :func:`loads_lossless`: an exact round trip of arrays (dtype kept),
  complex numbers and non-finite floats, for the checkpoint of finished tasks.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping

import numpy as np

__all__ = ["dumps_lossless", "loads_lossless", "to_json", "to_jsonable"]

_NONFINITE = ("null", "string")


def to_jsonable(value, *, nonfinite: str = "null"):
    """Recursively convert mappings, sequences, numpy arrays and scalars to JSON-ready values.

    Parameters
    ----------
    value : object
        Anything made of dicts, lists, tuples, numpy arrays/scalars and Python scalars.
    nonfinite : {"null", "string"}
        How NaN and infinities are written: ``None`` (JSON null) or the strings ``"nan"``,
        ``"inf"``, ``"-inf"``. Complex arrays and scalars become ``{"real": ..., "imag": ...}``.

    Returns
    -------
    object
        Dicts with string keys, lists, bool, int, float, str and None; other objects are returned
        unchanged (``json.dumps`` then rejects them).
    """
    if nonfinite not in _NONFINITE:
        raise ValueError(f"nonfinite: got {nonfinite!r}, expected 'null' or 'string'")
    return _convert(value, nonfinite)


def _convert(value, nonfinite: str):
    if isinstance(value, Mapping):
        return {str(k): _convert(v, nonfinite) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_convert(v, nonfinite) for v in value]
    if isinstance(value, np.ndarray):
        if np.iscomplexobj(value):
            return {"real": _convert(value.real, nonfinite), "imag": _convert(value.imag, nonfinite)}
        return _convert(value.tolist(), nonfinite)
    if isinstance(value, np.bool_ | bool):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, complex | np.complexfloating):
        return {"real": _convert(value.real, nonfinite), "imag": _convert(value.imag, nonfinite)}
    if isinstance(value, float | np.floating):
        value = float(value)
        if math.isfinite(value):
            return value
        if nonfinite == "null":
            return None
        return "-inf" if value == -math.inf else ("inf" if value == math.inf else "nan")
    return value


def to_json(value, *, nonfinite: str = "null", indent: int | None = None) -> str:
    """JSON text of :func:`to_jsonable` ``(value)``, strict (no NaN/Infinity literals).

    Parameters
    ----------
    value : object
        As for :func:`to_jsonable`.
    nonfinite : {"null", "string"}
        As for :func:`to_jsonable`.
    indent : int, optional
        Indentation of ``json.dumps`` (None: one line).

    Returns
    -------
    str
        The document, without a trailing newline.
    """
    return json.dumps(to_jsonable(value, nonfinite=nonfinite), indent=indent, allow_nan=False)


def _encode(value):
    if isinstance(value, np.ndarray):
        if np.iscomplexobj(value):
            return {"__complex__": [_encode(value.real), _encode(value.imag)]}
        return {"__ndarray__": value.tolist(), "dtype": value.dtype.str}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, complex):
        return {"__complex__": [value.real, value.imag]}
    raise TypeError(f"cannot encode a {type(value).__name__} as JSON")


def _decode(obj):
    if "__ndarray__" in obj:
        return np.array(obj["__ndarray__"], dtype=np.dtype(obj["dtype"]))
    if "__complex__" in obj:
        re, im = obj["__complex__"]
        return np.asarray(re) + 1j * np.asarray(im) if isinstance(re, np.ndarray) else complex(re, im)
    return obj


def dumps_lossless(value) -> str:
    """One line of JSON from which :func:`loads_lossless` rebuilds ``value`` exactly.

    numpy arrays keep their dtype (``{"__ndarray__": ..., "dtype": ...}``), complex values are
    ``{"__complex__": [re, im]}``, NaN and infinities are JSON's non-standard literals.

    Raises
    ------
    TypeError
        For objects that are not JSON values, numpy arrays/scalars or complex numbers.
    """
    return json.dumps(value, default=_encode)


def loads_lossless(text: str):
    """Inverse of :func:`dumps_lossless` (raises ``json.JSONDecodeError``, ``KeyError`` or
    ``ValueError`` on damaged text)."""
    return json.loads(text, object_hook=_decode)
