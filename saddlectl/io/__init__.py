"""Results on disk: datasets (NetCDF) with provenance, the JSON codec, the gain design <-> dataset round
trip, fixed-point formats and the gain and waveform writers. Imports nothing from the design layers.
"""

from __future__ import annotations

from saddlectl.lazy import lazy_exports

#: public name -> module that defines it (imported on first use)
_WHERE = {
    "read_dataset": "saddlectl.io.datasets",
    "write_dataset": "saddlectl.io.datasets",
    "git_revision": "saddlectl.io.run_record",
    "package_version": "saddlectl.io.run_record",
    "provenance": "saddlectl.io.run_record",
    "dumps_lossless": "saddlectl.io.jsonable",
    "loads_lossless": "saddlectl.io.jsonable",
    "to_json": "saddlectl.io.jsonable",
    "to_jsonable": "saddlectl.io.jsonable",
    "FORMAT_VERSION": "saddlectl.io.design_dataset",
    "PREFIX": "saddlectl.io.design_dataset",
    "design_from_dataset": "saddlectl.io.design_dataset",
    "design_to_dataset": "saddlectl.io.design_dataset",
    "has_design": "saddlectl.io.design_dataset",
    "require_gain_design": "saddlectl.io.design_dataset",
    "FixedPointGains": "saddlectl.io.fixed_point",
    "QFormat": "saddlectl.io.fixed_point",
    "parse_q_format": "saddlectl.io.fixed_point",
    "quantize_design": "saddlectl.io.fixed_point",
    "FIXED_POINT_REPORT": "saddlectl.io.gain_export",
    "FORMATS": "saddlectl.io.gain_export",
    "check_format": "saddlectl.io.gain_export",
    "export_gains": "saddlectl.io.gain_export",
    "read_gains": "saddlectl.io.gain_export",
    "read_waveform": "saddlectl.io.waveforms",
    "read_waveform_metadata": "saddlectl.io.waveforms",
    "write_waveform": "saddlectl.io.waveforms",
}

__all__ = [
    "FIXED_POINT_REPORT",
    "FORMATS",
    "FORMAT_VERSION",
    "PREFIX",
    "FixedPointGains",
    "QFormat",
    "check_format",
    "design_from_dataset",
    "design_to_dataset",
    "dumps_lossless",
    "export_gains",
    "git_revision",
    "has_design",
    "loads_lossless",
    "package_version",
    "parse_q_format",
    "provenance",
    "quantize_design",
    "read_dataset",
    "read_gains",
    "read_waveform",
    "read_waveform_metadata",
    "require_gain_design",
    "to_json",
    "to_jsonable",
    "write_dataset",
    "write_waveform",
]


__getattr__, __dir__ = lazy_exports(__name__, _WHERE, globals())
