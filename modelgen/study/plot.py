"""Heat maps of a sweep: one figure of merit over two keys, the cells that are not stable
marked with the letter of their verdict (:data:`LETTERS`: D diverged, C contact lost, N not
settled, L large deflection, I integrator failure, F failed) over a hatched cell, uncoloured:
the colour scale spans the stable cells only (a diverged cell's value would set its top), and
the colour bar states the merit's unit (:func:`merit_unit`).

Every other swept key must take one value among the rows drawn (``where`` fixes them). With
``ratio=(KEY, BASE)`` a cell shows ``merit(KEY = BASE) / merit(KEY = the other value)``, e.g.
the suppression ratio ``dz5_rms_0.5_1`` at ``K_v = 0`` over that at ``K_v = 32``; when KEY is
an axis, each cell is divided into the cell with ``KEY = BASE`` in its row or column (the
``K_v = 0`` column: the suppression ratio of every K_v). A cell is marked when either run is
not stable. A sweep run with ``--linear`` rings the cells whose linear prediction
(:func:`disagrees`) says otherwise than the simulation. Keys with more than :data:`MAX_CELLS`
values (random sweeps) are drawn as a scatter plot instead.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .keys import SweepError

#: Above this many distinct values of a key the map is a scatter plot.
MAX_CELLS = 40
#: A cell's value is written into it when the map has at most this many cells.
MAX_ANNOTATED = 120
LETTERS = {"diverged": "D", "contact lost": "C", "not settled": "N", "large deflection": "L",
           "integrator failure": "I", "failed": "F"}
#: A title is wrapped to lines of at most this many characters.
TITLE_WIDTH = 80


def merit_unit(merit: str, ratio: bool = False) -> str:
    """The unit of a column of a sweep's table (SI, as stored): N for forces, s for times,
    m for positions, m (rad for a rotation coordinate) for the deflections' figures, 1 for
    fractions and ratios."""
    if ratio or merit.endswith("_fraction"):
        return "1"
    if merit.startswith("f_n"):
        return "N"
    if re.search(r"_t\d+\Z", merit) or merit.endswith("seconds"):
        return "s"
    if merit in ("x_settled", "y_settled", "z_settled"):
        return "m"
    if re.search(r"_(rms_[0-9.e+-]+_[0-9.e+-]+|peak|settled)\Z", merit):
        return "m; rad for a rotation"
    return "as stored"
_SAFE = re.compile(r"[^A-Za-z0-9_.-]")


def plot_file_name(x: str, y: str, merit: str) -> str:
    """``<merit>-<x>-<y>.png`` with unsafe characters replaced."""
    return _SAFE.sub("_", f"{merit}-{x}-{y}")[:200] + ".png"


def check_plot_keys(plot: Sequence[str], keys: Sequence[str]) -> None:
    """``(x, y, merit)``: x and y two different swept keys."""
    x, y, merit = plot
    for name, key in (("x", x), ("y", y)):
        if key not in keys:
            raise SweepError(f"--plot: the {name} key {key!r} is not swept (swept: "
                             f"{', '.join(keys)})")
    if x == y:
        raise SweepError("--plot: x and y must be different keys")
    if not merit:
        raise SweepError("--plot: give the figure of merit to draw (e.g. dz5_rms_0.5_1)")


def _keys(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The swept keys: the columns between ``case`` and ``status``."""
    names = [n for n in rows[0] if n != "hash"]
    try:
        return names[names.index("case") + 1:names.index("status")]
    except ValueError:
        raise SweepError("not a sweep table: no 'case' and 'status' columns") from None


def _value(row: Mapping[str, Any] | None, merit: str) -> float:
    if row is None:
        return math.nan
    v = row.get(merit)
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan


def _cells(rows: Sequence[Mapping[str, Any]], x: str, y: str, merit: str,
           where: Mapping[str, float], ratio: tuple[str, float] | None
           ) -> list[tuple[float, float, float, str]]:
    """``(x, y, value, status)`` per cell; ``status`` the first verdict that is not stable."""
    keys = _keys(rows)
    for key in [x, y, *where, *([ratio[0]] if ratio else [])]:
        if key not in keys:
            raise SweepError(f"{key!r} is not a swept key (swept: {', '.join(keys)})")
    if merit not in rows[0]:
        merits = [k for k in rows[0] if k not in keys and k not in ("case", "hash")]
        raise SweepError(f"no figure of merit {merit!r}; the table has {', '.join(merits)}")
    on_axis = ratio is not None and ratio[0] in (x, y)
    chosen = [r for r in rows if all(r.get(k) == v for k, v in where.items()
                                     if ratio is None or k != ratio[0])]
    base: dict[tuple[float, float], Mapping[str, Any]] = {}
    if ratio is not None:
        key, value = ratio
        base = {(r[x], r[y]): r for r in chosen if r.get(key) == value}
        if not base:
            raise SweepError(f"no case has {key} = {value:g}")
        if not on_axis:
            chosen = [r for r in chosen if r.get(key) != value
                      and (key not in where or r.get(key) == where[key])]
    fixed = {x, y} | (set() if ratio is None else {ratio[0]})
    for key in keys:
        if key not in fixed and len({r.get(key) for r in chosen}) > 1:
            raise SweepError(f"the rows drawn vary {key} too: fix it with --where {key}=VALUE")
    if ratio is not None and not on_axis and len({r.get(ratio[0]) for r in chosen}) > 1:
        raise SweepError(f"the ratio's {ratio[0]} takes several values: pick one with --where "
                         f"{ratio[0]}=VALUE")
    seen: set[tuple[float, float]] = set()
    out = []
    for r in chosen:
        cell = (r[x], r[y])
        if cell in seen:
            raise SweepError(f"two cases at {x} = {cell[0]:g}, {y} = {cell[1]:g}")
        seen.add(cell)
        value = _value(r, merit)
        runs = [r]
        if ratio is not None:
            other = base.get((ratio[1] if ratio[0] == x else cell[0],
                              ratio[1] if ratio[0] == y else cell[1]))
            if other is not None:
                runs.append(other)
            value = _value(other, merit) / value if value else math.nan
        bad = [str(run.get("status")) for run in runs if not run.get("stable")]
        out.append((float(cell[0]), float(cell[1]), value, bad[0] if bad else "stable",
                    any(disagrees(run) for run in runs)))
    if not out:
        raise SweepError("no case to draw (check --where)")
    return out


