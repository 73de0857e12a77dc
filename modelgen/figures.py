"""Figures: one Matplotlib set-up (Agg, no display) and PNG output for every plot modelgen
draws (decomposition, modes, experiments)."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

from .output import check_file, write_file

#: Resolution of written plots [dots per inch].
DPI = 120


#: The margins of a figure on a fixed grid (:func:`new_figure` with ``fixed``) [inch]: left
#: (two-line axis labels and tick labels), right, bottom (tick and axis labels), top (title)
#: and the gaps between columns (the right column's labels) and rows.
FIXED_MARGINS = {"left": 0.95, "right": 0.15, "bottom": 0.5, "top": 0.45, "wgap": 1.0,
                 "hgap": 0.3}


def new_figure(rows: int, cols: int, size: tuple[float, float], *,
               fixed: bool = False) -> tuple[Any, Any]:
    """A figure of ``size`` [inch] with a ``rows`` x ``cols`` grid of axes sharing x (always
    2-D), drawn off screen (Agg). The layout is Matplotlib's constrained layout, or with
    ``fixed`` the margins of :data:`FIXED_MARGINS` (for grids of time plots whose labels fit
    them: a third of the rendering time, no layout solver)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout=None if fixed else "constrained")
    FigureCanvasAgg(fig)
    if fixed:
        width, height = size
        m = FIXED_MARGINS
        axis_w = max((width - m["left"] - m["right"] - (cols - 1) * m["wgap"]) / cols, 0.1)
        axis_h = max((height - m["bottom"] - m["top"] - (rows - 1) * m["hgap"]) / rows, 0.1)
        fig.subplots_adjust(left=m["left"] / width, right=1.0 - m["right"] / width,
                            bottom=m["bottom"] / height, top=1.0 - m["top"] / height,
                            wspace=m["wgap"] / axis_w, hspace=m["hgap"] / axis_h)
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
