"""Compatibility module: the io names that used to live here.

The gain-export code is split by what it holds: :mod:`saddlectl.io.design_dataset` (designs in
results datasets), :mod:`saddlectl.io.fixed_point` (Qm.n quantisation) and
:mod:`saddlectl.io.gain_export` (JSON / NPZ / MAT / C-header files). The design model itself
(``GainDesign``, ``as_gain_design``, ``lti_compensator``) is ``control.design`` and the closed-loop
check is ``control.design_check``.
"""

from saddlectl.deprecation import renamed_names
from saddlectl.io.design_dataset import design_from_dataset, design_to_dataset, has_design
from saddlectl.io.fixed_point import FixedPointGains, QFormat, parse_q_format, quantize_design
from saddlectl.io.gain_export import FIXED_POINT_REPORT, FORMATS, export_gains, read_gains

__all__ = [
    "FIXED_POINT_REPORT",
    "FORMATS",
    "FixedPointGains",
    "QFormat",
    "design_from_dataset",
    "design_to_dataset",
    "export_gains",
    "has_design",
    "parse_q_format",
    "quantize_design",
    "read_gains",
]

__getattr__ = renamed_names({"quantise_design": "quantize_design"}, globals(), __name__)
