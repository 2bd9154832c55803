"""Batch runs: many cases in worker processes or on a Dask cluster, recorded in a resumable store.

A *case* is a rig, parameter overrides (``{"section.key": value}``, see
:meth:`prototype.rig.Rig.with_overrides`) and either a motion law to simulate
or an optimisation request (arguments of :func:`prototype.optimize.optimize`).
A *batch* is a named list of cases; generators make them from lists,
Cartesian products (:func:`grid`) and two-level full factorial designs with
relative levels (:func:`factorial`). A batch file (TOML, :func:`load_batch`)
describes one; ``prototype batch BATCH.toml --store PATH.db`` runs it.

Each case is keyed by :func:`case_id`, the sha256 of the canonical JSON of its
full inputs: the resolved rig (every parameter, resolved body properties
included), the overrides, the law (the cam as :meth:`Cam.to_dict`) or the
optimisation request, fidelity, cycles, step, sub-steps, stability check, the
project version and a digest of the model's source files
(:func:`prototype.source_digest`: a changed model is never taken as
finished). The parent process resolves the cases, registers them in
the store (:class:`prototype.store.CaseStore`) and writes each outcome in one
transaction as it arrives; workers only compute. Running the same batch again
skips finished cases, so a killed run (even ``kill -9``) loses only the cases
in flight. A case that raises is recorded as failed with its message and the
others go on.

Where cases run (:func:`run_batch`):

* local worker processes (default, as many as cores): started with the
  ``spawn`` method (Exudyn and numba do not survive ``fork`` reliably) and
  with ``OMP/OPENBLAS/MKL/NUMBA_NUM_THREADS=1``; each keeps one built
  :class:`prototype.simulation.Simulation` per (rig, fidelity, mechanism
  parameters), so a model is built once per worker (an Exudyn system with
  Python user functions does not pickle: models are never shipped);
* a Dask cluster (``scheduler="tcp://host:8786"``, needs
  ``dask[distributed]``), or a local Dask cluster (``dask_local=True``);
* in the calling process (``workers=0``: debugging, small batches).
"""
from __future__ import annotations

import collections
import hashlib
import itertools
import json
import logging
import math
import os
import signal
import socket
import statistics
import threading
import time
import traceback
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping, Sequence

from .errors import PrototypeError, RigError
from .progress import step

from .tomlfile import load_toml

log = logging.getLogger(__name__)

__all__ = ["Case", "Batch", "BatchReport", "BatchRunner", "BatchError", "run_batch", "load_batch", "batch_from_dict",
           "grid", "factorial", "factorial_design", "case_inputs", "case_id", "resolve"]

FIDELITIES = ("multibody", "reduced")
#: arguments of :func:`prototype.optimize.optimize` a request may give, with their defaults
OPTIMIZE_DEFAULTS = {"cost": "energy", "spline": "cubic", "breakpoints": 10, "fidelity": "reduced", "starts": 1,
                     "limits": None, "verify": True, "seed": 0, "gradients": "exact"}
OPTIMIZE_EXTRA = ("cycle", "max_iterations", "polish_iterations", "ftol", "report_cycles")
#: environment of every worker process: one thread each
THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
              "NUMBA_NUM_THREADS": "1", "VECLIB_MAXIMUM_THREADS": "1", "NUMEXPR_NUM_THREADS": "1"}
#: built simulations a worker keeps (least recently used dropped first)
SIMULATION_CACHE_SIZE = 8


class BatchError(PrototypeError):
    """An invalid batch file or case, or a batch that cannot run (Dask missing, scheduler unreachable)."""


# =========================================================================== cases and batches


@dataclass(frozen=True)
class Case:
    """One case: a rig with overrides and a law to simulate, or an optimisation request.

    Parameters
    ----------
    overrides : mapping
        ``{"section.key": value}`` rig changes (``payload.mass`` too).
    rig : str, Path or Rig
        Bundled rig name, rig file or a loaded rig.
    law : str, Path, Cam or dict
        ``"poly5"`` (the rig's reference cycle, after the overrides), a
        ``law.json`` file, a :class:`prototype.motion.cam.Cam` or its dict.
        Ignored by an optimisation request (it starts from Poly5).
    optimize : mapping or None
        An optimisation request: keyword arguments of
        :func:`prototype.optimize.optimize` (``cost``, ``spline``,
        ``breakpoints``, ``fidelity``, ``starts``, ``limits``, ``verify``,
        ``seed``, ``cycle``, ``max_iterations``, ``polish_iterations``,
        ``ftol``, ``report_cycles``). None: simulate ``law``.
    fidelity : {'multibody', 'reduced'}
        Fidelity of a simulation case.
    cycles : int
        Cycles of a simulation case.
    step : float
        Mechanical step [s].
    substeps : int
        Electrical sub-steps per step.
    check_stability : bool
        Refuse a rig whose sampled cascade is unstable (the case fails).
    label : str, optional
        Shown in the progress and exports; not part of the case's key.
    machine : str, Path or Machine, optional
        A machine case (:mod:`prototype.machine`): the machine simulated on its
        bus and with every axis on its own; ``overrides`` are machine overrides
        (:meth:`prototype.machine.Machine.with_overrides`: ``bus.KEY``,
        ``axes.NAME.phase_deg``, ``axes.NAME.SECTION.KEY``); ``rig`` and ``law``
        are not used.
    """

    overrides: Mapping = field(default_factory=dict)
    rig: Any = "paper"
    law: Any = "poly5"
    optimize: Mapping | None = None
    fidelity: str = "multibody"
    cycles: int = 1
    step: float = 125e-6
    substeps: int = 2
    check_stability: bool = True
    label: str | None = None
    machine: Any = None  #: a machine (bundled name, file or Machine) instead of ``rig``: a machine case


@dataclass
class Batch:
    """A named list of cases.

    ``timeseries``: save every case's time series in the store too.
    ``spec``: the batch description kept in the store (the parsed batch file).
    """

    name: str
    cases: list
    timeseries: bool = False
    spec: Any = None
    source: str | None = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name.strip():
            raise BatchError(f"batch name {self.name!r}: must be a non-empty string")
        self.cases = list(self.cases)
        for i, c in enumerate(self.cases):
            if not isinstance(c, Case):
                raise BatchError(f"batch {self.name!r}: case {i} is a {type(c).__name__}, not a Case")


# =========================================================================== generators


def grid(axes: Mapping[str, Sequence]) -> list[dict]:
    """Cartesian product of parameter values.

    Parameters
    ----------
    axes : mapping
        ``{"section.key": [v1, v2, ...]}``; the first key varies slowest.

    Returns
    -------
    list of dict
        One ``{"section.key": value}`` per combination.
    """
    keys = list(axes)
    values = []
    for k in keys:
        v = axes[k]
        if isinstance(v, (str, bytes)) or not isinstance(v, Sequence) or len(v) == 0:
            raise BatchError(f"grid key {k!r} = {v!r}: must be a non-empty list of values")
        values.append(list(v))
    return [dict(zip(keys, combo)) for combo in itertools.product(*values)]


def factorial_design(k: int) -> list[tuple]:
    """Coded two-level full factorial design in standard (Yates) order.

    Row ``i`` has ``-1`` / ``+1`` for each of the ``k`` factors; the first
    factor alternates fastest: ``(-1,-1), (+1,-1), (-1,+1), (+1,+1)`` for ``k = 2``.
    """
    if not (isinstance(k, int) and not isinstance(k, bool) and k >= 1):
        raise BatchError(f"factorial design: {k!r} factors; need an integer >= 1")
    return [tuple(1 if (i >> j) & 1 else -1 for j in range(k)) for i in range(2**k)]


