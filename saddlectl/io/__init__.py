"""Results on disk: datasets (NetCDF) with provenance, the JSON codec, the gain design <-> dataset round
trip, fixed-point formats and the gain and waveform writers. Imports nothing from the design layers.

The names below are imported on first use; everything else stays importable from its module
(:mod:`~saddlectl.io.datasets`, :mod:`~saddlectl.io.run_record`, :mod:`~saddlectl.io.jsonable`,
:mod:`~saddlectl.io.design_dataset`, :mod:`~saddlectl.io.fixed_point`,
:mod:`~saddlectl.io.gain_export`, :mod:`~saddlectl.io.waveforms`, ...).
"""

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from saddlectl.io.datasets import read_dataset, write_dataset
    from saddlectl.io.design_dataset import design_from_dataset, design_to_dataset
    from saddlectl.io.fixed_point import FixedPointGains, QFormat, parse_q_format, quantize_design
    from saddlectl.io.gain_export import export_gains, read_gains
    from saddlectl.io.jsonable import dumps_lossless, loads_lossless, to_json
    from saddlectl.io.run_record import provenance
    from saddlectl.io.waveforms import read_waveform, read_waveform_metadata, write_waveform

__all__ = [
    "FixedPointGains",
    "QFormat",
    "design_from_dataset",
    "design_to_dataset",
    "dumps_lossless",
    "export_gains",
    "loads_lossless",
    "parse_q_format",
    "provenance",
    "quantize_design",
    "read_dataset",
    "read_gains",
    "read_waveform",
    "read_waveform_metadata",
    "to_json",
    "write_dataset",
    "write_waveform",
]

if not TYPE_CHECKING:
    from saddlectl.lazy import lazy_exports

    __getattr__, __dir__ = lazy_exports(__name__, globals())
