"""One arm's experiments in two elastic fields, side by side (``modelgen reproduce --field``).

The arm file's own elastic field (the paper's lumped cantilever for ADAM) is what
:func:`modelgen.sim.reproduce.reproduce` runs; with a second field every elastic link is put
in that field (:func:`modelgen.model.fields.arm_with_field`), the arm is derived, decomposed
and controlled afresh, and the same experiments run on it. This module holds what compares
the two: the choice of the second arm, the table of both sets of figures of merit and the
sweep of locked-joint frequencies over one joint (paper Fig. 4 style).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from ..errors import ModelgenError
from ..model.arm import Arm
from ..model.fields import FIELDS, arm_with_field
from .merit import FiguresOfMerit, display_unit

#: The plot of the frequency sweep, written beside the report.
MODES_PLOT = "fields-modes.png"


def field_label(arm: Arm) -> str:
    """The elastic field of ``arm``'s links: one of :data:`FIELDS`, or ``"mixed"``."""
    fields = {link.field for link in arm.elastic_links}
    return fields.pop() if len(fields) == 1 else "mixed"


def arm_in_field(arm: Arm, field: str) -> Arm:
    """``arm`` with every elastic link in ``field``, to compare with the file's own. Raises
    :class:`ModelgenError` for an unknown field, an arm without elastic links, or one whose
    links are all in ``field`` already (there would be nothing to compare)."""
    if field not in FIELDS:
        raise ModelgenError(f"--field: unknown elastic field {field!r}; known: "
                            f"{', '.join(FIELDS)}")
    if not arm.elastic_links:
        raise ModelgenError(f"--field: {arm.name} has no elastic links to put in a field")
    if field_label(arm) == field:
        raise ModelgenError(f"--field: every elastic link of {arm.name} is in the {field} "
                            "field already; name the other field to compare with")
    return arm_with_field(arm, field)


def merit_table(labels: tuple[str, str], first: Mapping[str, FiguresOfMerit],
                second: Mapping[str, FiguresOfMerit],
                forces: tuple[Mapping[str, float], Mapping[str, float]] = ({}, {}),
                window: int = 1) -> str:
    """A Markdown table of both fields' figures of merit, experiment by experiment: the
    settled contact force [N] (with the static prediction where given), and per deflection
    its RMS over RMS window ``window`` (default 0.5-1 s) [mm, rotations mrad] and its 10 %
    decay time [s], for the deflections of the first that the second has (by name);
    the last column is the second field's change against the first."""
    a_name, b_name = labels
    lines = [f"| experiment | quantity | {a_name} | {b_name} | {b_name} / {a_name} |",
             "|---|---|--:|--:|--:|"]
    for name, fa in first.items():
        fb = second[name]
        rows = [("f_n settled [N]", fa.settled_force, fb.settled_force, "{:.4f}")]
        sa, sb = forces[0].get(name), forces[1].get(name)
        if sa is not None and sb is not None and math.isfinite(sa + sb):
            rows.append(("static f_n [N]", sa, sb, "{:.4f}"))
        k = min(window, len(fa.windows) - 1)
        w0, w1 = fa.windows[k]
        names = {d.name for d in fb.deflections}
        shared = [d for d in fa.deflections if d.name in names]
        for da, db in ((d, fb.deflection(d.name)) for d in shared):
            rows.append((f"{da.name} RMS {w0:g}-{w1:g} s [{display_unit(da.unit)}]",
                         1e3 * da.rms[k], 1e3 * db.rms[min(k, len(db.rms) - 1)], "{:.4g}"))
            rows.append((f"{da.name} t10 [s]", da.decay_time, db.decay_time, "{:.3g}"))
        for quantity, va, vb, fmt in rows:
            lines.append(f"| {name} | {quantity} | {_cell(va, fmt)} | {_cell(vb, fmt)} | "
                         f"{_ratio(va, vb)} |")
    return "\n".join(lines)


def _cell(value: float, fmt: str) -> str:
    return "never" if math.isinf(value) else fmt.format(value)


def _ratio(a: float, b: float) -> str:
    if not (math.isfinite(a) and math.isfinite(b)) or abs(a) < 1e-12:
        return "-"
    return f"{b / a:.3g}"


def section(labels: tuple[str, str], table: str, statements: Sequence[str],
            frequency_table: str, plots: Sequence[str]) -> str:
    """The report section comparing the fields: the figures-of-merit table, the suppression
    statements of each field, the frequency sweep as text and the links to the plots (paths
    relative to the report)."""
    a_name, b_name = labels
    parts = [f"The same experiments with every elastic link in the {b_name} field (derived, "
             f"decomposed, controlled and emitted afresh; CSV and plots in `{b_name}/`), beside "
             f"the arm file's own ({a_name}).", "", table, ""]
    parts += [s for s in statements if s]
    parts += ["", "Locked-joint frequencies of both fields (deflections 0, gravity stiffness "
              "left out):", "", "```", frequency_table, "```", ""]
    parts += [f"![{p.rsplit('/', 1)[-1].rsplit('.', 1)[0]}]({p})" for p in plots]
    return "\n".join(parts)