def factorial(levels: Mapping[str, Any], base, center: bool = False) -> list[dict]:
    """Two-level full factorial design: ``2**k`` cases (plus a centre point).

    Parameters
    ----------
    levels : mapping
        ``{"section.key": level}``. A number ``r > 0`` is a relative change:
        the levels are ``base * (1 - r)`` and ``base * (1 + r)`` (``0.1`` for
        +-10 %); a pair ``[low, high]`` gives the two values directly.
    base : Rig or mapping
        Where the base values come from (:meth:`Rig.to_flat_dict` keys).
    center : bool
        Add the centre point (every factor at its base value; relative
        levels only) after the ``2**k`` corner points.

    Returns
    -------
    list of dict
        ``{"section.key": value}`` per run, in standard order
        (:func:`factorial_design`), then the centre point.
    """
    flat = base.to_flat_dict() if hasattr(base, "to_flat_dict") else dict(base)
    keys = list(levels)
    if not keys:
        raise BatchError("factorial design: no factors given")
    lows, highs, centers = [], [], []
    for k in keys:
        lv = levels[k]
        if isinstance(lv, (list, tuple)):
            if len(lv) != 2 or not all(_is_number(x) for x in lv) or lv[0] == lv[1]:
                raise BatchError(f"factorial factor {k!r} = {lv!r}: a pair of levels must be two different numbers")
            lows.append(lv[0])
            highs.append(lv[1])
            centers.append(None)
            continue
        if not _is_number(lv) or not (math.isfinite(lv) and lv > 0):
            raise BatchError(f"factorial factor {k!r} = {lv!r}: the relative level must be a number > 0 "
                             "(0.1 for +-10 %) or a pair [low, high]")
        if k not in flat:
            raise BatchError(f"factorial factor {k!r}: not a rig parameter; use SECTION.KEY (see 'prototype rig')")
        b = flat[k]
        if not _is_number(b):
            raise BatchError(f"factorial factor {k!r}: base value {b!r} is not a number; give [low, high] levels")
        if b == 0:
            raise BatchError(f"factorial factor {k!r}: base value is 0, a relative level changes nothing; "
                             "give [low, high] levels")
        lows.append(b * (1.0 - lv))
        highs.append(b * (1.0 + lv))
        centers.append(b)
    runs = [{k: (hi if s > 0 else lo) for k, s, lo, hi in zip(keys, row, lows, highs)}
            for row in factorial_design(len(keys))]
    if center:
        if any(c is None for c in centers):
            raise BatchError("factorial design: a centre point needs relative levels (or give it as a case)")
        runs.append(dict(zip(keys, centers)))
    return runs


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


# =========================================================================== batch files


_BATCH_KEYS = ("name", "rig", "fidelity", "cycles", "law", "step", "substeps", "check_stability", "timeseries",
               "overrides", "machine")
_CASE_KEYS = ("label", "overrides", "rig", "law", "fidelity", "cycles", "step", "substeps", "check_stability",
              "optimize", "machine")
_TOP_KEYS = ("batch", "cases", "grid", "factorial", "optimize")


def load_batch(path) -> Batch:
    """Read a batch file (TOML); see :func:`batch_from_dict` for the format.

    Raises
    ------
    BatchError
        Unreadable file, invalid TOML, unknown keys or invalid values (the
        message names the file and the key).
    """
    path = Path(path)
    data = load_toml(path, BatchError, "batch file")
    return batch_from_dict(data, base_dir=path.parent, source=str(path), default_name=path.stem)


def batch_from_dict(data: Mapping, base_dir=".", source="<batch>", default_name="batch") -> Batch:
    """A :class:`Batch` from a parsed batch file.

    Format::

        [batch]                       # defaults of every case
        name = "payload-friction"     # key of the batch in the store (default: file name)
        rig = "paper"                 # bundled rig or rig file (relative to the batch file)
        fidelity = "multibody"        # or "reduced"
        cycles = 1
        law = "poly5"                 # or a law.json file
        step = 125e-6                 # [s], optional; substeps = 2 optional
        check_stability = true
        timeseries = false            # also store every case's time series
        overrides = { "joints.bearing.coulomb" = 0.2 }   # applied to every case

        [[cases]]                     # explicit cases (any number)
        label = "heavy"
        overrides = { "payload.mass" = 2.0 }
        # law, rig, fidelity, cycles, step, substeps, check_stability, optimize: per case

        [grid]                        # Cartesian product of absolute values
        "payload.mass" = [0.0, 1.0, 2.0]
        law = ["poly5", "opt/law.json"]   # laws may be a grid axis too

        [factorial]                   # two-level full factorial, 2**k runs
        center = true                 # plus the centre point
        "joints.guide.coulomb" = 0.1   # relative level: +-10 %
        "drive.capacitance" = [0.47e-3, 1.0e-3]   # or the two levels

        [optimize]                    # makes every case an optimisation request
        cost = ["energy", "peak_power"]   # a list value: one request per value
        breakpoints = 10

    The cases are the ``[[cases]]``, then the grid, then the factorial runs
    (their union; with none of them, one case: the ``[batch]`` defaults). A
    case's overrides go on top of ``[batch] overrides``; factorial base values
    are those of the ``[batch]`` rig with its overrides. With ``[optimize]``
    every case is an optimisation request on its rig, except ``[[cases]]``
    that give their own ``law``; ``fidelity`` and ``cycles`` of ``[batch]``
    apply to simulations only. Parameter keys are quoted (``"payload.mass"``)
    or written as nested tables.
    """
    base_dir = Path(base_dir)
    if not data:
        raise BatchError(f"{source}: empty batch file; give [batch] (its defaults make one case), [[cases]], "
                         "[grid] or [factorial] (see README, 'Batch runs')")
    _check_keys(data, _TOP_KEYS, f"{source}", "section")
    top = data.get("batch", {})
    if not isinstance(top, Mapping):
        raise BatchError(f"{source}: [batch] must be a table")
    _check_keys(top, _BATCH_KEYS, f"{source} [batch]")
    name = top.get("name", default_name)
    if not isinstance(name, str) or not name.strip():
        raise BatchError(f"{source} [batch]: key 'name' = {name!r}: must be a non-empty string")
    defaults = _case_fields(top, f"{source} [batch]", base_dir)
    base_overrides = _flat_overrides(top.get("overrides", {}), f"{source} [batch] overrides")
    timeseries = top.get("timeseries", False)
    if not isinstance(timeseries, bool):
        raise BatchError(f"{source} [batch]: key 'timeseries' = {timeseries!r}: must be true or false")

    requests = None
    if "optimize" in data:
        requests = _expand_requests(data["optimize"], f"{source} [optimize]")

    cases: list[Case] = []

    def make(overrides, label, fields_, own_law=False, own_request=None):
        merged = {**base_overrides, **overrides}
        kw = {**defaults, **fields_}
        reqs = [own_request] if own_request is not None else ([None] if own_law or requests is None else requests)
        for req in reqs:
            lab = label
            if req is not None and requests is not None and len(requests) > 1 and own_request is None:
                lab = f"{label}; " + ", ".join(f"{k}={req[k]}" for k in _varying(requests))
            cases.append(Case(overrides=merged, optimize=req, label=lab, **kw))

    raw_cases = data.get("cases", [])
    if not isinstance(raw_cases, list):
        raise BatchError(f"{source}: 'cases' must be an array of tables [[cases]]")
    for i, rc in enumerate(raw_cases):
        where = f"{source} [[cases]] #{i + 1}"
        if not isinstance(rc, Mapping):
            raise BatchError(f"{where}: must be a table")
        _check_keys(rc, _CASE_KEYS, where)
        ov = _flat_overrides(rc.get("overrides", {}), f"{where} overrides")
        fields_ = _case_fields(rc, where, base_dir)
        own_req = None
        if "optimize" in rc:
            reqs = _expand_requests(rc["optimize"], f"{where} optimize")
            if len(reqs) != 1:
                raise BatchError(f"{where}: optimize: list values are allowed in [optimize] only")
            own_req = reqs[0]
            if "law" in rc:
                raise BatchError(f"{where}: give 'law' or 'optimize', not both")
        label = rc.get("label")
        if label is not None and not isinstance(label, str):
            raise BatchError(f"{where}: key 'label' = {label!r}: must be a string")
        make(ov, label or _label(ov) or f"case {i + 1}", fields_, own_law="law" in rc, own_request=own_req)

    if "grid" in data:
        g = data["grid"]
        if not isinstance(g, Mapping):
            raise BatchError(f"{source}: [grid] must be a table")
        g = dict(g)
        laws = g.pop("law", None)
        axes = _flat_overrides(g, f"{source} [grid]", values_are_lists=True)
        if laws is not None:
            if not isinstance(laws, list) or not laws or not all(isinstance(x, str) for x in laws):
                raise BatchError(f"{source} [grid]: key 'law' = {laws!r}: must be a list of 'poly5' or law files")
            axes["law"] = [_law_ref(x, base_dir, f"{source} [grid] law") for x in laws]
        if not axes:
            raise BatchError(f"{source} [grid]: no parameters given")
        for combo in grid(axes):
            law = combo.pop("law", None)
            fields_ = {"law": law} if law is not None else {}
            label = _label(combo)
            if law is not None:
                label = (label + ", " if label else "") + f"law={Path(str(law)).name}"
            make(combo, label, fields_, own_law=law is not None)

    if "factorial" in data:
        fct = data["factorial"]
        if not isinstance(fct, Mapping):
            raise BatchError(f"{source}: [factorial] must be a table")
        fct = dict(fct)
        center = fct.pop("center", False)
        if not isinstance(center, bool):
            raise BatchError(f"{source} [factorial]: key 'center' = {center!r}: must be true or false")
        levels = _flat_overrides(fct, f"{source} [factorial]")
        from .rig import load_rig

        try:
            base_rig = load_rig(defaults["rig"])
            base_rig = base_rig.with_overrides(base_overrides) if base_overrides else base_rig
        except RigError as exc:
            raise BatchError(f"{source} [factorial]: base rig: {exc}") from None
        try:
            runs = factorial(levels, base_rig, center=center)
        except BatchError as exc:
            raise BatchError(f"{source} [factorial]: {exc}") from None
        keys = list(levels)
        for j, run in enumerate(runs):
            if j < 2 ** len(keys):
                signs = factorial_design(len(keys))[j]
                label = " ".join(f"{k}{'+' if s > 0 else '-'}" for k, s in zip(keys, signs))
            else:
                label = "center"
            make(run, label, {})

    if not cases:
        make({}, "base", {})
    return Batch(name=name, cases=cases, timeseries=timeseries, spec=dict(data), source=source)