def disagrees(row: Mapping[str, Any]) -> bool:
    """Whether a row's linear prediction (``sweep --linear``: ``linear_status`` stable or
    unstable) says otherwise than its simulated verdict."""
    predicted = row.get("linear_status")
    return predicted in ("stable", "unstable") and \
        (predicted == "stable") != bool(row.get("stable"))


def heat_map(rows: Sequence[Mapping[str, Any]], x: str, y: str, merit: str,
             path: str | Path, *, where: Mapping[str, float] | None = None,
             ratio: tuple[str, float] | None = None, title: str | None = None,
             force: bool = False) -> Path:
    """Draw ``merit`` over ``x`` and ``y`` from a sweep's rows (module docstring) into the
    PNG ``path`` (written through :mod:`modelgen.output`); returns the path."""
    from matplotlib.colors import LogNorm, Normalize

    from ..figures import check_plot, new_figure, write_plot

    check_plot(path, force=force)
    if not rows:
        raise SweepError("the sweep table has no rows")
    cells = _cells(rows, x, y, merit, where or {}, ratio)
    xs = sorted({c[0] for c in cells})
    ys = sorted({c[1] for c in cells})
    values = np.array([c[2] for c in cells])
    stable = np.array([c[3] == "stable" for c in cells])
    finite = values[np.isfinite(values) & stable]
    positive = finite.size and finite.min() > 0 and finite.max() / finite.min() > 20
    norm = LogNorm(finite.min(), finite.max()) if positive else \
        Normalize(*(finite.min(), finite.max()) if finite.size else (0.0, 1.0))
    fig, axes = new_figure(1, 1, (7.0, 5.2))
    ax = axes[0, 0]
    label = merit if ratio is None else f"{merit}: ratio, {ratio[0]} = {ratio[1]:g} over this"
    bar = f"{label} [{merit_unit(merit, ratio is not None)}]"
    if len(xs) > MAX_CELLS or len(ys) > MAX_CELLS:
        good = [c for c in cells if c[3] == "stable"]
        pts = ax.scatter([c[0] for c in good], [c[1] for c in good], c=[c[2] for c in good],
                         norm=norm, cmap="viridis", s=18)
        bad = [c for c in cells if c[3] != "stable"]
        ax.scatter([c[0] for c in bad], [c[1] for c in bad], marker="x", color="red", s=30,
                   label="not stable")
        odd = [c for c in cells if c[4]]
        if odd:
            ax.scatter([c[0] for c in odd], [c[1] for c in odd], marker="o", s=120,
                       facecolors="none", edgecolors="black",
                       label="linear prediction disagrees")
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        if bad or odd:
            ax.legend(fontsize=8)
        fig.colorbar(pts, ax=ax, label=bar)
    else:
        grid = np.full((len(ys), len(xs)), np.nan)
        for cx, cy, v, status, _ in cells:
            if status == "stable":
                grid[ys.index(cy), xs.index(cx)] = v
        image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis", norm=norm)
        annotate = len(xs) * len(ys) <= MAX_ANNOTATED
        for cx, cy, v, status, disagree in cells:
            i, j = ys.index(cy), xs.index(cx)
            if disagree:
                ax.add_patch(_ring(j, i))
            if status != "stable":
                ax.add_patch(_hatch(j, i))
                ax.text(j, i, LETTERS.get(status, "?"), ha="center", va="center",
                        color="red", fontsize=13, fontweight="bold")
                if annotate and math.isfinite(v):
                    ax.text(j, i - 0.3, f"{v:.3g}", ha="center", va="center", color="red",
                            fontsize=6)
            elif annotate and math.isfinite(v):
                light = float(norm(v)) > 0.6  # viridis is light at the top
                ax.text(j, i, f"{v:.3g}", ha="center", va="center",
                        color="black" if light else "white", fontsize=7)
        ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs], rotation=45 if len(xs) > 8
                      else 0)
        ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys])
        ax.set_xlabel(x)
        ax.set_ylabel(y)
        fig.colorbar(image, ax=ax, label=bar)
    import textwrap

    text = title or (f"{label}; not stable (uncoloured, out of the colour scale): "
                     + ", ".join(f"{letter} {status}" for status, letter in LETTERS.items())
                     + ("; ringed: the linear prediction disagrees with the simulation"
                        if any(c[4] for c in cells) else ""))
    ax.set_title("\n".join(textwrap.wrap(text, TITLE_WIDTH)), fontsize=8)
    return write_plot(path, fig, force=force)


def _ring(j: int, i: int) -> Any:
    from matplotlib.patches import Circle

    return Circle((j, i), 0.42, fill=False, edgecolor="black", linewidth=2.0)


def _hatch(j: int, i: int) -> Any:
    from matplotlib.patches import Rectangle

    return Rectangle((j - 0.5, i - 0.5), 1.0, 1.0, fill=False, hatch="///",
                     edgecolor="red", linewidth=0.0)


__all__ = ["LETTERS", "check_plot_keys", "disagrees", "heat_map", "merit_unit", "plot_file_name"]
