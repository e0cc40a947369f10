"""The harness's one CSV writer: rows of dicts to a CSV file or string."""

from __future__ import annotations

import csv
import io
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["csv_text", "write_csv"]


def _cell(v: Any) -> Any:
    return repr(float(v)) if isinstance(v, (float, np.floating)) else v


def csv_text(rows: Iterable[dict[str, Any]]) -> str:
    """Rows as CSV text: the union of the keys in first-seen order ("" where a row lacks one), floats with
    repr precision, fields quoted only where needed (a comma, a quote, a line break)."""
    rows = list(rows)
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(keys)
    w.writerows([_cell(r.get(k, "")) for k in keys] for r in rows)
    return buf.getvalue()


def write_csv(path: str | Path, rows: Iterable[dict[str, Any]]) -> Path:
    """Write :func:`csv_text` of ``rows`` to ``path`` (parent folders created); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(csv_text(rows))
    return path
