"""The table of every case of a sweep, as Parquet (pyarrow) and CSV, written through
:mod:`modelgen.output`, and read back for plots.

One row per case, in the sweep's order: ``case`` (its number), the swept keys, ``status``,
``stable``, ``reason``, ``seconds`` (wall time of the run), ``contact_lost_fraction``, then the
figures of merit (:meth:`modelgen.sim.merit.FiguresOfMerit.as_dict`: ``f_n_settled`` [N],
``<deflection>_rms_<a>_<b>`` [m] ...), ``f_n_final`` [N] and ``hash`` (the case's inputs). A
figure a failed case does not have is empty (null in Parquet, an empty field in CSV).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from ..output import OutputFolder

PARQUET = "results.parquet"
CSV = "results.csv"
#: The columns after the swept keys, in this order (then the figures of merit).
LEADING = ("status", "stable", "reason", "seconds", "contact_lost_fraction", "f_n_settled")
#: The largest table read back [bytes].
MAX_TABLE_BYTES = 256 * 1024 * 1024


def columns(keys: Sequence[str], rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The column order: ``case``, the keys, :data:`LEADING`, the other columns as first met,
    ``hash`` last."""
    out = ["case", *keys, *LEADING]
    seen = set(out) | {"hash"}
    for row in rows:
        for name in row:
            if name not in seen:
                seen.add(name)
                out.append(name)
    return [*out, "hash"]


def _kind(values: Sequence[Any]) -> str:
    present = [v for v in values if v is not None]
    if present and all(isinstance(v, bool) for v in present):
        return "bool"
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return "int" if present and all(isinstance(v, int) for v in present) else "float"
    return "text"


def table_bytes(keys: Sequence[str], rows: Sequence[Mapping[str, Any]], *,
                names: Sequence[str] | None = None) -> tuple[bytes, str]:
    """``(Parquet bytes, CSV text)`` of ``rows`` (each a case's parameters and results), in
    the columns ``names`` (default :func:`columns`)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    names = list(names) if names is not None else columns(keys, rows)
    arrays, fields = [], []
    for name in names:
        values = [row.get(name) for row in rows]
        kind = _kind(values)
        if kind == "text":
            values = [None if v is None else str(v) for v in values]
        typ = {"bool": pa.bool_(), "int": pa.int64(), "float": pa.float64(),
               "text": pa.string()}[kind]
        arrays.append(pa.array(values, type=typ))
        fields.append(pa.field(name, typ))
    table = pa.Table.from_arrays(arrays, schema=pa.schema(fields))
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(names)
    for row in rows:
        writer.writerow([_csv_value(row.get(name)) for name in names])
    return sink.getvalue().to_pybytes(), text.getvalue()


def _csv_value(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("nan" if math.isnan(value)
                                                         else "inf" if value > 0 else "-inf")
    return str(value)


def write_table(out: str | Path, keys: Sequence[str], rows: Sequence[Mapping[str, Any]], *,
                force: bool = False) -> list[Path]:
    """Write :data:`PARQUET` and :data:`CSV` into ``out``; returns their paths."""
    parquet, text = table_bytes(keys, rows)
    return OutputFolder(out, force=force).write({PARQUET: parquet, CSV: text})


def read_table(folder: str | Path) -> list[dict[str, Any]]:
    """The rows of a sweep's :data:`PARQUET` in ``folder`` (a regular file of at most
    :data:`MAX_TABLE_BYTES`; columns of numbers, booleans and text only). Raises
    :class:`~modelgen.errors.ModelgenError` naming the file."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from ..errors import ModelgenError

    path = Path(folder) / PARQUET
    if path.is_symlink() or not path.is_file():
        raise ModelgenError(f"{path}: no sweep table there (run modelgen sweep ... --out "
                            f"{folder} first)")
    if path.stat().st_size > MAX_TABLE_BYTES:
        raise ModelgenError(f"{path}: larger than {MAX_TABLE_BYTES} bytes")
    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as exc:
        raise ModelgenError(f"{path}: not a sweep table ({exc})") from None
    for f in table.schema:
        if not (pa.types.is_floating(f.type) or pa.types.is_integer(f.type)
                or pa.types.is_boolean(f.type) or pa.types.is_string(f.type)):
            raise ModelgenError(f"{path}: column {f.name!r} has type {f.type}; a sweep table "
                                "has numbers, booleans and text")
    return table.to_pylist()


__all__ = ["CSV", "PARQUET", "columns", "read_table", "table_bytes", "write_table"]