def _check_keys(d, allowed, where, what="key"):
    unknown = sorted(set(d) - set(allowed))
    if unknown:
        raise BatchError(f"{where}: unknown {what} {unknown[0]!r}; allowed: {', '.join(allowed)}")


def _flat_overrides(d, where, values_are_lists=False):
    """Nested tables -> dotted keys; the leaves are values (lists when ``values_are_lists``)."""
    if not isinstance(d, Mapping):
        raise BatchError(f"{where}: must be a table of \"section.key\" = value")
    out = {}

    def walk(prefix, node):
        for k, v in node.items():
            key = f"{prefix}{k}"
            if isinstance(v, Mapping):
                walk(key + ".", v)
            else:
                if "." not in key:
                    raise BatchError(f"{where}: key {key!r}: not a parameter; use \"section.key\" (e.g. "
                                     "\"payload.mass\", \"joints.bearing.coulomb\")")
                if values_are_lists and not isinstance(v, list):
                    raise BatchError(f"{where}: key {key!r} = {v!r}: must be a list of values")
                out[key] = v

    walk("", d)
    return out


def _case_fields(d, where, base_dir) -> dict:
    out = {}
    if "machine" in d:
        m = d["machine"]
        if not isinstance(m, str):
            raise BatchError(f"{where}: key 'machine' = {m!r}: must be a bundled machine name or a machine file")
        out["machine"] = _rig_ref(m, base_dir)
    if "rig" in d:
        rig = d["rig"]
        if not isinstance(rig, str):
            raise BatchError(f"{where}: key 'rig' = {rig!r}: must be a bundled rig name or a rig file")
        out["rig"] = _rig_ref(rig, base_dir)
    if "law" in d:
        if not isinstance(d["law"], str):
            raise BatchError(f"{where}: key 'law' = {d['law']!r}: must be 'poly5' or a law.json file")
        out["law"] = _law_ref(d["law"], base_dir, f"{where} law")
    if "fidelity" in d:
        if d["fidelity"] not in FIDELITIES:
            raise BatchError(f"{where}: key 'fidelity' = {d['fidelity']!r}: allowed: {', '.join(FIDELITIES)}")
        out["fidelity"] = d["fidelity"]
    for key in ("cycles", "substeps"):
        if key in d:
            v = d[key]
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise BatchError(f"{where}: key {key!r} = {v!r}: must be an integer >= 1")
            out[key] = v
    if "step" in d:
        v = d["step"]
        if not (_is_number(v) and math.isfinite(v) and v > 0):
            raise BatchError(f"{where}: key 'step' = {v!r}: must be a number > 0 [s]")
        out["step"] = float(v)
    if "check_stability" in d:
        if not isinstance(d["check_stability"], bool):
            raise BatchError(f"{where}: key 'check_stability' = {d['check_stability']!r}: must be true or false")
        out["check_stability"] = d["check_stability"]
    return out


def _rig_ref(value: str, base_dir: Path) -> str:
    from .rig import bundled_rigs

    candidate = base_dir / value
    if value in bundled_rigs() and not candidate.is_file():
        return value
    if candidate.exists() or value.endswith(".toml") or "/" in value:
        return str(candidate)
    return value


def _law_ref(value: str, base_dir: Path, where: str) -> str:
    if value == "poly5":
        return value
    p = Path(value)
    return str(p if p.is_absolute() else base_dir / p)


def _expand_requests(d, where) -> list[dict]:
    if not isinstance(d, Mapping):
        raise BatchError(f"{where}: must be a table of optimize() arguments")
    allowed = tuple(OPTIMIZE_DEFAULTS) + OPTIMIZE_EXTRA
    _check_keys(d, allowed, where)
    keys = list(d)
    axes = [d[k] if (isinstance(d[k], list) and k != "limits") else [d[k]] for k in keys]
    for k, ax in zip(keys, axes):
        if not ax:
            raise BatchError(f"{where}: key {k!r}: empty list")
    return [normalize_request(dict(zip(keys, combo)), where) for combo in itertools.product(*axes)]


def _varying(requests):
    return [k for k in requests[0] if len({json.dumps(r[k], sort_keys=True) for r in requests}) > 1]


