"""SEW-EURODRIVE MOVI-C curve point table: the number of points, then ``master<TAB>slave`` lines (or
``;``-separated); linear interpolation.
"""
from __future__ import annotations

import re

import numpy as np

from prototype.errors import LawError

from .formats import CamTable


def _write_sew(fh, text, values, meta, separator="tab", **_) -> None:
    sep = "\t" if separator == "tab" else ";"
    fh.write(f"{len(text[0])}\n")
    fh.write("".join(f"{m}{sep}{s}\n" for m, s in zip(text[0], text[1])))


def _read_sew(name: str, text: str) -> CamTable:
    lines = [line for line in text.splitlines() if line.strip()]
    try:
        n = int(lines[0].strip())
    except (ValueError, IndexError):
        raise LawError(f"cam table {name}: the first line must be the number of points") from None
    if len(lines) - 1 != n:
        raise LawError(f"cam table {name}: first line says {n} points, the file has {len(lines) - 1}")
    pairs = []
    for i, line in enumerate(lines[1:], start=2):
        parts = re.split(r"[\t;]", line.strip())
        try:
            if len(parts) != 2:
                raise ValueError
            pairs.append([float(p.strip().replace(",", ".")) for p in parts])
        except ValueError:
            raise LawError(f"cam table {name}: line {i} is not 'master<TAB or ;>slave'") from None
    data = np.array(pairs).reshape(-1, 2)
    return CamTable("sew", data[:, 0], data[:, 1])
