"""Plain JSON, the one module of it: numpy values as Python numbers, NaN and infinities as ``null`` (never
``NaN``/``Infinity``), and the canonical JSON that case ids hash.

``json.dumps`` writes ``NaN`` and ``Infinity`` by default, which is not JSON
(RFC 8259) and breaks strict readers; every JSON file the project writes goes
through :func:`dumps` (files), :func:`compact` (the store's columns) or
:func:`canonical` (the text a batch case's id is the sha256 of). :func:`plain`
is one value as a Python value (messages show ``1.5``, not ``np.float64(1.5)``).
"""
from __future__ import annotations

import json
import math
import os

import numpy as np


def plain(value):
    """A numpy scalar as its Python value (anything else unchanged)."""
    if isinstance(value, np.generic):
        return value.item()
    return value


def plain_value(value):
    """A value as JSON can hold it: numpy scalars and arrays as Python values, other objects as their text."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    value = plain(value)
    if isinstance(value, (str, int, float, bool, type(None), list, dict, tuple)):
        return value
    return str(value)


def json_ready(value, str_keys=False):
    """``value`` with numpy scalars and arrays as Python values and non-finite floats as None.

    ``str_keys``: every mapping key as a string (as JSON writes it).
    """
    if isinstance(value, dict):
        return {(str(k) if str_keys else k): json_ready(v, str_keys) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [json_ready(v, str_keys) for v in value]
    value = plain(value)
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def default(obj):
    """The ``default`` of ``json.dumps``: numpy values, paths, sets and tuples; anything else is a TypeError."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (set, frozenset, tuple)):
        return list(obj)
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def _canonical_default(obj):
    if isinstance(obj, (set, frozenset)):  # no order: a hash of it would not be reproducible
        raise TypeError(f"case input of type {type(obj).__name__} cannot be hashed")
    try:
        return default(obj)
    except TypeError:
        raise TypeError(f"case input of type {type(obj).__name__} cannot be hashed") from None


def dumps(doc, indent=2) -> str:
    """Strict JSON text of ``doc`` (see :func:`json_ready`), indented: the JSON files the project writes."""
    return json.dumps(json_ready(doc), indent=indent, allow_nan=False)


def compact(obj) -> str:
    """Strict JSON text of ``obj`` on one line without spaces (NaN and infinities as null)."""
    return json.dumps(json_ready(obj), default=default, separators=(",", ":"), allow_nan=False)


def canonical(obj) -> str:
    """Canonical JSON: sorted keys, no spaces, ASCII, shortest round-trip floats, no NaN (a ValueError).

    The text a batch case's id hashes: it must not change from one version to the next.
    """
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False,
                      default=_canonical_default)


__all__ = ["plain", "plain_value", "json_ready", "default", "dumps", "compact", "canonical"]
