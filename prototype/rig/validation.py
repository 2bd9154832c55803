"""Validation of a rig file's tables against the schema: unknown and missing keys, types, ranges, points
and tables; the checks across sections; every error a one-line :class:`~prototype.errors.RigError` naming the
file, the key and the value, and what is allowed.
"""
from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import fields
from typing import TYPE_CHECKING

import numpy as np

from ..errors import RigError

if TYPE_CHECKING:
    from .model import Rig


def _plain(v):
    """A number as a plain Python value (no ``np.float64(...)`` in messages)."""
    if isinstance(v, np.generic):
        return v.item()
    return v


def _where(src, key):
    return f"{src}: key '{key}'"


def _check_number(value, key, src, meta, allow_none=False):
    if value is None and allow_none:
        return None
    unit = meta.get("unit") or ""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise RigError(f"{_where(src, key)} = {_plain(value)!r}: must be a number{' [' + unit + ']' if unit else ''}")
    value = float(value)
    if not math.isfinite(value):
        raise RigError(f"{_where(src, key)} = {value!r}: must be finite")
    lo = meta.get("min")
    if lo is not None:
        if meta.get("min_inclusive") and value < lo:
            raise RigError(f"{_where(src, key)} = {value!r}: must be >= {lo:g} {unit}".rstrip())
        if not meta.get("min_inclusive") and value <= lo:
            raise RigError(f"{_where(src, key)} = {value!r}: must be > {lo:g} {unit}".rstrip())
    hi = meta.get("max")
    if hi is not None and value > hi:
        raise RigError(f"{_where(src, key)} = {value!r}: must be <= {hi:g} {unit}".rstrip())
    return value


def _is_num(v):
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


def _check_vector(value, key, src, n_min=2, n_max=3, what="a point [x, y] of numbers [m]"):
    if (not isinstance(value, (list, tuple)) or not n_min <= len(value) <= n_max
            or not all(_is_num(v) for v in value)):
        raise RigError(f"{_where(src, key)} = {_plain(value)!r}: must be {what}")
    return tuple(float(v) for v in value)


def _check_table(value, key, src):
    if not isinstance(value, (list, tuple)) or len(value) < 2 or not all(_is_num(v) for v in value):
        raise RigError(f"{_where(src, key)} = {_plain(value)!r}: must be a list of at least 2 numbers")
    return tuple(float(v) for v in value)


def _parse_section(cls, table, src):
    """Validate one table against a spec class: unknown keys, required keys, types, ranges."""
    if not isinstance(table, dict):
        raise RigError(f"{src}: must be a table of keys, got {_plain(table)!r}")
    names = {f.name: f for f in fields(cls)}
    unknown = sorted(set(table) - set(names))
    if unknown:
        close = difflib.get_close_matches(unknown[0], list(names), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise RigError(f"{_where(src, unknown[0])}: unknown key{hint}; allowed keys: {', '.join(names)}")
    kwargs = {}
    for name, f in names.items():
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        if name not in table:
            if required:
                unit = f.metadata.get("unit")
                raise RigError(f"{_where(src, name)}: missing required key ({f.metadata['doc']}"
                               f"{' [' + unit + ']' if unit else ''})")
            continue
        value = table[name]
        ftype = str(f.type)
        choices = f.metadata.get("choices")
        if name == "pole_pairs":
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 1000:
                raise RigError(f"{_where(src, name)} = {_plain(value)!r}: must be an integer from 1 to 1000")
            kwargs[name] = int(value)
        elif choices is not None:
            if value not in choices:
                raise RigError(f"{_where(src, name)} = {_plain(value)!r}: allowed: "
                               f"{', '.join(c for c in choices if c is not None)}")
            kwargs[name] = value
        elif "bool" in ftype:
            if not isinstance(value, bool):
                raise RigError(f"{_where(src, name)} = {_plain(value)!r}: must be true or false")
            kwargs[name] = value
        elif ftype.startswith("str"):
            if value is not None and not isinstance(value, str):
                raise RigError(f"{_where(src, name)} = {_plain(value)!r}: must be a string")
            kwargs[name] = value
        elif name in ("point_a", "point_b", "point"):
            kwargs[name] = value if isinstance(value, str) else _check_vector(value, name, src)
        elif name == "parts":
            if not isinstance(value, (list, tuple)) or not value or not all(isinstance(v, str) for v in value):
                raise RigError(f"{_where(src, name)} = {_plain(value)!r}: must be a non-empty list of part names")
            kwargs[name] = tuple(value)
        elif name == "points_assembly":
            if not isinstance(value, dict):
                raise RigError(f"{_where(src, name)} = {_plain(value)!r}: must be a table {{name = [x, y]}}")
            kwargs[name] = {str(k): _check_vector(v, f"points_assembly.{k}", src) for k, v in value.items()}
        elif name == "points":
            if not isinstance(value, dict):
                raise RigError(f"{_where(src, name)} = {_plain(value)!r}: must be a table {{name = [x, y]}}")
            kwargs[name] = {str(k): _check_vector(v, f"points.{k}", src) for k, v in value.items()}
        elif name == "pose":
            kwargs[name] = _check_vector(value, name, src, 3, 3, "[x (m), y (m), phi (deg)] of numbers")
        elif name in ("axis", "direction"):
            v = _check_vector(value, name, src, 2, 2, "a direction [x, y] of numbers")
            if math.hypot(*v) == 0.0:
                raise RigError(f"{_where(src, name)} = {list(v)}: must not be zero")
            kwargs[name] = v
        elif name in ("force", "position", "master_deg"):
            kwargs[name] = _check_table(value, name, src)
        elif name == "center_of_mass":
            kwargs[name] = _check_vector(value, name, src)
        else:
            kwargs[name] = _check_number(value, name, src, f.metadata, allow_none="None" in ftype)
    return cls(**kwargs)


def _old_format_hint(data, src):
    if "friction" in data or (isinstance(data.get("linkage"), dict) and "crank_length" in data["linkage"]):
        raise RigError(
            f"{src}: this is the old slider-crank rig format ([friction], [linkage] crank_length/rod_length); rigs are "
            "now generic linkages: bodies with poses and points, [joints.NAME] with their friction (see docs/rigs.md "
            "and the bundled rig 'paper')"
        )


def _check_cross(rig: Rig, src: str) -> None:
    ct = rig.controller
    if not (ct.current_period <= ct.velocity_period <= ct.position_period):
        raise RigError(
            f"{src} [controller]: periods current {ct.current_period:g} s <= velocity {ct.velocity_period:g} s "
            f"<= position {ct.position_period:g} s required"
        )
    for key in ("velocity_period", "position_period"):
        ratio = getattr(ct, key) / ct.current_period
        if abs(ratio - round(ratio)) > 1e-9:
            raise RigError(
                f"{src} [controller]: key '{key}' = {getattr(ct, key)!r}: must be a whole multiple of "
                f"current_period = {ct.current_period!r} s"
            )
    dr = rig.drive
    if dr.chopper_on_voltage <= dr.dc_bus_peak_voltage:
        raise RigError(
            f"{src} [drive]: key 'chopper_on_voltage' = {dr.chopper_on_voltage!r}: must be > dc_bus_peak_voltage = "
            f"{dr.dc_bus_peak_voltage!r} V"
        )
