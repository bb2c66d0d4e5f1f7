"""CSV output of the analyses: one header line, one row per sample, SI units in the names
(angles converted to degrees where the column name says ``_deg``)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

__all__ = ["write_csv"]


def write_csv(path: Path, columns: Mapping[str, np.ndarray | list], fmt: str = "%.6g") -> Path:
    """Write equal-length columns to ``path`` (parent folders are created).

    Parameters
    ----------
    path
        File to write.
    columns
        Column name -> values; numbers are written with ``fmt``, strings as they are.
    fmt
        printf format of numbers.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    names = list(columns)
    data = [np.asarray(columns[n]) for n in names]
    lengths = {len(c) for c in data}
    if len(lengths) > 1:
        raise ValueError(f"columns of {path.name} have different lengths {sorted(lengths)}")
    cells = []
    for c in data:
        if c.dtype.kind in "fiub":
            cells.append(np.char.mod(fmt, c.astype(float)))
        else:
            cells.append(c.astype(str))
    rows = np.column_stack(cells) if cells and len(data[0]) else np.zeros((0, len(names)), str)
    with path.open("w", encoding="utf-8") as fh:
        fh.write(",".join(names) + "\n")
        fh.writelines(",".join(row) + "\n" for row in rows.tolist())
    return path