def normalize_request(request: Mapping | None, where="optimize") -> dict:
    """An optimisation request with every default filled in and the values checked."""
    allowed = tuple(OPTIMIZE_DEFAULTS) + OPTIMIZE_EXTRA
    request = dict(request or {})
    _check_keys(request, allowed, where)
    out = dict(OPTIMIZE_DEFAULTS)
    out.update(request)
    if not isinstance(out["cost"], str):
        raise BatchError(f"{where}: key 'cost' = {out['cost']!r}: must be a cost name (energy, peak_power, ...)")
    if out["fidelity"] not in FIDELITIES:
        raise BatchError(f"{where}: key 'fidelity' = {out['fidelity']!r}: allowed: {', '.join(FIDELITIES)}")
    for key in ("breakpoints", "starts", "seed", "cycle", "max_iterations", "polish_iterations", "report_cycles"):
        if key in out and not (isinstance(out[key], int) and not isinstance(out[key], bool)):
            raise BatchError(f"{where}: key {key!r} = {out[key]!r}: must be an integer")
    if not isinstance(out["verify"], bool):
        raise BatchError(f"{where}: key 'verify' = {out['verify']!r}: must be true or false")
    if out["limits"] is not None and not isinstance(out["limits"], Mapping):
        raise BatchError(f"{where}: key 'limits' = {out['limits']!r}: must be a table of limits")
    if out["limits"] is not None:
        out["limits"] = dict(out["limits"])
    if "ftol" in out and not (_is_number(out["ftol"]) and math.isfinite(out["ftol"]) and out["ftol"] > 0):
        raise BatchError(f"{where}: key 'ftol' = {out['ftol']!r}: must be a number > 0")
    from .optimize import check_settings  # the optimiser's own checks, now rather than in the worker

    try:
        check_settings(out["cost"], out["spline"], out["breakpoints"], out["fidelity"], out["starts"],
                       out.get("cycle", 0), out.get("polish_iterations", 3), out.get("max_iterations", 100),
                       out["gradients"])
    except PrototypeError as exc:
        raise BatchError(f"{where}: {exc}") from None
    return out


def _fmt_value(v) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _label(overrides: Mapping) -> str:
    return ", ".join(f"{k}={_fmt_value(v)}" for k, v in overrides.items())


# =========================================================================== resolution and keys


def _canonical_default(obj):
    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"case input of type {type(obj).__name__} cannot be hashed")


def canonical_json(obj) -> str:
    """Canonical JSON: sorted keys, no spaces, shortest round-trip floats, no NaN."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False,
                      default=_canonical_default)


def case_id(inputs: Mapping) -> str:
    """sha256 (hex) of the canonical JSON of a case's inputs (:func:`case_inputs`)."""
    return hashlib.sha256(canonical_json(inputs).encode("ascii")).hexdigest()


@dataclass
class ResolvedCase:
    """A case ready to run: its key, its inputs (what is hashed and stored) and the worker's payload."""

    case_id: str
    kind: str
    inputs: dict
    label: str
    rig_source: str
    law_source: str | None
    rig: Any = field(repr=False)
    law: dict | None = field(repr=False)

    def payload(self, timeseries: bool) -> dict:
        return {
            "case_id": self.case_id, "kind": self.kind, "rig": self.rig, "law": self.law,
            "optimize": self.inputs["optimize"], "fidelity": self.inputs["fidelity"],
            "cycles": self.inputs["cycles"], "step": self.inputs["step"], "substeps": self.inputs["substeps"],
            "check_stability": self.inputs["check_stability"], "timeseries": bool(timeseries),
            "project_version": self.inputs["project_version"],
        }

    def store_row(self) -> dict:
        return {"case_id": self.case_id, "kind": self.kind, "inputs": self.inputs, "label": self.label,
                "rig": self.rig_source, "law": self.law_source}


class _Resolver:
    """Loads rigs and laws once per batch and turns cases into :class:`ResolvedCase`."""

    def __init__(self):
        self._rigs: dict = {}
        self._laws: dict = {}

    def rig(self, ref):
        from .rig import Rig, load_rig

        if isinstance(ref, Rig):
            return ref
        key = os.fspath(ref)
        if key not in self._rigs:
            self._rigs[key] = load_rig(ref)
        return self._rigs[key]

    def law(self, ref, rig):
        from .motion.cam import Cam

        if isinstance(ref, Cam):
            return ref.to_dict(), "cam"
        if isinstance(ref, Mapping):
            return Cam.from_dict(ref).to_dict(), "cam"
        if ref == "poly5":
            from .simulation import cam_from_rig

            return cam_from_rig(rig).to_dict(), "poly5"
        key = os.fspath(ref)
        if key not in self._laws:
            self._laws[key] = Cam.load(ref).to_dict()
        return self._laws[key], key

    def resolve(self, case: Case, index: int) -> ResolvedCase:
        from . import __version__, source_digest

        where = f"case {index + 1}" + (f" ({case.label})" if case.label else "")
        if case.machine is not None:
            return self._resolve_machine(case, where)
        try:
            base = self.rig(case.rig)
            overrides = dict(case.overrides)
            rig = base.with_overrides(overrides) if overrides else base
            flat = rig.to_flat_dict()
            for k in overrides:
                if k not in flat:
                    raise BatchError(f"override {k!r}: not a parameter")
            overrides = {k: flat[k] for k in sorted(overrides)}  # validated, canonical types
            if case.fidelity not in FIDELITIES:
                raise BatchError(f"fidelity {case.fidelity!r}: allowed: {', '.join(FIDELITIES)}")
            if not (isinstance(case.cycles, int) and not isinstance(case.cycles, bool) and case.cycles >= 1):
                raise BatchError(f"cycles {case.cycles!r}: must be an integer >= 1")
            if not (isinstance(case.substeps, int) and not isinstance(case.substeps, bool) and case.substeps >= 1):
                raise BatchError(f"substeps {case.substeps!r}: must be an integer >= 1")
            if not (_is_number(case.step) and math.isfinite(case.step) and case.step > 0):
                raise BatchError(f"step {case.step!r}: must be a number > 0 [s]")
            if case.optimize is not None:
                request = normalize_request(case.optimize)
                if request["limits"]:
                    from .costs import resolve_limits
                    from .simulation import cam_from_rig

                    # limit names and values, as optimize() checks them before simulating
                    resolve_limits(rig, request["limits"], reference_cam=cam_from_rig(rig), reference_torque_peak=1.0)
                kind, law, law_source = "optimization", None, None
                fidelity, cycles = request["fidelity"], int(request.get("report_cycles", 1))
            else:
                request = None
                kind = "simulation"
                law, law_source = self.law(case.law, rig)
                fidelity, cycles = case.fidelity, case.cycles
        except PrototypeError as exc:
            raise BatchError(f"{where}: {exc}") from None
        inputs = {
            "kind": kind,
            "rig": flat,
            "overrides": overrides,
            "law": law,
            "optimize": request,
            "fidelity": fidelity,
            "cycles": cycles,
            "step": float(case.step),
            "substeps": int(case.substeps),
            "check_stability": bool(case.check_stability),
            "project_version": __version__,
            "model_source": source_digest("model"),
        }
        rig_source = case.rig.name if hasattr(case.rig, "to_flat_dict") else os.fspath(case.rig)
        label = case.label or _label(overrides) or "base"
        if request is not None and not case.label:
            label = f"optimize {request['cost']}" + (f"; {label}" if overrides else "")
        return ResolvedCase(case_id(inputs), kind, inputs, label, rig_source, law_source, rig, law)


    def _resolve_machine(self, case: Case, where: str) -> ResolvedCase:
        from . import __version__, source_digest
        from .machine import load_machine

        try:
            if case.optimize is not None:
                raise BatchError("a machine case simulates (machine optimisation: prototype machine optimize)")
            if case.fidelity not in FIDELITIES:
                raise BatchError(f"fidelity {case.fidelity!r}: allowed: {', '.join(FIDELITIES)}")
            if not (isinstance(case.cycles, int) and not isinstance(case.cycles, bool) and case.cycles >= 1):
                raise BatchError(f"cycles {case.cycles!r}: must be an integer >= 1")
            machine = load_machine(case.machine)
            overrides = dict(case.overrides)
            if overrides:
                machine = machine.with_overrides(overrides)
        except PrototypeError as exc:
            raise BatchError(f"{where}: {exc}") from None
        inputs = {"kind": "machine", "machine": machine.to_flat_dict(), "overrides": {k: overrides[k] for k in
                                                                                    sorted(overrides)},
                  "law": None, "optimize": None, "fidelity": case.fidelity, "cycles": case.cycles,
                  "step": float(case.step), "substeps": int(case.substeps),
                  "check_stability": bool(case.check_stability), "project_version": __version__,
                  "model_source": source_digest("model")}
        label = case.label or _label(overrides) or "base"
        source = machine.name if machine.path is None else os.fspath(machine.path)
        return ResolvedCase(case_id(inputs), "machine", inputs, label, source, None, machine, None)


