"""``episodes.csv``: its columns, and its rows to text and back (numbers rounded as the file keeps them)."""

from __future__ import annotations

import csv
import io

from benchmarks.experiment.spec import RunError

def csv_columns(agents, extras) -> dict:
    """The columns of ``episodes.csv`` in order, each with the format of its values."""
    cols = {"episode": "d", "steps": "d", "length": "d", "duration_s": ".1f"}
    cols.update({f"return_{a}": ".4f" for a in agents})
    cols.update({"end_reason": "s", "bumps": "d", "prohibited": "d", "catches": "d",
                 "engaged_fraction": ".4f"})
    cols.update({x: ".4f" for x in extras})
    return cols


def _digits(fmt: str):
    """Decimals of a float column's format (``".4f"`` -> 4), None for other columns."""
    return int(fmt[1:-1]) if fmt.endswith("f") else None


def csv_row(columns: dict, values: dict) -> dict:
    """A row of `values` for these columns, floats rounded to the decimals the CSV keeps: the row
    in memory is then exactly the row read back from episodes.csv (a resumed run's earlier rows)."""
    return {k: round(values[k], d) if (d := _digits(f)) is not None and values[k] is not None else values[k]
            for k, f in columns.items()}


def format_rows(columns: dict, rows: list) -> str:
    """The CSV text of `rows` (dicts of numbers and strings): the one place rows become text."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in rows:
        writer.writerow(["" if row[k] is None else format(row[k], f) for k, f in columns.items()])
    return buf.getvalue()


def parse_rows(columns: dict, text: str, where, limit: int) -> list:
    """The first `limit` rows back from the CSV text of :func:`format_rows` (numbers as numbers)."""
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header != list(columns):
        raise RunError(f"{where}: columns {header} are not this run's {list(columns)}")
    kinds = {"d": int, "s": str}
    rows = []
    for line, values in enumerate(reader, start=2):
        if len(rows) == limit:
            break
        try:
            if len(values) != len(columns):
                raise ValueError(f"{len(values)} fields, expected {len(columns)}")
            rows.append({k: (kinds.get(f, float)(v) if v != "" else None)
                         for (k, f), v in zip(columns.items(), values)})
        except ValueError as e:
            raise RunError(f"{where}, line {line}: {e}") from None
    return rows

