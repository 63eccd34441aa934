"""The figures of the study kinds: built without pyplot, saved by the runner.

A kind's ``plot(ds)`` returns ``{file stem: matplotlib.figure.Figure}`` and writes nothing; the
runner saves each one as ``<results folder>/<stem>.png`` (:func:`save_figures`) and
:meth:`saddlectl.studies.results.Results.figures` hands them to a notebook. The figures are plain
:class:`~matplotlib.figure.Figure` objects (no pyplot state, no window, no display needed); in
Jupyter the last expression of a cell, or ``display(fig)``, shows one.

Figures show lab units (pressure in mbar, frequencies in kHz, times in microseconds) and math
text; the datasets they are drawn from stay in SI.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

#: what a kind's ``plot(ds)`` returns: file stem (without ``.png``) -> figure
Figures = dict[str, Figure]
#: resolution [dots per inch] of a figure and its PNG unless the kind asks for another
DPI = 120
#: pascal per millibar: pressures are shown in mbar
PA_PER_MBAR = 100.0
#: rad/s per kHz: an angular frequency omega is shown as omega / 2 pi in kHz
RAD_S_PER_KHZ = 2e3 * math.pi
#: the rotation rate in units of the threshold (axis labels and titles)
OMEGA_RATIO = r"$\Omega/\Omega_c$"


#: ASCII spellings in labels stored with the data (protocol labels) and their math text
_ASCII_MATH = {"Omega_c": r"$\Omega_c$", "omega0": r"$\Omega_0$", "Omega": r"$\Omega$"}
_ASCII_WORD = re.compile(r"\b(" + "|".join(_ASCII_MATH) + r")\b")


_MICROSECONDS = re.compile(r"(\d) us\b")


def math_label(text: str) -> str:
    """A plain-text label kept in a dataset (a protocol's) with the rotation rates as math text and
    microseconds as µs: ``"peak 1.5 Omega_c, light off at 6.87 us"`` ->
    ``"peak 1.5 $\\Omega_c$, light off at 6.87 µs"``."""
    return _MICROSECONDS.sub(r"\1 µs", _ASCII_WORD.sub(lambda m: _ASCII_MATH[m.group(1)], text))


def new_figure(*, figsize: tuple[float, float], dpi: int = DPI, **subplots: Any) -> tuple[Figure, Any]:
    """A constrained-layout figure of its own (not registered with pyplot) and its axes.

    Parameters
    ----------
    figsize : (float, float)
        Width and height [inch].
    dpi : int
        Resolution [dots per inch], kept by the saved PNG.
    **subplots
        Passed to ``matplotlib.figure.Figure.subplots`` (``nrows``, ``ncols``, ``sharex``,
        ``squeeze``...).

    Returns
    -------
    (Figure, Axes or array of Axes)
    """
    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    return fig, fig.subplots(**subplots)


def level_line(ax, x, y, values, level: float, **style: Any) -> bool:
    """Draw the line ``values = level`` on a map, where the map can have one.

    Drawn on a grid of at least 2 x 2 points whose finite values lie on both sides of ``level``
    (the edge of a stable region, an occupation of one quantum); nothing otherwise.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    x, y : array_like
        The map's axes, ``(n_x,)`` and ``(n_y,)`` (as drawn: display units).
    values : array_like (n_y, n_x)
        The mapped quantity (NaN where unknown; booleans count as 0 and 1).
    level : float
    **style
        Passed to ``Axes.contour`` (``colors``, ``linestyles``, ``linewidths``...).

    Returns
    -------
    bool
        Whether the line was drawn.
    """
    values = np.asarray(values, float)
    finite = values[np.isfinite(values)]  # a map whose every point failed has no line (no warning)
    if np.size(x) < 2 or np.size(y) < 2 or not (finite.size and finite.min() < level < finite.max()):
        return False
    ax.contour(x, y, values, levels=[level], **style)
    return True


def save_figures(figures: Mapping[str, Figure], folder: Path) -> list[Path]:
    """Save every ``{stem: figure}`` as ``folder/<stem>.png`` at the figure's own dpi.

    Returns
    -------
    list of Path
        The PNG files, in the order of ``figures``.
    """
    paths = []
    for stem, fig in figures.items():
        path = folder / f"{stem}.png"
        fig.savefig(path, dpi="figure")
        paths.append(path)
    return paths