def case_inputs(case: Case) -> dict:
    """The inputs of a case that its key hashes (and the store keeps)."""
    return _Resolver().resolve(case, 0).inputs


def resolve(batch: Batch) -> tuple[list[ResolvedCase], int]:
    """Resolve every case of a batch; returns the unique cases (first occurrence kept) and the number dropped."""
    r = _Resolver()
    seen, out, dropped = set(), [], 0
    for i, c in enumerate(batch.cases):
        rc = r.resolve(c, i)
        if rc.case_id in seen:
            dropped += 1
            continue
        seen.add(rc.case_id)
        out.append(rc)
    return out, dropped


# =========================================================================== worker side


_LOCAL = threading.local()  # per worker thread: {key: Simulation}, least recently used first


@lru_cache(maxsize=1)
def versions() -> dict:
    """Versions of the project and of the libraries that decide the results."""
    import platform
    from importlib import metadata

    from . import __version__

    out = {"prototype": __version__, "python": platform.python_version()}
    for dist in ("exudyn", "numba", "numpy", "scipy"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    return out


def _simulations() -> collections.OrderedDict:
    sims = getattr(_LOCAL, "sims", None)
    if sims is None:
        sims = _LOCAL.sims = collections.OrderedDict()
    return sims


def _simulation_for(payload):
    """A built Simulation of this worker for the case's rig (cached by the rig's full parameters).

    Returns ``(sim, key, overrides)``; the overrides are always None (a case's rig
    arrives resolved; a different rig is a different cache entry).
    """
    from .simulation import Simulation

    rig = payload["rig"]
    key = (canonical_json(rig.to_flat_dict()), payload["fidelity"], payload["step"], payload["substeps"],
           payload["check_stability"])
    sims = _simulations()
    sim = sims.get(key)
    if sim is None:
        sim = Simulation(rig, fidelity=payload["fidelity"], step=payload["step"], substeps=payload["substeps"],
                         check_stability=payload["check_stability"])
        sims[key] = sim
        while len(sims) > SIMULATION_CACHE_SIZE:
            _, old = sims.popitem(last=False)
            old.close()
        return sim, key, None
    sims.move_to_end(key)
    return sim, key, None


def _drop_simulation(key):
    sim = _simulations().pop(key, None)
    if sim is not None:
        sim.close()


def _run_simulation(payload):
    from .motion.cam import Cam

    cam = Cam.from_dict(payload["law"])
    sim, key, diff = _simulation_for(payload)
    try:
        result = sim.run(cycles=payload["cycles"], cam=cam, overrides=diff)
    except BaseException:
        _drop_simulation(key)  # never reuse a model whose run went wrong
        raise
    from .limitcheck import limits_report

    metrics = result.summary()
    metrics.update(limits_report(result, payload["rig"]))  # the case's rig: its [limits] and [drive]
    return metrics, None, result


def _run_machine(payload):
    from .machine_cli import machine_summary, run_both

    machine = payload["rig"]
    shared, separate = run_both(machine, payload["fidelity"], payload["cycles"], payload["step"], payload["substeps"])
    metrics = machine_summary(machine, shared, separate)
    return metrics, None, None  # the time series of a machine are per axis: not stored


_OPT_INFO = ("cost", "unit", "fun", "success", "message", "feasible", "nit", "nfev", "max_constraint_violation",
             "active_constraints", "verified_on", "final_fidelity", "start", "gradients")


def _run_optimization(payload):
    from .optimize import optimize  # lazy: the optimiser is optional for simulation batches

    request = dict(payload["optimize"])
    res = optimize(payload["rig"], progress=False, step=payload["step"], substeps=payload["substeps"], **request)
    optimal = getattr(res, "optimal", None)
    metrics = dict(optimal) if optimal else {}
    metrics["initial"] = getattr(res, "initial", None)
    metrics["optimize"] = {k: _plain(getattr(res, k, None)) for k in _OPT_INFO if getattr(res, k, None) is not None}
    metrics["limits_ok"] = bool(getattr(res, "feasible", False))  # the request's limits (rig's with defaults)
    cam = getattr(res, "cam", None)
    return metrics, (cam.to_dict() if cam is not None else None), getattr(res, "optimal_result", None)


def _plain(v):
    import numpy as np

    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (str, int, float, bool, type(None), list, dict, tuple)):
        return v
    return str(v)


def run_case(payload: dict) -> dict:
    """Run one case (in a worker); never raises for a failing case.

    Returns
    -------
    dict
        ``case_id``, ``status`` (``done``, ``failed``; ``environment`` when
        this worker runs another project version), ``metrics``,
        ``output_law``, ``error``, ``traceback``, ``wall_time_s``,
        ``versions``, ``host``, ``pid``, ``timeseries`` (``.npz`` bytes or None).
    """
    t0 = time.perf_counter()
    out = {"case_id": payload["case_id"], "versions": versions(), "host": socket.gethostname(), "pid": os.getpid(),
           "metrics": None, "output_law": None, "error": None, "traceback": None, "timeseries": None}
    if payload["project_version"] != out["versions"]["prototype"]:
        out.update(status="environment", wall_time_s=0.0,
                   error=f"worker on {out['host']} runs prototype {out['versions']['prototype']}, the batch was made "
                         f"with {payload['project_version']}: install the same version on every worker")
        return out
    try:
        if payload["kind"] == "optimization":
            metrics, law, result = _run_optimization(payload)
        elif payload["kind"] == "machine":
            metrics, law, result = _run_machine(payload)
        else:
            metrics, law, result = _run_simulation(payload)
        out.update(status="done", metrics=metrics, output_law=law)
        if payload["timeseries"] and result is not None:
            from .store import pack_timeseries

            out["timeseries"] = pack_timeseries(result.series, result.units)
    except Exception as exc:  # a failing case is a result, not a crash of the batch
        out.update(status="failed", error=f"{type(exc).__name__}: {exc}",
                   traceback=None if isinstance(exc, PrototypeError) else traceback.format_exc())
    out["wall_time_s"] = time.perf_counter() - t0
    return out


def warm_up(fidelities=("reduced",)) -> int:
    """Import the models and load the compiled kernels (one short run per fidelity); returns the pid."""
    from .simulation import Simulation

    for fid in fidelities:
        sim = Simulation("paper", fidelity=fid)
        try:
            sim.run()
        finally:
            sim.close()
    return os.getpid()


