"""Figures: one Matplotlib set-up (Agg, no display) and PNG output for every plot modelgen
draws (decomposition, modes, experiments)."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

from .output import check_file, write_file

#: Resolution of written plots [dots per inch].
DPI = 120


def new_figure(rows: int, cols: int, size: tuple[float, float]) -> tuple[Any, Any]:
    """A figure of ``size`` [inch] with a ``rows`` x ``cols`` grid of axes sharing x (always
    2-D), drawn off screen (Agg, constrained layout)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.subplots(rows, cols, sharex=True, squeeze=False)


def png_bytes(fig: Any, dpi: int = DPI) -> bytes:
    """A Matplotlib figure rendered as PNG."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def check_plot(path: str | Path, *, force: bool = False) -> None:
    """Raise unless a plot can be written to ``path`` (a ``.png`` name, not a user's file:
    :mod:`modelgen.output`); call it before drawing."""
    check_file(path, force=force, suffix=".png", what="plot")


def write_plot(path: str | Path, fig: Any, *, force: bool = False, dpi: int = DPI) -> Path:
    """Render ``fig`` as PNG and write it to ``path`` under :mod:`modelgen.output`'s rules."""
    return write_file(path, png_bytes(fig, dpi), force=force, suffix=".png", what="plot")
