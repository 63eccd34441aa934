"""Writing the figures of a study kind (the study layer is where files are written)."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt


def save_figure(fig, path: Path, *, dpi: int = 120) -> Path:
    """Save ``fig`` to ``path`` (PNG) and close it; return the path."""
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
