"""How a :class:`~saddlectl.model.TrapModel` shows itself: ``saddlectl info``, ``repr`` and Jupyter.

:func:`info_rows` formats derived quantities as ``(key, value, unit)`` rows, for the text of
``saddlectl info`` and for the HTML table of a model in a notebook alike; :func:`model_repr` and
:func:`model_html` are ``TrapModel.__repr__`` and ``TrapModel._repr_html_``. Neither raises: a
quantity that cannot be computed is shown as unavailable, with the reason.
"""

from __future__ import annotations

import html
import math
import warnings
from collections.abc import Mapping
from typing import Any

from saddlectl.errors import ConfigWarning
from saddlectl.physics.focusing import is_vectorial
from saddlectl.physics.particle import MULTIPOLE_WARNING

#: the rows whose value is the dipole model's error estimate (|b_1 / a_1|, |a_2 / a_1|)
MULTIPOLE_KEYS = ("magnetic_dipole_over_electric", "electric_quadrupole_over_dipole")

__all__ = ["format_value", "hz_text", "info_rows", "model_html", "model_repr"]


def format_value(value: Any) -> str:
    """A value as ``saddlectl info`` prints it: finite floats with 6 significant digits, ``-`` for a
    quantity the setup does not have (None), ``none`` for an empty section."""
    if value is None:
        return "-"
    if isinstance(value, Mapping):
        return ", ".join(f"{k}: {format_value(v)}" for k, v in value.items()) if value else "none"
    if isinstance(value, float) and math.isfinite(value):
        return f"{value:.6g}"
    return str(value)


def hz_text(hz: float) -> str:
    """A frequency [Hz] with an SI prefix, e.g. ``168.071 kHz``."""
    for scale, prefix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(hz) >= scale:
            return f"{hz / scale:.6g} {prefix}Hz"
    return f"{hz:.6g} Hz"


def info_rows(quantities: Mapping[str, Any]) -> list[tuple[str, str, str, str]]:
    """``(key, formatted value, SI unit, note)`` per quantity, as ``saddlectl info`` shows them.

    Units come from ``saddlectl.model.DERIVED_UNITS`` (empty for a key without one, for text and for
    an absent quantity). The ``*_hz`` twin of a ``*_rad_s`` quantity is folded into its row as the
    note (``168.071 kHz``), and the anti-trapping curvature of a saddle (omega_x, the paper's
    convention) is marked there too.
    """
    from saddlectl.model import DERIVED_UNITS

    rows = []
    for key, value in quantities.items():
        if key.endswith("_hz") and key[:-3] + "_rad_s" in quantities:
            continue
        numeric = value is not None and not isinstance(value, str | Mapping | list)
        notes = []
        twin = quantities.get(key[:-6] + "_hz") if key.endswith("_rad_s") else None
        if numeric and twin is not None and math.isfinite(twin):
            notes.append(f"({hz_text(twin)})")
        if key == "omega_x_rad_s" and quantities.get("saddle") == "yes":
            notes.append("(anti-trapping)")
        if key in MULTIPOLE_KEYS and numeric and value > MULTIPOLE_WARNING:
            notes.append(f"(above {MULTIPOLE_WARNING:.0%}: the dipole model's error)")
            warnings.warn(f"particle: {key} = {value:.3g}, above {MULTIPOLE_WARNING:.0%}; the dipole "
                          "force model (either particle.polarizability) is off by about as much",
                          ConfigWarning, stacklevel=2)
        rows.append((key, format_value(value), DERIVED_UNITS.get(key, "") if numeric else "",
                     "  ".join(notes)))
    return rows


def _omega_c_text(model) -> str:
    """``Omega_c/2pi = ... kHz``, or why there is none (never raises)."""
    if is_vectorial(model.beam) and "symbolic" not in vars(model):
        return "Omega_c not computed yet (vectorial focus)"  # building its CasADi model takes seconds
    try:
        if not all(k > 0 for k in model.focal_stiffness()):
            return "no saddle"
        return f"Omega_c/2pi = {model.omega_c_closed_form() / (2e3 * math.pi):.4g} kHz"
    except Exception as exc:  # a repr must not raise
        return f"Omega_c unavailable ({exc.__class__.__name__})"


def model_repr(model) -> str:
    """One line: the setup's name, focusing model, particle, laser, pressure and Omega_c / 2 pi.

    The threshold is the closed form of the focal curvatures (its first evaluation builds the
    model's CasADi functions, about a second for the paraxial field; a vectorial focus shows it only
    once its model is built, e.g. after ``model.derived()``). A setup without a saddle shows
    ``no saddle``.
    """
    setup = model.setup
    focusing = "vectorial" if is_vectorial(model.beam) else "paraxial"
    return (f"TrapModel({setup.name!r}, {focusing}, radius {setup.particle.radius * 1e9:.4g} nm, "
            f"{model.beam.power_W * 1e3:.4g} mW at {model.beam.wavelength_m * 1e9:.4g} nm, "
            f"{setup.gas.pressure / 100:.3g} mbar, {_omega_c_text(model)})")  # Pa -> mbar


def _html_value(value: Any) -> str:
    """Nested imperfection values as lines of ``key: value`` (escaped)."""
    if isinstance(value, Mapping):
        if not value:
            return "none"
        return "<br>".join(f"{html.escape(str(k))}: {_html_value(v)}" for k, v in value.items())
    if isinstance(value, list) and value and all(isinstance(v, Mapping) for v in value):
        return "<br>".join(", ".join(f"{html.escape(str(k))} {html.escape(format_value(v))}"
                                     for k, v in item.items()) for item in value)
    return html.escape(format_value(value))


def _section(title: str) -> str:
    return f'<tr><th colspan="3" style="text-align:left">{html.escape(title)}</th></tr>'


def _failed(exc: Exception) -> str:
    return f'<tr><td colspan="3">unavailable: {html.escape(f"{exc.__class__.__name__}: {exc}")}</td></tr>'


def model_html(model) -> str:
    """An HTML table of what ``saddlectl info`` prints: derived quantities with units, then the
    imperfections and technical noise. A part that cannot be computed shows its error instead."""
    rows = [f"<b>{html.escape(model_repr(model))}</b>", "<table>", _section("derived quantities (SI)")]
    try:
        derived = model.derived()
    except Exception as exc:  # a notebook display must not raise
        rows.append(_failed(exc))
    else:
        rows += [f"<tr><td><code>{html.escape(key)}</code></td><td>{html.escape(shown)}</td>"
                 f"<td>{html.escape(' '.join(filter(None, (unit, note))))}</td></tr>"
                 for key, shown, unit, note in info_rows(derived)]
    rows.append(_section("imperfections and noise"))
    try:
        imperfections = model.imperfections()
    except Exception as exc:  # a notebook display must not raise
        rows.append(_failed(exc))
    else:
        rows += [f'<tr><td><code>{html.escape(key)}</code></td><td colspan="2">{_html_value(value)}</td></tr>'
                 for key, value in imperfections.items()]
    rows.append("</table>")
    return "\n".join(rows)