def _worker_main(conn):
    """Loop of a local worker process: receive a task, send its outcome; exit when the parent goes away."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's business
    parent = os.getppid()

    def watch():  # a parent killed mid-case (kill -9): stop now rather than after the case
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()
    try:
        conn.send(("ready", os.getpid()))
    except (BrokenPipeError, OSError):
        return
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):  # parent gone (even after kill -9)
            break
        if msg is None:
            break
        kind, arg = msg
        try:
            reply = run_case(arg) if kind == "case" else ("warm", warm_up(arg))
        except BaseException as exc:  # noqa: BLE001 - report, then die as the parent expects
            reply = ("error", f"{type(exc).__name__}: {exc}")
        try:
            conn.send(reply)
        except (BrokenPipeError, EOFError, OSError):
            break
    for sim in list(_simulations().values()):
        sim.close()


# =========================================================================== backends (parent side)


def default_workers() -> int:
    """Number of cores this process may use."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # pragma: no cover - not Linux
        return max(os.cpu_count() or 1, 1)


@contextmanager
def _worker_environment():
    """One thread per library in the children started inside; SIGINT ignored by them (inherited)."""
    saved = {k: os.environ.get(k) for k in THREAD_ENV}
    os.environ.update(THREAD_ENV)
    main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        yield
    finally:
        if main:
            signal.signal(signal.SIGINT, old)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _died(exitcode) -> dict:
    if exitcode is not None and exitcode < 0:
        try:
            how = f"killed by signal {signal.Signals(-exitcode).name}"
        except ValueError:
            how = f"killed by signal {-exitcode}"
    else:
        how = f"exit code {exitcode}"
    return {"status": "failed", "error": f"WorkerDied: the worker process died while running this case ({how})",
            "metrics": None, "wall_time_s": None, "versions": None, "host": socket.gethostname(), "pid": None}


class _Worker:
    def __init__(self, ctx):
        parent, child = ctx.Pipe()
        with _worker_environment():
            self.proc = ctx.Process(target=_worker_main, args=(child,), daemon=True, name="prototype-batch-worker")
            self.proc.start()
        child.close()
        self.conn = parent
        self.case = None
        self.ready = False

    def recv(self):
        """The next message that is not the start-up notice."""
        while True:
            msg = self.conn.recv()
            if isinstance(msg, tuple) and msg and msg[0] == "ready":
                self.ready = True
                continue
            return msg


class _LocalPool:
    """Worker processes, one case each at a time, each with its own pipe (so a crash names its case)."""

    def __init__(self, workers: int, start_method: str = "spawn"):
        import multiprocessing as mp

        self.ctx = mp.get_context(start_method)
        self.start_method = start_method
        self.workers = [_Worker(self.ctx) for _ in range(workers)]
        self.description = f"{workers} local worker process{'es' if workers != 1 else ''} ({start_method})"
        self.n = workers

    def capacity(self):
        return sum(1 for w in self.workers if w.case is None)

    def submit(self, case_id, payload):
        w = next(w for w in self.workers if w.case is None)
        w.case = case_id
        try:
            w.conn.send(("case", payload))
        except (BrokenPipeError, OSError):
            pass  # the worker died; collected by results()

    def results(self, timeout):
        import multiprocessing.connection as mpc

        busy = [w for w in self.workers if w.case is not None]
        if not busy:
            return []
        ready = set(mpc.wait([w.conn for w in busy] + [w.proc.sentinel for w in busy], timeout))
        out = []
        for w in busy:
            if w.conn not in ready and w.proc.sentinel not in ready:
                continue
            msg = None
            try:
                while msg is None and w.conn.poll():
                    msg = w.conn.recv()
                    if isinstance(msg, tuple) and msg and msg[0] == "ready":
                        w.ready, msg = True, None
            except (EOFError, OSError):
                msg = None
            if msg is None and w.proc.is_alive():
                continue
            if isinstance(msg, dict):
                out.append((w.case, msg))
                w.case = None
                continue
            if isinstance(msg, tuple) and msg[0] == "error":
                raise BatchError(f"worker process failed outside a case: {msg[1]}")
            w.proc.join(5)
            if not w.ready:
                raise BatchError(f"a worker process could not start (exit code {w.proc.exitcode}; its error output "
                                 "is above); is the main module guarded by if __name__ == '__main__'?")
            # the worker died while running w.case
            out.append((w.case, _died(w.proc.exitcode)))
            self._replace(w)
        return out

    def shrink(self, n):
        """Stop idle workers beyond ``n`` (started early, before the cases to run were known)."""
        while len(self.workers) > max(n, 1):
            w = next((w for w in reversed(self.workers) if w.case is None), None)
            if w is None:
                break
            self.workers.remove(w)
            try:
                w.conn.send(None)
            except (BrokenPipeError, OSError):
                pass
            w.proc.join(0.1)
            if w.proc.is_alive():
                w.proc.terminate()
                w.proc.join(5)
            w.conn.close()
        self.n = len(self.workers)
        self.description = f"{self.n} local worker process{'es' if self.n != 1 else ''} ({self.start_method})"

    def _replace(self, w):
        w.conn.close()
        i = self.workers.index(w)
        self.workers[i] = _Worker(self.ctx)

    def warm_up(self, fidelities):
        for w in self.workers:
            w.conn.send(("warm", tuple(fidelities)))
        for w in self.workers:
            try:
                reply = w.recv()
            except (EOFError, OSError):
                raise BatchError(f"a worker process died during warm-up (exit code {w.proc.exitcode})") from None
            if reply[0] != "warm":
                raise BatchError(f"worker warm-up failed: {reply[1]}")

    def close(self):
        for w in self.workers:
            try:
                w.conn.send(None)
            except (BrokenPipeError, OSError):
                pass
        deadline = time.monotonic() + 10.0
        for w in self.workers:
            w.proc.join(max(deadline - time.monotonic(), 0.1))
            if w.proc.is_alive():
                w.proc.terminate()
                w.proc.join(5)
            w.conn.close()

    def abort(self):
        for w in self.workers:
            if w.proc.is_alive():
                w.proc.terminate()
        for w in self.workers:
            w.proc.join(5)
            w.conn.close()


class _InProcess:
    """Cases run one by one in the calling process (``workers=0``)."""

    description = "the calling process"
    n = 1

    def __init__(self):
        self.queue = collections.deque()

    def capacity(self):
        return 0 if self.queue else 1

    def submit(self, case_id, payload):
        self.queue.append((case_id, payload))

    def results(self, timeout):
        out = []
        while self.queue:
            cid, payload = self.queue.popleft()
            out.append((cid, run_case(payload)))
        return out

    def warm_up(self, fidelities):
        warm_up(tuple(fidelities))

    def close(self):
        sims = _simulations()
        while sims:  # do not keep Exudyn models alive in the caller's process
            sims.popitem()[1].close()

    abort = close


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise BatchError("Dask is not installed: pip install 'dask[distributed]' (or the project's [dask] extra)") \
            from None
    return distributed


def run_cases(payloads: list) -> list:
    """Several cases in one Dask task (short cases: less scheduling per case); see :func:`run_case`."""
    return [run_case(p) for p in payloads]


#: wall time [s] a Dask task should last at least: short cases are grouped up to this (and to MAX_CHUNK)
DASK_TASK_TARGET_S = 0.5
MAX_CHUNK = 16


