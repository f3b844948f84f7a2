"""CSV tables of the QA report, written atomically."""

from __future__ import annotations

import csv
import io
from pathlib import Path

from ..io.atomic import atomic_write_text

__all__ = ["write_table"]


def _cell(v: object) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.4f}"
    return str(v)


def write_table(path: str | Path, rows: list[dict], columns: list[str] | None = None) -> None:
    """Rows of dicts as CSV; floats with 4 decimals, None as empty."""
    columns = columns or (list(rows[0]) if rows else [])
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in columns])
    atomic_write_text(path, out.getvalue())
