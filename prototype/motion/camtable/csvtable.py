"""The CSV tables: ``generic`` (master, slave; linear) and ``xyva`` (with the slave's first three
derivatives with respect to the master; quintic Hermite), ``#`` header lines first.
"""
from __future__ import annotations

import os

import numpy as np

from prototype.errors import LawError

from .formats import CamTable, _header_lines


def _write_csv(fh, text, values, meta, **_) -> None:
    mu, su = meta["master_unit"], meta["slave_unit"]
    linear = meta["interpolation"].startswith("linear")
    if linear:
        columns = f"master_{mu}, slave_{su}"
        rows = [",".join(r) for r in zip(text[0], text[1])]
    else:
        columns = (f"master_{mu}, slave_{su}, velocity_{su}_per_{mu}, acceleration_{su}_per_{mu}2, "
                   f"jerk_{su}_per_{mu}3")
        rows = [",".join(r) for r in zip(*text)]
    header = _header_lines(meta, columns)
    if not linear:
        header.append("jerk at a segment boundary: value of the segment starting there; "
                      "last row: end of the last segment")
    fh.write("".join(f"# {line}\n" for line in header))
    fh.write("".join(row + "\n" for row in rows))


def read_table(path: str | os.PathLike) -> tuple[dict, np.ndarray]:
    """Read a ``generic`` or ``xyva`` CSV table: ``(header, data)`` (data of shape ``(points, columns)``)."""
    name = os.fspath(path)
    header = {}
    try:
        with open(path, encoding="utf-8") as fh:
            lines = fh.read().splitlines()
    except FileNotFoundError:
        raise LawError(f"cam table {name}: not found") from None
    rows = []
    for i, line in enumerate(lines):
        if line.startswith("#"):
            body = line[1:].strip()
            if ":" in body:
                key, value = body.split(":", 1)
                header[key.strip()] = value.strip()
        elif line.strip():
            try:
                rows.append([float(x) for x in line.split(",")])
            except ValueError:
                raise LawError(f"cam table {name}: line {i + 1} is not comma-separated numbers") from None
    return header, np.array(rows)


def _read_csv(fmt: str, path: str | os.PathLike) -> CamTable:
    """A ``generic`` or ``xyva`` table read back."""
    header, data = read_table(path)
    if data.ndim != 2 or data.shape[1] not in (2, 5):
        raise LawError(f"cam table {os.fspath(path)}: expected 2 or 5 columns, got shape {data.shape}")
    cols = [data[:, c] for c in range(data.shape[1])]
    return CamTable(fmt, cols[0], cols[1], *(cols[2:] if len(cols) == 5 else ()), header=header)