class _Dask:
    """Cases as Dask tasks: on the cluster at ``scheduler``, or on a local cluster of ``workers`` processes.

    Dask spends a few milliseconds of scheduler and client time per task. Cases
    shorter than :data:`DASK_TASK_TARGET_S` are therefore grouped, once the
    first results show how long they take, into tasks of up to
    :data:`MAX_CHUNK` cases (never more than half of what is left per
    worker thread, so that the load stays balanced). A group whose worker died
    is split and its cases run again one per task, so that a death is pinned
    to its case.
    """

    def __init__(self, scheduler=None, workers=None):
        distributed = _import_distributed()
        self.cluster = None
        if scheduler:
            try:
                self.client = distributed.Client(scheduler, timeout="20s")
            except Exception as exc:  # noqa: BLE001 - OSError, TimeoutError, ValueError for a bad address
                raise BatchError(f"cannot connect to the Dask scheduler at {scheduler!r}: {exc}") from None
            self.description = f"Dask cluster at {scheduler}"
        else:
            n = workers or default_workers()
            self.cluster = distributed.LocalCluster(
                n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                # no dashboard; the scheduler's HTTP endpoints on a free port (its default, 8787, may be taken)
                scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
                env=dict(THREAD_ENV), silence_logs=40,
            )
            self.client = distributed.Client(self.cluster)
            self.description = f"local Dask cluster ({n} worker processes)"
        self.tasks: dict = {}  # future -> [(case_id, payload), ...]
        self.buffer: list = []  # cases waiting to be grouped into a task
        self.singles = collections.deque()  # cases of a group whose worker died: one per task
        self.completed = distributed.as_completed(raise_errors=False)
        self.walls: list = []
        self.remaining = 0
        self._threads = (0.0, 0)
        self.n = self.threads()

    def threads(self):
        t, n = self._threads
        if time.monotonic() - t > 2.0:
            n = sum(self.client.nthreads().values())
            self._threads = (time.monotonic(), n)
        return n

    def chunk(self):
        threads = max(self.threads(), 1)
        if len(self.walls) < threads:
            return 1
        per_case = max(statistics.median(self.walls[-4 * threads:]), 1e-3)
        balance = max(self.remaining // (2 * threads), 1)
        return int(max(1, min(MAX_CHUNK, balance, round(DASK_TASK_TARGET_S / per_case))))

    def inflight(self):
        return sum(len(v) for v in self.tasks.values()) + len(self.buffer)

    def capacity(self):
        return max(2 * self.threads(), 2) * self.chunk() - self.inflight()

    def submit(self, case_id, payload):
        self.buffer.append((case_id, payload))
        if len(self.buffer) >= self.chunk():
            self._flush()

    def _flush(self):
        while self.singles:
            self._send([self.singles.popleft()])
        if self.buffer:
            self._send(self.buffer)
            self.buffer = []

    def _send(self, group):
        key = f"prototype-cases-{group[0][0][:16]}-{len(group)}-{os.urandom(4).hex()}"
        fut = self.client.submit(run_cases, [p for _, p in group], key=key, pure=False)
        self.tasks[fut] = list(group)
        self.completed.add(fut)

    def results(self, timeout):
        self._flush()
        if not self.tasks:
            return []
        done = self.completed.next_batch(block=True)  # waits in steps of 0.1 s (Ctrl-C works)
        out = []
        finished = [f for f in done if f.status == "finished"]
        values = self.client.gather(finished) if finished else []  # one round trip for the lot
        for fut, outcomes in zip(finished, values):
            group = self.tasks.pop(fut)
            for (cid, _), outcome in zip(group, outcomes):
                out.append((cid, outcome))
                if outcome.get("wall_time_s") is not None:
                    self.walls.append(outcome["wall_time_s"])
        for fut in done:
            if fut.status == "finished":
                continue
            group = self.tasks.pop(fut)
            cid = group[0][0]
            if fut.status == "error":
                exc = fut.exception()
                if type(exc).__name__ != "KilledWorker":
                    raise BatchError(f"Dask could not run case {cid[:12]}: {type(exc).__name__}: {exc} (is the "
                                     "same prototype installed on every worker?)")
                if len(group) > 1:
                    self.singles.extend(group)  # find which case kills its worker
                else:
                    out.append((cid, _died(None) | {"error": f"WorkerDied: Dask workers died running this case "
                                                              f"({exc})"}))
            else:
                raise BatchError(f"Dask cancelled case {cid[:12]} (cluster restarted or connection lost); run the "
                                 "batch again to resume")
        return out

    def warm_up(self, fidelities):
        self.client.run(warm_up, tuple(fidelities))

    def close(self):
        try:
            if self.tasks:
                self.client.cancel(list(self.tasks))
            self.client.close()
        finally:
            if self.cluster is not None:
                self.cluster.close()

    abort = close


# =========================================================================== progress


class _Progress:
    """Progress of a batch through :mod:`prototype.progress`: a bar on a terminal or in a notebook, one line
    per finished case otherwise (``[ n/total] status wall-time label -- error``)."""

    def __init__(self, total, name, enabled):
        self.enabled = enabled
        self.total = total
        self.name = name
        self.done = self.failed = 0
        self.width = len(str(total))

    def update(self, label, outcome):
        if outcome["status"] == "done":
            self.done += 1
        else:
            self.failed += 1
        if not self.enabled:
            return
        n = self.done + self.failed
        wall = outcome.get("wall_time_s")
        line = f"[{n:>{self.width}}/{self.total}] {outcome['status']:6s} " + \
               (f"{wall:7.2f} s  " if wall is not None else "          ") + label
        if outcome["status"] != "done" and outcome.get("error"):
            line += f"  -- {outcome['error'].splitlines()[0][:200]}"
        log.info(line, extra=step(self.name, n, self.total, status=f"failed {self.failed}"))

    def close(self):
        pass


# =========================================================================== running


@dataclass
class BatchReport:
    """What a batch run did.

    ``total`` unique cases of the batch; ``skipped`` already finished in the
    store; ``ran`` run now, of which ``done`` and ``failed``; ``failed_total``
    failed cases of the batch in the store (now or before); ``duplicates``
    cases dropped because another case of the batch has the same inputs.
    """

    name: str
    store: str
    backend: str
    total: int
    skipped: int
    ran: int
    done: int
    failed: int
    failed_total: int
    duplicates: int
    wall_time_s: float
    case_ids: list = field(default_factory=list, repr=False)
    failures: list = field(default_factory=list, repr=False)
    #: cases run now that finished but breach a limit of their rig (``limits_ok`` false)
    limit_breaches: int = 0
    #: done cases of the batch in the store (now or before) that breach a limit of their rig
    limit_breaches_total: int = 0
    #: done optimisation cases of the batch whose optimum did not converge or is infeasible
    #: (:func:`prototype.store.optimum_status`)
    unconverged_total: int = 0

    @property
    def ok(self) -> bool:
        """Every case of the batch ran to the end (none failed)."""
        return self.failed_total == 0

    @property
    def acceptable(self) -> bool:
        """Every case ran, met its rig's limits and, for optimisations, converged (exit status 0 of the CLI)."""
        return self.ok and not self.limit_breaches_total and not self.unconverged_total

    def describe(self) -> str:
        parts = [f"batch '{self.name}': {self.total} case{'s' if self.total != 1 else ''}"]
        if self.duplicates:
            parts.append(f"({self.duplicates} duplicate{'s' if self.duplicates != 1 else ''} dropped)")
        parts.append(f"- {self.skipped} already in the store, {self.ran} run now ({self.done} done, "
                     f"{self.failed} failed) on {self.backend} in {self.wall_time_s:.1f} s")
        if self.failed_total:
            parts.append(f"- {self.failed_total} failed case{'s' if self.failed_total != 1 else ''} in the store")
        if self.unconverged_total:
            parts.append(f"- {self.unconverged_total} optimum/optima not converged or infeasible (column 'optimum')")
        return " ".join(parts)


class BatchRunner:
    """Workers kept for several batches (warm models, one start-up).

    Parameters
    ----------
    workers : int, optional
        Local worker processes (default: as many as cores); ``0``: run in
        this process; with ``dask_local``, the local Dask cluster's workers.
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``): run there.
    dask_local : bool
        Start a local Dask cluster (``workers`` processes, one thread each).
    start_method : {'spawn', 'forkserver'}
        Start method of the local worker processes.

    Use as a context manager; :func:`run_batch` makes one per call.
    """

    def __init__(self, workers=None, scheduler=None, dask_local=False, start_method="spawn"):
        if scheduler and dask_local:
            raise BatchError("give a scheduler address or ask for a local Dask cluster, not both")
        if workers is not None and (not isinstance(workers, int) or isinstance(workers, bool) or workers < 0):
            raise BatchError(f"workers {workers!r}: must be an integer >= 0")
        if (scheduler or dask_local) and workers == 0:
            raise BatchError("workers = 0 (in-process) does not combine with Dask")
        if start_method not in ("spawn", "forkserver"):
            raise BatchError(f"start method {start_method!r}: use 'spawn' or 'forkserver' (fork is unsafe with "
                             "Exudyn and numba)")
        self.workers = workers
        self.scheduler = scheduler
        self.dask_local = dask_local
        self.start_method = start_method
        self.backend = None

    def start(self, max_workers=None):
        """Start the workers (at most ``max_workers`` local ones)."""
        if self.backend is not None:
            return self
        if self.scheduler:
            self.backend = _Dask(scheduler=self.scheduler)
        elif self.dask_local:
            n = self.workers or default_workers()
            self.backend = _Dask(workers=min(n, max_workers) if max_workers else n)
        elif self.workers == 0:
            self.backend = _InProcess()
        else:
            n = self.workers or default_workers()
            self.backend = _LocalPool(min(n, max_workers) if max_workers else n, self.start_method)
        return self

    def warm_up(self, fidelities=("reduced",)):
        """Load models and compiled kernels in every worker (before timing, for instance)."""
        self.start()
        self.backend.warm_up(fidelities)

    def __enter__(self):
        return self.start()

    def __exit__(self, kind, exc, tb):
        self.close(abort=kind is not None)

    def close(self, abort=False):
        if self.backend is not None:
            (self.backend.abort if abort else self.backend.close)()
            self.backend = None

    def run(self, batch: Batch, store, *, progress=True, retry_failed=False, timeseries=None) -> BatchReport:
        """Run the unfinished cases of ``batch`` and record them in ``store`` (path or CaseStore)."""
        return _execute(batch, store, self, progress=progress, retry_failed=retry_failed, timeseries=timeseries)


def run_batch(batch, store, *, workers=None, scheduler=None, dask_local=False, progress=True, retry_failed=False,
              timeseries=None, start_method="spawn") -> BatchReport:
    """Run a batch: every case not yet finished in the store, recorded as it finishes.

    Parameters
    ----------
    batch : Batch, str or Path
        A batch or a batch file.
    store : str, Path or CaseStore
        The case store (created if the path does not exist).
    workers : int, optional
        Local worker processes (default: one per core, at most one per case
        to run); ``0`` runs in this process; with ``dask_local`` the number
        of local Dask workers.
    scheduler : str, optional
        Dask scheduler address: run on that cluster.
    dask_local : bool
        Run on a local Dask cluster.
    progress : bool
        Progress on stderr (a bar on a terminal, a line per case otherwise).
    retry_failed : bool
        Run the cases recorded as failed again.
    timeseries : bool, optional
        Save the time series (default: the batch's ``timeseries``). A done
        case without saved series is run again when they are asked for.

    Returns
    -------
    BatchReport

    Raises
    ------
    BatchError, StoreError
        Invalid batch, store not usable, Dask missing or unreachable.
    KeyboardInterrupt
        After stopping the workers; finished cases are in the store.
    """
    runner = BatchRunner(workers=workers, scheduler=scheduler, dask_local=dask_local, start_method=start_method)
    try:
        return _execute(batch, store, runner, progress=progress, retry_failed=retry_failed, timeseries=timeseries,
                        own_runner=True)
    finally:
        runner.close()


def _execute(batch, store, runner: BatchRunner, *, progress, retry_failed, timeseries, own_runner=False):
    from .store import CaseStore, optimum_status

    t0 = time.perf_counter()
    if not isinstance(batch, Batch):
        batch = load_batch(batch)
    want_series = batch.timeseries if timeseries is None else bool(timeseries)
    early = own_runner and not (runner.scheduler or runner.dask_local or runner.workers == 0) and batch.cases
    if early:  # local workers import the models while this process resolves the cases and opens the store
        runner.start(max_workers=len(batch.cases))
    try:
        resolved, duplicates = resolve(batch)
        own_store = not isinstance(store, CaseStore)
        st = CaseStore(store) if own_store else store
    except BaseException:
        runner.close(abort=True)
        raise
    try:
        st.lock()
        spec = batch.spec if batch.spec is not None else {"cases": len(batch.cases)}
        st.register(batch.name, spec, [rc.store_row() for rc in resolved])
        status = st.statuses([rc.case_id for rc in resolved])
        todo = []
        for rc in resolved:
            s, has_series = status.get(rc.case_id, ("pending", False))
            if s == "pending" or (s == "failed" and retry_failed) or (s == "done" and want_series and not has_series):
                todo.append(rc)
        skipped = len(resolved) - len(todo)
        if not todo and early:
            runner.close(abort=True)  # nothing to run: the early workers go
        done = failed = breaches = 0
        failures = []
        backend_name = "nothing to run"
        if todo:
            if own_runner:
                runner.start(max_workers=len(todo))
            else:
                runner.start()
            backend = runner.backend
            if isinstance(backend, _LocalPool) and own_runner:
                backend.shrink(len(todo))
            backend_name = backend.description
            bar = _Progress(len(todo), batch.name, progress)
            labels = {rc.case_id: rc.label for rc in todo}
            queue = collections.deque(todo)
            inflight = 0
            try:
                while queue or inflight:
                    backend.remaining = len(queue) + inflight  # for the Dask backend's grouping of short cases
                    while queue and backend.capacity() > 0:
                        rc = queue.popleft()
                        backend.submit(rc.case_id, rc.payload(want_series))
                        inflight += 1
                    got = backend.results(timeout=0.25)
                    inflight -= len(got)
                    while queue and backend.capacity() > 0:  # keep the workers busy while the store writes
                        rc = queue.popleft()
                        backend.submit(rc.case_id, rc.payload(want_series))
                        inflight += 1
                    for cid, outcome in got:
                        if outcome["status"] == "environment":
                            raise BatchError(outcome["error"])
                        st.record(cid, outcome)
                        if outcome["status"] == "done":
                            done += 1
                            if (outcome.get("metrics") or {}).get("limits_ok") is False:
                                breaches += 1
                        else:
                            failed += 1
                            failures.append((cid, labels[cid], outcome.get("error")))
                        bar.update(labels[cid], outcome)
            except BaseException:
                bar.close()
                runner.close(abort=True)
                raise
            bar.close()
        final = st.statuses([rc.case_id for rc in resolved])
        failed_total = sum(1 for s, _ in final.values() if s == "failed")
        breaches_total = unconverged_total = 0
        for c in st.cases(batch.name, status="done"):
            if (c["metrics"] or {}).get("limits_ok") is False:
                breaches_total += 1
            if optimum_status(c) not in (None, "converged"):
                unconverged_total += 1
        return BatchReport(
            name=batch.name, store=str(st.path), backend=backend_name, total=len(resolved), skipped=skipped,
            ran=done + failed, done=done, failed=failed, failed_total=failed_total, duplicates=duplicates,
            wall_time_s=time.perf_counter() - t0, case_ids=[rc.case_id for rc in resolved], failures=failures,
            limit_breaches=breaches, limit_breaches_total=breaches_total, unconverged_total=unconverged_total,
        )
    finally:
        if own_store:
            st.close()
