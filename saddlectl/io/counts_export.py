"""Gains for the hardware's own units: detector volts (or ADC counts) in, newtons (or volts, DAC counts) out.

A design's matrices are SI: the estimator reads lab positions [m], the controller writes forces
[N]. With a calibration (``fit.json`` of ``saddlectl fit``) the firmware reads ``y_hw = S_y y``
and writes ``u_hw = S_u u`` with diagonal scalings:

* ``S_y`` per output channel: ``g_c`` [V/m] from the calibration, times ``2^adc_bits / adc_range_v``
  [counts/V] with an ADC (full-scale range ``adc_range_v`` peak to peak); a cross-talk calibration
  (``saddlectl fit --cross-talk``) gives the full matrix ``S_y = G`` [V/m] (``V = G r``, rows and
  columns x, y, z), so that ``L_hw = L G^-1`` undoes the cross-talk in the estimator;
* ``S_u`` per input: ``1 / actuator_n_per_v`` [V/N] with an actuator constant, times
  ``2^dac_bits / dac_range_v`` [counts/V] with a DAC.

Every matrix is rescaled by its row and column signals (:meth:`GainDesign.matrix_info`): a row
of outputs by ``S_y``, a column of outputs by ``S_y^-1``, the same for the inputs with ``S_u``,
so ``L_hw = L S_y^-1``, ``C_hw = S_y C``, ``K_hw = S_u K``, ``B_hw = B S_u^-1``; the state stays
SI and the loop is the same loop. Only the loop's matrices (:data:`LOOP_MATRICES`) are written;
the design's weights and covariances stay in the SI export. The file states each conversion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from saddlectl.errors import ConfigError
from saddlectl.io.jsonable import to_json

__all__ = ["HARDWARE_GAINS", "LOOP_MATRICES", "FirmwareUnits", "HardwareScaling", "firmware_units",
           "hardware_gains_document",
           "hardware_scaling"]

_AXES = ("x", "y", "z")
#: file name of the hardware-unit gains
HARDWARE_GAINS = "gains_hardware.json"
#: the matrices of the loop the firmware runs, rescaled (the design's weights and covariances stay SI)
LOOP_MATRICES = ("K", "L", "A", "B", "C", "A_d", "B_d", "C_d")


@dataclass(frozen=True)
class HardwareScaling:
    """Per-channel scalings of a design's outputs and inputs (module docstring).

    Attributes
    ----------
    output_per_m : dict of str to float
        Hardware units per metre of each lab output channel (V/m or counts/m; the diagonal of
        ``output_matrix_per_m`` with a cross-talk calibration).
    output_unit, input_unit : str
        Units of the hardware signals (``"V"``, ``"count"``; ``"N"`` without an actuator constant).
    input_per_N : float
        Hardware units per newton of every input.
    conversions : list of str
        The conversions, in words, for the manifest.
    output_matrix_per_m : ndarray (3, 3) or None
        With a cross-talk calibration: hardware units per metre, rows the channels x, y, z,
        columns the lab axes x, y, z.
    """

    output_per_m: dict
    output_unit: str
    input_per_N: float
    input_unit: str
    conversions: list
    output_matrix_per_m: np.ndarray | None = None


def _positive(option: str, value, *, integer: bool = False):
    if value is None:
        return None
    ok = math.isfinite(value) and value > 0 and (not integer or (int(value) == value and value <= 32))
    if not ok:
        raise ConfigError(f"{option}: got {value!r}, expected "
                          + ("a whole number of bits 1..32" if integer else "a finite value > 0"))
    return value


def hardware_scaling(calibration: dict, *, adc_bits=None, adc_range_v=None, dac_bits=None,
                     dac_range_v=None, actuator_n_per_v=None) -> HardwareScaling:
    """The scalings from a ``fit.json`` and the converters' word lengths and ranges.

    Parameters
    ----------
    calibration : dict
        ``fit.json`` content (:func:`saddlectl.io.calibration_files.read_calibration`).
    adc_bits, adc_range_v : int, float, optional
        ADC word length [bits] and full-scale range [V] (both or neither).
    dac_bits, dac_range_v : int, float, optional
        DAC word length [bits] and full-scale range [V] (both or neither; need ``actuator_n_per_v``).
    actuator_n_per_v : float, optional
        Force per actuator volt [N/V].

    Raises
    ------
    ConfigError
        A value that is not positive, half of a converter given, a DAC without an actuator constant.
    """
    adc_bits, dac_bits = (_positive(o, v, integer=True) for o, v in
                          (("--adc-bits", adc_bits), ("--dac-bits", dac_bits)))
    adc_range_v, dac_range_v, actuator_n_per_v = (
        _positive(o, v) for o, v in (("--adc-range-v", adc_range_v), ("--dac-range-v", dac_range_v),
                                     ("--actuator-n-per-v", actuator_n_per_v)))
    for bits, rng, name in ((adc_bits, adc_range_v, "adc"), (dac_bits, dac_range_v, "dac")):
        if (bits is None) != (rng is None):
            raise ConfigError(f"--{name}-bits and --{name}-range-v: got one of them, expected both")
    if dac_bits is not None and actuator_n_per_v is None:
        raise ConfigError("--dac-bits: expected --actuator-n-per-v too (the force per DAC volt)")
    block = calibration["detector_gain_V_per_m"]
    matrix = None
    if "rows" in block:
        matrix = np.asarray(block["value"], float)
        if list(block["rows"]) != ["x", "y", "z"] or matrix.shape != (3, 3) \
                or not np.all(np.isfinite(matrix)) or abs(np.linalg.det(matrix)) == 0:
            raise ConfigError(f"--calibration: a cross-talk matrix with rows {block['rows']}, expected "
                              "an invertible 3x3 matrix with rows x, y, z (the firmware undoes G)")
        gains = {c: float(matrix[i, i]) for i, c in enumerate(_AXES)}
        conversions = [f"outputs: V = G r with G = {matrix.tolist()} V/m (rows channels x, y, z, "
                       "columns lab x, y, z: the cross-talk matrix from the calibration)"]
    else:
        gains = {c: float(e["value"]) for c, e in block.items()}
        conversions = [f"output {c}: {g:.9g} V/m (detector gain from the calibration)"
                       for c, g in gains.items()]
    per_m, out_unit = dict(gains), "V"
    if adc_bits is not None:
        cpv = 2.0 ** int(adc_bits) / adc_range_v
        per_m = {c: g * cpv for c, g in gains.items()}
        matrix = None if matrix is None else matrix * cpv
        out_unit = "count"
        conversions.append(f"outputs: {cpv:.9g} count/V (ADC {int(adc_bits)} bits over "
                           f"{adc_range_v:g} V full scale)")
    per_n, in_unit = 1.0, "N"
    if actuator_n_per_v is not None:
        per_n, in_unit = 1.0 / actuator_n_per_v, "V"
        conversions.append(f"inputs: {per_n:.9g} V/N (actuator {actuator_n_per_v:g} N/V)")
        if dac_bits is not None:
            cpv = 2.0 ** int(dac_bits) / dac_range_v
            per_n *= cpv
            in_unit = "count"
            conversions.append(f"inputs: {cpv:.9g} count/V (DAC {int(dac_bits)} bits over "
                               f"{dac_range_v:g} V full scale)")
    return HardwareScaling(output_per_m=per_m, output_unit=out_unit, input_per_N=per_n,
                           input_unit=in_unit, conversions=conversions, output_matrix_per_m=matrix)


def _channel(label: str) -> str:
    """The lab channel of an output label (``"x"`` or ``"y_x"``: x)."""
    return label.rsplit("_", 1)[-1]


def _scale_vectors(design, scaling: HardwareScaling) -> dict[str, np.ndarray]:
    labels = [_channel(label) for label in design.signal("output")[0]]
    if design.output_frame not in (None, "lab"):
        values = set(scaling.output_per_m.values())
        if len(values) > 1:
            raise ConfigError(f"--calibration: the design's outputs are in the {design.output_frame} "
                              "frame, expected lab outputs for per-channel detector gains")
    missing = [label for label in labels if label not in scaling.output_per_m]
    if missing:
        raise ConfigError(f"--calibration: no detector gain for the design's output {missing[0]!r}; "
                          f"the fit has channels {', '.join(scaling.output_per_m)}")
    return {"output": np.array([scaling.output_per_m[label] for label in labels]),
            "input": np.full(design.n_input, scaling.input_per_N), "state": np.ones(design.n_state)}


def _scale_matrices(design, scaling: HardwareScaling, scale: dict) -> dict[str, np.ndarray]:
    """The scalings as matrices, the outputs' the cross-talk matrix in the design's output order."""
    labels = [_channel(label) for label in design.signal("output")[0]]
    if sorted(labels) != list(_AXES):
        raise ConfigError(f"--calibration: a cross-talk matrix needs the design's outputs x, y, z, got "
                          f"{', '.join(labels)}")
    order = [_AXES.index(c) for c in labels]
    return {"output": scaling.output_matrix_per_m[np.ix_(order, order)],
            "input": np.diag(scale["input"]), "state": np.diag(scale["state"])}


def hardware_gains_document(design, scaling: HardwareScaling, *, calibration_path: str) -> str:
    """The text of :data:`HARDWARE_GAINS`: every matrix of ``design`` in hardware units, with the manifest.

    Parameters
    ----------
    design : GainDesign
        The checked design (SI).
    scaling : HardwareScaling
    calibration_path : str
        The ``fit.json`` used, recorded in the manifest.
    """
    scale = _scale_vectors(design, scaling)
    arrays = {}
    for name, value in design.arrays().items():
        if name not in LOOP_MATRICES:
            continue
        row, col, _ = design.matrix_info(name)
        if scaling.output_matrix_per_m is None:
            arrays[name] = (np.asarray(value) * scale[row][:, None] / scale[col][None, :]).tolist()
        else:
            mats = _scale_matrices(design, scaling, scale)
            arrays[name] = (mats[row] @ np.asarray(value) @ np.linalg.inv(mats[col])).tolist()
    manifest = {"calibration": calibration_path, "conversions": scaling.conversions,
                "output_unit": scaling.output_unit, "input_unit": scaling.input_unit,
                "output_per_m": scaling.output_per_m, "input_per_N": scaling.input_per_N,
                "rule": "M_hw = S_row M S_col^-1 with S_output = output_per_m, S_input = input_per_N, "
                        "S_state = 1: the estimator reads hardware outputs, the controller writes "
                        "hardware inputs, the state stays SI",
                "output_labels": list(design.signal("output")[0]),
                "matrices": [name for name in design.arrays() if name in LOOP_MATRICES]}
    return to_json({"format": "saddlectl-hardware-gains", "kind": design.kind, "manifest": manifest,
                    "sample_rate_hz": design.sample_rate_hz, "arrays": arrays}, indent=1) + "\n"


@dataclass(frozen=True)
class FirmwareUnits:
    """The converter LSBs of the firmware export (``export-gains --format c --calibration``).

    Attributes
    ----------
    adc_lsb_m : ndarray (3,) or None
        Lab metres per ADC count per channel x, y, z (``adc_range_v / 2^adc_bits / g_c``); None:
        chosen from the predicted motion.
    dac_lsb_N : float or None
        Newtons per DAC count (``dac_range_v / 2^dac_bits * actuator_n_per_v``); None: chosen from
        the predicted motion.
    adc_bits, dac_bits : int or None
        Converter word lengths [bits] (None: the controller's defaults).
    manifest : dict
        The calibration entry of ``manifest.json``: the file, the gains, every conversion.
    """

    adc_lsb_m: np.ndarray | None
    dac_lsb_N: float | None
    adc_bits: int | None
    dac_bits: int | None
    manifest: dict


def firmware_units(calibration: dict, *, calibration_path: str, adc_bits=None, adc_range_v=None,
                   dac_bits=None, dac_range_v=None, actuator_n_per_v=None) -> FirmwareUnits:
    """LSBs and word lengths of the bit-true controller from a ``fit.json`` and the converters.

    The ADC word of channel c is ``V_c / (adc_range_v / 2^adc_bits)`` with ``V_c = g_c r_c``; the
    DAC word drives ``count * dac_range_v / 2^dac_bits`` volts, ``actuator_n_per_v`` newtons per
    volt. Without an ADC (DAC) the LSB comes from the predicted motion, stated here in volts too.

    Parameters
    ----------
    calibration : dict
        ``fit.json`` content with one gain per channel x, y, z.
    calibration_path : str
        The file, recorded in the manifest.
    adc_bits, adc_range_v, dac_bits, dac_range_v, actuator_n_per_v
        As :func:`hardware_scaling` [bits, V, bits, V, N/V].

    Raises
    ------
    ConfigError
        As :func:`hardware_scaling`; a cross-talk matrix or a calibration without all of x, y, z.
    """
    scaling = hardware_scaling(calibration, adc_bits=adc_bits, adc_range_v=adc_range_v,
                               dac_bits=dac_bits, dac_range_v=dac_range_v,
                               actuator_n_per_v=actuator_n_per_v)
    if scaling.output_matrix_per_m is not None:
        raise ConfigError("--calibration: a cross-talk matrix; the firmware export (--format c) takes "
                          "one gain per channel (undo G before the ADC, or export with --format json)")
    block = calibration["detector_gain_V_per_m"]
    if sorted(block) != list(_AXES):
        raise ConfigError(f"--calibration: gains for {', '.join(sorted(block))}; the firmware export "
                          "(--format c) reads x, y and z")
    gains = np.array([float(block[c]["value"]) for c in _AXES])
    if np.any(gains < 0):
        c = _AXES[int(np.argmax(gains < 0))]
        raise ConfigError(f"--calibration: detector_gain_V_per_m.{c} is {gains[_AXES.index(c)]:.6g} "
                          "V/m (an inverted channel); the firmware export expects positive gains: "
                          "invert that channel before the ADC, or export with --format json")
    adc_lsb_m = None if adc_bits is None else adc_range_v / 2.0 ** int(adc_bits) / gains
    dac_lsb_N = None if dac_bits is None else dac_range_v / 2.0 ** int(dac_bits) * actuator_n_per_v
    manifest = {"file": calibration_path, "detector_gain_V_per_m": gains.tolist(),
                "actuator_n_per_v": actuator_n_per_v, "conversions": scaling.conversions,
                "adc": ("counts of adc_lsb_V = adc_range_v / 2^adc_bits of the detector voltage "
                        "V_c = g_c r_c" if adc_bits is not None else
                        "no ADC given: counts of adc_lsb_m from the predicted motion, adc_lsb_V = "
                        "adc_lsb_m g_c"),
                "dac": ("counts of dac_lsb_V = dac_range_v / 2^dac_bits, force = actuator_n_per_v "
                        "V" if dac_bits is not None else
                        "no DAC given: counts of dac_lsb_N from the predicted motion"
                        + (", dac_lsb_V = dac_lsb_N / actuator_n_per_v" if actuator_n_per_v else ""))}
    return FirmwareUnits(adc_lsb_m=adc_lsb_m, dac_lsb_N=dac_lsb_N,
                         adc_bits=None if adc_bits is None else int(adc_bits),
                         dac_bits=None if dac_bits is None else int(dac_bits), manifest=manifest)
