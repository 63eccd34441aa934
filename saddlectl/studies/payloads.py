"""Typed task payloads: what every task of a study carries, and its model rebuilt in the worker.

A kind sends its sweeps and ensembles through :meth:`~saddlectl.studies.registry.StudyContext.map`
as frozen dataclasses (one per kind of task). A task needs the setup's
:class:`~saddlectl.model.TrapModel`; it travels as the setup's JSON text
(:func:`setup_json`) and is rebuilt once per worker process (:func:`model_of`), so a payload
pickles small and the model is the same, bit for bit, on every executor.
"""

from __future__ import annotations

import functools

__all__ = ["model_of", "setup_json"]


def setup_json(model) -> str:
    """The JSON text of a model's validated setup (what :func:`model_of` rebuilds it from)."""
    return model.setup.model_dump_json()


@functools.lru_cache(maxsize=128)
def model_of(setup_json_text: str):
    """The :class:`~saddlectl.model.TrapModel` of a setup's JSON text (cached per process).

    Parameters
    ----------
    setup_json_text : str
        :func:`setup_json` of the model (floats round-trip exactly through JSON).

    Returns
    -------
    saddlectl.model.TrapModel
    """
    from saddlectl.config.schema import Setup
    from saddlectl.model import TrapModel

    return TrapModel(Setup.model_validate_json(setup_json_text))
