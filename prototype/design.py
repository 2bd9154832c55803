"""Mechanism design optimisation: link lengths, counterweights, springs, gear ratio chosen with the motion.

``prototype design --rig RIG --vary KEY=LOW:HIGH [--vary ...] --out DIR`` (and
:func:`run_design`) searches the box of the varied rig values for the design
with the least grid energy (``cost = "energy"``) or peak grid power
(``"peak_power"``) of the first cycle from rest, for one task.

The task stays fixed, the machine changes
    Every candidate performs the task of the original rig *in output
    coordinates*: its ``[cycle]`` stated with ``coordinates = "output"`` (the
    rig's own output keys, or those its input cycle performs,
    :func:`prototype.motion.outputcam.output_task`), so that the output's
    stroke, start and timing are the same and the input angles follow by
    inverse position analysis for each design. A changed geometry is
    re-assembled (:mod:`prototype.designrig`). A design that cannot be
    assembled, cannot reach the output positions or reaches them only
    through a dead point is *infeasible* and never simulated; so is a design
    whose run fails (an unstable controller, a diverged simulation) or breaks
    a limit.

Motion (``motion``)
    ``"fixed"``: the task cam of each design (the rig's Poly5 between the
    input angles of the task) is simulated on ``fidelity`` (default
    ``reduced``). ``"optimal"``: each design gets its own optimal motion:
    :func:`prototype.optimize.optimize` on the reduced fidelity without
    verification, under the *same* limits for every design (those of the
    original design: kinematic limits 3 x its Poly5 peaks, torque limit its
    Poly5 peak |tau_m|, unless the rig or ``limits`` set them).

Method (``method``)
    ``"local"``: a bounded local search from the original design (clipped
    into the box) in the unit box of the variables: Brent's bounded method
    for one variable, COBYQA (SciPy; derivative-free trust region on
    quadratic models, with bounds) for more; every evaluation a simulation
    or an optimisation; infeasible designs cost twice the original.
    ``"global"``: a Latin hypercube (SciPy ``qmc``, ``seed``, centred
    discrepancy optimised) of about 85 % of the budget, run on the batch
    engine (local worker processes or Dask; a resumable store ``DIR/design.db``);
    a surrogate of the cost over the design space (:class:`Surrogate`); a
    global search on it (differential evolution, ``seed``) with a surrogate of
    the feasibility as a penalty; the surrogate's optimum evaluated; then a
    local refinement (COBYQA, or Brent for one variable) with true
    evaluations from the best design found, for the rest of the budget.

The surrogate
    A thin-plate-spline radial basis function with a linear polynomial
    (:class:`scipy.interpolate.RBFInterpolator`) on the variables scaled to
    the unit box, smoothing chosen by exact leave-one-out cross-validation
    (Rippa's formula). Why: the cost over a few design variables is smooth
    but its samples from inner optimisations carry a small noise (the
    optimiser's tolerance); a thin-plate spline is the smoothest interpolant
    (least bending energy), needs no length scale to be fitted (unlike a
    Gaussian process, whose hyperparameters would be a second optimisation,
    and which SciPy does not provide), is deterministic, and its smoothing
    parameter trades the noise. The report gives the leave-one-out error
    (RMSE and largest, absolute and relative to the cost's range) so that a
    user knows how far to trust the map, and the surrogate's prediction at
    its optimum against the true cost there.

Verification and outputs
    The best design and the original are finally run on the multibody
    prototype with the task motion and with their own optimal motion (the
    optimiser's full settings, ``verify=True``), as one batch. Written to
    ``DIR``: ``design.json`` (:func:`DesignResult.to_dict`), the best design's
    rig file ``best_rig.toml``, ``design.md`` (the table) and ``design.csv``
    (every evaluated design), and figures (``cost_<variable>.png`` for each
    variable; ``map.png`` for two).

Budget: the number of candidate designs the search proposes (infeasible
ones included), not counting the original design and the verification runs.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from .designrig import DesignError, current_value, expand, reassemble, rig_file_text
from .errors import RigError
from .progress import LINE

log = logging.getLogger(__name__)

__all__ = ["DesignVariable", "DesignProblem", "DesignResult", "Evaluation", "Surrogate", "run_design",
           "parse_vary", "reference_limits", "COSTS", "MOTIONS", "METHODS", "DesignError"]

COSTS = {"energy": ("grid_energy_J", "J"), "peak_power": ("peak_grid_power_W", "W")}
MOTIONS = ("fixed", "optimal")
METHODS = ("local", "global")
#: normalised cost of an infeasible design in the local searches (the original design costs 1)
INFEASIBLE_COST = 2.0
#: share of the global budget given to the design of experiments (the rest: surrogate optimum, refinement)
DOE_SHARE = 0.85
#: the refinement stops when its trust region (unit box) is below this
FINAL_RADIUS = 1e-3
#: the inner optimisations of the search: cubic splines with this many subintervals, SLSQP tolerance
SEARCH_BREAKPOINTS = 8
SEARCH_FTOL = 1e-5


@dataclass(frozen=True)
class DesignVariable:
    """One varied rig value and its bounds (SI, like the rig key; a ``_deg`` key in degrees)."""

    key: str
    low: float
    high: float

    def scale(self, u):
        return self.low + (self.high - self.low) * np.asarray(u, dtype=float)

    def unit_of(self, x):
        return (np.asarray(x, dtype=float) - self.low) / (self.high - self.low)


def parse_vary(text: str) -> DesignVariable:
    """``"KEY=LOW:HIGH"`` -> :class:`DesignVariable` (LOW < HIGH, finite numbers)."""
    key, sep, rng = text.partition("=")
    lo, colon, hi = rng.partition(":")
    if not sep or not colon or not key.strip():
        raise DesignError(f"--vary {text!r}: use KEY=LOW:HIGH, e.g. --vary counterweights.cw.mass=0:2")
    try:
        low, high = float(lo), float(hi)
    except ValueError:
        raise DesignError(f"--vary {text!r}: LOW and HIGH must be numbers") from None
    if not (math.isfinite(low) and math.isfinite(high)) or not low < high:
        raise DesignError(f"--vary {text!r}: need finite LOW < HIGH")
    return DesignVariable(key.strip(), low, high)


@dataclass
class Evaluation:
    """One evaluated design."""

    index: int
    stage: str
    values: dict
    status: str  #: done, failed (the run raised), infeasible (refused before running), limits (breached)
    cost: float | None = None
    metrics: dict = field(default_factory=dict)
    reason: str | None = None
    case_id: str | None = None
    wall_time_s: float | None = None
    predicted: float | None = None

    @property
    def feasible(self) -> bool:
        return self.status == "done" and self.cost is not None and math.isfinite(self.cost)

    def to_dict(self) -> dict:
        return {"index": self.index, "stage": self.stage, "values": dict(self.values), "status": self.status,
                "feasible": self.feasible, "cost": self.cost, "reason": self.reason, "case_id": self.case_id,
                "wall_time_s": self.wall_time_s, "predicted": self.predicted, **_metric_subset(self.metrics)}


def _metric_subset(m):
    m = m or {}
    out = {k: m.get(k) for k in ("grid_energy_J", "peak_grid_power_W", "max_tracking_error_deg", "limits_ok")
           if k in m}
    if isinstance(m.get("optimize"), dict):
        out["optimize_success"] = m["optimize"].get("success")
        out["optimize_iterations"] = m["optimize"].get("nit")
    return out


# --------------------------------------------------------------------------- the problem


@dataclass
class DesignProblem:
    """A design study: the rig, the varied values, the cost and how each design moves.

    Parameters
    ----------
    rig : Rig
        The original design.
    variables : sequence of DesignVariable
    cost : {'energy', 'peak_power'}
    motion : {'fixed', 'optimal'}
    fidelity : {'reduced', 'multibody'}
        Fidelity of the fixed-motion runs of the search.
    breakpoints, spline, ftol, max_iterations
        Inner optimisations of the search (``motion = 'optimal'``).
    final_breakpoints : int
        The verification's optimisations (the optimiser's defaults otherwise).
    limits : dict, optional
        Optimisation limits (keys of :data:`prototype.costs.LIMIT_KEYS`); unset ones from the original design.
    derive : callable, optional
        ``derive(values) -> {key: value}``: more overrides that follow from the design values (a link's
        mass with its length, for instance); plain data, applied before the re-assembly.
    """

    rig: Any
    variables: Sequence[DesignVariable]
    cost: str = "energy"
    motion: str = "fixed"
    fidelity: str = "reduced"
    breakpoints: int = SEARCH_BREAKPOINTS
    spline: str = "cubic"
    ftol: float = SEARCH_FTOL
    max_iterations: int = 100
    final_breakpoints: int = 10
    limits: dict | None = None
    derive: Callable | None = None
    task: dict = field(default_factory=dict, init=False)
    resolved_limits: dict | None = field(default=None, init=False)

    def __post_init__(self):
        from .motion.outputcam import output_task
        from .rig import Rig, field_meta, load_rig

        if not isinstance(self.rig, Rig):
            self.rig = load_rig(self.rig)
        if self.cost not in COSTS:
            raise DesignError(f"--cost {self.cost!r}: allowed: {', '.join(COSTS)}")
        if self.motion not in MOTIONS:
            raise DesignError(f"--motion {self.motion!r}: allowed: {', '.join(MOTIONS)}")
        if self.fidelity not in ("reduced", "multibody"):
            raise DesignError(f"--fidelity {self.fidelity!r}: allowed: reduced, multibody")
        self.variables = tuple(self.variables)
        if not self.variables:
            raise DesignError("give at least one --vary KEY=LOW:HIGH")
        keys = [v.key for v in self.variables]
        if len(set(keys)) != len(keys):
            raise DesignError(f"--vary: a key is given twice ({', '.join(k for k in keys if keys.count(k) > 1)})")
        for v in self.variables:
            current_value(self.rig, v.key)  # a numeric rig value (or a coordinate of one)
            meta = field_meta(v.key)
            if meta is not None:
                lo, hi = meta.metadata.get("min"), meta.metadata.get("max")
                unit = meta.metadata.get("unit") or ""
                if lo is not None and (v.low < lo or (v.low == lo and not meta.metadata.get("min_inclusive"))):
                    raise DesignError(f"--vary {v.key}={v.low:g}:{v.high:g}: LOW must be "
                                      f"{'>=' if meta.metadata.get('min_inclusive') else '>'} {lo:g} {unit}".rstrip())
                if hi is not None and v.high > hi:
                    raise DesignError(f"--vary {v.key}={v.low:g}:{v.high:g}: HIGH must be <= {hi:g} {unit}".rstrip())
        if not (isinstance(self.breakpoints, int) and 3 < self.breakpoints <= 50):
            raise DesignError(f"--breakpoints {self.breakpoints!r}: an integer from 4 to 50")
        try:
            self.task = output_task(self.rig)
        except RigError as exc:
            raise DesignError(f"rig '{self.rig.name}': {exc}") from None
        # the original design performing the task in output coordinates (the reference of every comparison)
        try:
            self.original_rig = self.rig.with_overrides(self.task)
        except RigError as exc:
            raise DesignError(f"rig '{self.rig.name}': its own task in output coordinates fails: {exc}") from None

    @property
    def d(self) -> int:
        return len(self.variables)

    @property
    def metric(self) -> str:
        return COSTS[self.cost][0]

    @property
    def unit(self) -> str:
        return COSTS[self.cost][1]

    def original_values(self) -> dict:
        return {v.key: current_value(self.rig, v.key) for v in self.variables}

    def values_of(self, x) -> dict:
        return {v.key: float(xi) for v, xi in zip(self.variables, np.atleast_1d(x))}

    def overrides(self, values: dict) -> dict:
        """Every override of a design on the original rig: the task, the values, derived values, new poses."""
        ov = dict(self.task)
        ov.update(expand(self.rig, values))
        if self.derive is not None:
            ov.update(self.derive(dict(values)))
        ov.update(reassemble(self.rig, ov, src="design"))
        return ov

    def rig_for(self, values: dict):
        """The design's rig; :class:`RigError` (the design named) for an infeasible design."""
        try:
            return self.rig.with_overrides(self.overrides(values))
        except RigError as exc:
            text = str(exc).removeprefix("override ").removeprefix("design: ")
            raise RigError(f"rig '{self.rig.name}' design {_label(values)}: {text}") from None

    def request(self, final=False) -> dict:
        """The optimisation request of a design (search or verification settings)."""
        req = {"cost": self.cost, "spline": self.spline, "fidelity": "reduced", "limits": self.resolved_limits}
        if final:
            req.update(breakpoints=self.final_breakpoints, verify=True)
        else:
            req.update(breakpoints=self.breakpoints, verify=False, ftol=self.ftol, max_iterations=self.max_iterations)
        return req

    def resolve_limits(self):
        """The optimisation limits of every design: the original design's (see the module docstring)."""
        if self.resolved_limits is not None or self.motion != "optimal":
            return self.resolved_limits
        self.resolved_limits = reference_limits(self.original_rig, self.limits)
        return self.resolved_limits


def reference_limits(rig, limits=None) -> dict:
    """The limits :func:`prototype.optimize.optimize` would take on ``rig``, as a plain dict to pass to others.

    Kinematic limits ``kinematic_factor`` x the Poly5 peaks of the rig's cycle, the torque limit its Poly5
    peak ``|tau_m|`` (reduced, first cycle), the tracking error the rig's; ``limits`` and the rig's
    ``[limits]`` first (:func:`prototype.costs.resolve_limits`).
    """
    from .costs import resolve_limits
    from .simulation import Simulation, cam_from_rig

    cam = cam_from_rig(rig)
    sim = Simulation(rig, cam, fidelity="reduced")
    try:
        peak = float(np.max(np.abs(sim.run(cycles=1)["tau_m"])))
    finally:
        sim.close()
    lim = resolve_limits(rig, dict(limits or {}), reference_cam=cam, reference_torque_peak=peak,
                         torque_source="original design's Poly5 peak |tau_m| (reduced, 1 cycle)")
    return {k: getattr(lim, k) for k in ("speed", "acceleration", "jerk", "torque", "tracking_error")}


def _label(values):
    return ", ".join(f"{k}={v:.6g}" for k, v in values.items())


# --------------------------------------------------------------------------- evaluations on the batch engine


class _Evaluator:
    """Evaluates designs as batches of cases in a store (resumable), memoised by their values."""

    def __init__(self, problem: DesignProblem, store, runner, progress):
        self.p = problem
        self.store = store
        self.runner = runner
        self.progress = progress
        self.memo: dict = {}
        self.records: list = []
        self.batches = 0
        self.fresh = 0  # cases run now (not found in the store)
        self.stop_after = None  # (tests) raise KeyboardInterrupt once this many designs are recorded

    def _case(self, rig, values, final=False, motion=None):
        from .batch import Case

        motion = motion or self.p.motion
        label = _label(values) or "original"
        if motion == "optimal":
            return Case(rig=rig, optimize=self.p.request(final), label=f"optimal {label}")
        fid = "multibody" if final else self.p.fidelity
        return Case(rig=rig, law="poly5", fidelity=fid, cycles=1, label=f"fixed {label}")

    def run_cases(self, cases, name, show=False):
        """Run cases as one batch; returns ``(store row, was already done)`` for each case, in order."""
        from .batch import Batch, case_id, case_inputs

        ids = [case_id(case_inputs(c)) for c in cases]  # one per case (the batch runs duplicates once)
        before = self.store.statuses(ids)
        report = self.runner.run(Batch(name, cases), self.store, progress=show)
        self.fresh += report.ran
        rows = {r["case_id"]: r for r in self.store.cases(name)}
        return [(rows[i], before.get(i, ("pending", False))[0] == "done") for i in ids]

    def __call__(self, xs, stage, show=False) -> list:
        xs = [np.atleast_1d(np.asarray(x, dtype=float)) for x in xs]
        out = [None] * len(xs)
        cases, where, queued = [], [], {}
        for k, x in enumerate(xs):
            key = tuple(float(v) for v in x)
            if key in self.memo:
                out[k] = self.memo[key]
                continue
            if key in queued:  # the same design twice in one call: evaluated once
                queued[key].append(k)
                continue
            queued[key] = [k]
            values = self.p.values_of(x)
            try:
                rig = self.p.rig_for(values)
            except RigError as exc:  # not assembled, not reached, dead point: infeasible, never simulated
                ev = Evaluation(len(self.records), stage, values, "infeasible", reason=str(exc))
                self._record(key, ev, quiet=len(xs) > 1)
                out[k] = ev
                continue
            cases.append(self._case(rig, values))
            where.append((k, key, values))
        if cases:
            self.batches += 1
            rows = self.run_cases(cases, f"design {stage} {self.batches:04d}", show=show)
            for (k, key, values), (row, _cached) in zip(where, rows):
                ev = self._from_row(row, values, stage)
                self._record(key, ev, quiet=len(xs) > 1)
                for j in queued[key]:
                    out[j] = ev
        if self.progress and len(xs) > 1:
            ok = [e for e in out if e.feasible]
            best = min(ok, key=lambda e: e.cost) if ok else None
            log.info(f"[design {stage}] {len(xs)} designs, {len(ok)} feasible"
                     + (f"; best {self.p.cost} {best.cost:.6g} {self.p.unit} at {_label(best.values)}" if best else ""),
                     extra=LINE)
        if self.stop_after is not None and len(self.records) >= self.stop_after:
            raise KeyboardInterrupt
        return out

    def _record(self, key, ev, quiet=False):
        ev.index = len(self.records)
        self.records.append(ev)
        self.memo[key] = ev
        if self.progress and not quiet:
            what = (f"{self.p.cost} {ev.cost:.6g} {self.p.unit}" if ev.feasible else
                    f"{ev.status.upper()}: {(ev.reason or '')[:160]}")
            log.info(f"[design {ev.index + 1} {ev.stage}] {_label(ev.values)}: {what}", extra=LINE)

    def _from_row(self, row, values, stage) -> Evaluation:
        m = row.get("metrics") or {}
        ev = Evaluation(0, stage, values, "done", metrics=m, case_id=row["case_id"],
                        wall_time_s=row.get("wall_time_s"))
        if row["status"] != "done":
            ev.status, ev.reason = "failed", row.get("error")
            return ev
        cost = m.get(self.p.metric)
        if cost is None or not math.isfinite(float(cost)):
            ev.status, ev.reason = "failed", f"no {self.p.metric} in the metrics"
            return ev
        ev.cost = float(cost)
        if m.get("limits_ok") is False:
            ev.status = "limits"
            viol = m.get("limit_violations") or []
            opt = m.get("optimize") or {}
            ev.reason = ("; ".join(f"{v.get('limit')} {v.get('value'):.4g} > {v.get('allowed'):.4g} {v.get('unit', '')}"
                                   for v in viol if isinstance(v, dict) and v.get("value") is not None)
                         or opt.get("message") or "a limit is breached")
        elif isinstance(m.get("optimize"), dict) and not m["optimize"].get("feasible", True):
            ev.status, ev.reason = "limits", m["optimize"].get("message")
        return ev


# --------------------------------------------------------------------------- the surrogate


class Surrogate:
    """Thin-plate-spline RBF of the cost on the unit box, smoothing by exact leave-one-out (see module docstring).

    Parameters
    ----------
    u : (n, d) array
        Points in the unit box.
    y : (n,) array
        Costs.
    smoothings : sequence of float
        Candidate smoothing parameters (of the standardised costs).
    """

    SMOOTHINGS = (0.0, 1e-10, 1e-8, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0)

    def __init__(self, u, y, smoothings=SMOOTHINGS):
        from scipy.interpolate import RBFInterpolator

        self.u = np.atleast_2d(np.asarray(u, dtype=float))
        self.y = np.asarray(y, dtype=float)
        n, d = self.u.shape
        if n < d + 2:
            raise DesignError(f"a surrogate over {d} variables needs at least {d + 2} feasible designs; got {n}")
        self.mean = float(np.mean(self.y))
        self.std = float(np.std(self.y)) or 1.0
        z = (self.y - self.mean) / self.std
        scores = []
        for s in smoothings:
            e = loo_errors(self.u, z, s)
            if e is not None:
                scores.append((float(np.sqrt(np.mean(e * e))), s, e))
        rmse, self.smoothing, e = min(scores, key=lambda t: (t[0], -t[1]))
        self.loo = e * self.std  # leave-one-out errors [cost unit]
        self.model = RBFInterpolator(self.u, z, kernel="thin_plate_spline", degree=1, smoothing=self.smoothing)

    def __call__(self, u):
        u = np.atleast_2d(np.asarray(u, dtype=float))
        return self.model(u) * self.std + self.mean

    def report(self) -> dict:
        rng = float(np.ptp(self.y)) or 1.0
        rmse = float(np.sqrt(np.mean(self.loo ** 2)))
        return {
            "kind": "thin-plate-spline radial basis function with a linear polynomial (scipy RBFInterpolator) on "
                    "the variables scaled to the unit box",
            "why": "smooth cost, few variables, noisy samples of inner optimisations: the smoothest interpolant "
                   "(least bending energy), no length scale to fit, deterministic; smoothing from exact "
                   "leave-one-out cross-validation (Rippa's formula)",
            "points": int(self.y.size), "smoothing": self.smoothing,
            "loo_rmse": rmse, "loo_max_abs": float(np.max(np.abs(self.loo))),
            "loo_rmse_of_range": rmse / rng, "loo_max_of_range": float(np.max(np.abs(self.loo))) / rng,
            "loo_rmse_of_min": rmse / float(np.min(np.abs(self.y))) if np.min(np.abs(self.y)) > 0 else None,
            "cost_range": [float(np.min(self.y)), float(np.max(self.y))],
        }


def _tps(r):
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(r > 0, r * r * np.log(np.where(r > 0, r, 1.0)), 0.0)
    return out


def loo_errors(u, z, smoothing):
    """Exact leave-one-out errors of the thin-plate RBF fit with ``smoothing`` (Rippa 1999).

    For the augmented system ``[[K + s I, P], [P^T, 0]] [w; c] = [z; 0]``
    (``K`` the thin-plate kernel, ``P = [1, u]``), the error of the fit without
    point ``i`` at point ``i`` is ``w_i / (A^-1)_ii``. Returns None if the
    system is singular.
    """
    u = np.atleast_2d(u)
    n, d = u.shape
    r = np.sqrt(np.sum((u[:, None, :] - u[None, :, :]) ** 2, axis=2))
    K = _tps(r) + smoothing * np.eye(n)
    P = np.hstack([np.ones((n, 1)), u])
    A = np.block([[K, P], [P.T, np.zeros((d + 1, d + 1))]])
    try:
        inv = np.linalg.inv(A)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(inv)):
        return None
    w = inv[:n, :n] @ z
    diag = np.diag(inv)[:n]
    if np.any(np.abs(diag) < 1e-300):
        return None
    return w / diag


def _feasibility_model(u, ok):
    from scipy.interpolate import RBFInterpolator

    if np.all(ok):
        return None
    labels = np.where(ok, 1.0, -1.0)
    return RBFInterpolator(np.atleast_2d(u), labels, kernel="thin_plate_spline", degree=1, smoothing=1e-3)


def _surrogate_minimum(surr: Surrogate, feas, d, seed):
    from scipy.optimize import differential_evolution

    span = float(np.ptp(surr.y)) or 1.0

    def f(x):
        x = np.asarray(x, dtype=float)
        pts = x.T if x.ndim == 2 else x[None, :]
        val = surr(pts)
        if feas is not None:
            val = val + 10.0 * span * np.maximum(0.0, -feas(pts))
        return val if x.ndim == 2 else float(val[0])

    res = differential_evolution(f, [(0.0, 1.0)] * d, seed=seed, tol=1e-10, maxiter=400, popsize=25,
                                 vectorized=True, updating="deferred", polish=True)
    return np.clip(res.x, 0.0, 1.0), float(surr(res.x)[0])


# --------------------------------------------------------------------------- searches


class _BudgetSpent(Exception):
    pass


def _local(problem: DesignProblem, ev: _Evaluator, u0, budget, stage, radius, ref_cost):
    """A bounded local search in the unit box from ``u0`` with at most ``budget`` evaluations."""
    from scipy.optimize import Bounds, minimize, minimize_scalar

    used = [0]

    def f(u):
        if used[0] >= budget:
            raise _BudgetSpent
        used[0] += 1
        u = np.clip(np.atleast_1d(np.asarray(u, dtype=float)), 0.0, 1.0)
        x = [v.scale(ui) for v, ui in zip(problem.variables, u)]
        e = ev([x], stage)[0]
        return e.cost / ref_cost if e.feasible else INFEASIBLE_COST

    if budget <= 0:
        return
    try:
        if problem.d == 1:
            lo, hi = max(0.0, float(u0[0]) - radius), min(1.0, float(u0[0]) + radius)
            minimize_scalar(lambda t: f([t]), bounds=(lo, hi), method="bounded",
                            options={"xatol": FINAL_RADIUS, "maxiter": budget})
        else:
            minimize(f, np.clip(u0, 0.0, 1.0), method="COBYQA", bounds=Bounds(np.zeros(problem.d), np.ones(problem.d)),
                     options={"maxfev": budget, "initial_tr_radius": radius, "final_tr_radius": FINAL_RADIUS,
                              "disp": False})
    except _BudgetSpent:
        pass


def _global(problem: DesignProblem, ev: _Evaluator, budget, seed, ref_cost, show):
    from scipy.stats import qmc

    d = problem.d
    n_doe = max(d + 3, int(round(DOE_SHARE * budget)))
    n_doe = min(n_doe, budget - 1) if budget > d + 3 else budget
    sampler = qmc.LatinHypercube(d=d, seed=np.random.default_rng(seed), optimization="random-cd")
    u = sampler.random(n_doe)
    t0 = time.perf_counter()
    doe = ev([[v.scale(ui) for v, ui in zip(problem.variables, row)] for row in u], "doe", show=show)
    report = {"doe_points": int(n_doe), "wall_time_s": {"doe": time.perf_counter() - t0}}
    t0 = time.perf_counter()
    feas = np.array([e.feasible for e in doe])
    us = np.array([[v.unit_of(e.values[v.key]) for v in problem.variables] for e in doe])
    ys = np.array([e.cost if e.feasible else np.nan for e in doe])
    orig = [e for e in ev.records if e.stage == "original" and e.feasible]
    if orig:  # the original design inside the box joins the surrogate's data
        uo = np.array([v.unit_of(orig[0].values[v.key]) for v in problem.variables])
        if np.all((uo >= 0) & (uo <= 1)):
            us, ys, feas = np.vstack([us, uo]), np.append(ys, orig[0].cost), np.append(feas, True)
    surr = None
    left = budget - n_doe
    if feas.sum() >= d + 2:
        surr = Surrogate(us[feas], ys[feas])
        report.update(surr.report())
        fmodel = _feasibility_model(us, feas)
        if left > 0:
            u_s, pred = _surrogate_minimum(surr, fmodel, d, seed)
            e_s = ev([[v.scale(ui) for v, ui in zip(problem.variables, u_s)]], "surrogate optimum")[0]
            e_s.predicted = pred
            left -= 1
            report["prediction_at_optimum"] = {"values": e_s.values, "predicted": pred, "true": e_s.cost,
                                               "error": None if e_s.cost is None else e_s.cost - pred,
                                               "status": e_s.status}
        report["_surrogate"] = surr
    else:
        report["surrogate_skipped"] = f"only {int(feas.sum())} feasible designs of {len(doe)}"
    report["wall_time_s"]["surrogate"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    feasible = [e for e in ev.records if e.feasible]
    if feasible and left > 0:
        best = min(feasible, key=lambda e: e.cost)
        ub = np.array([v.unit_of(best.values[v.key]) for v in problem.variables])
        radius = float(np.clip(2.0 / max(n_doe, 1) ** (1.0 / d), 0.02, 0.25))
        n0 = len(ev.records)
        _local(problem, ev, ub, left, "refine", radius, ref_cost)
        report["refine_evaluations"] = len(ev.records) - n0
    report["wall_time_s"]["refine"] = time.perf_counter() - t0
    return report


# --------------------------------------------------------------------------- the run


@dataclass
class DesignResult:
    """What :func:`run_design` found (see :meth:`to_dict` for ``design.json``)."""

    problem: DesignProblem
    method: str
    budget: int
    seed: int
    evaluations: list
    best: Evaluation | None
    original: Evaluation
    verification: dict
    surrogate: dict
    wall_time_s: dict
    fresh_cases: int
    best_overrides: dict = field(default_factory=dict)
    rig_text: str | None = None

    def to_dict(self) -> dict:
        p = self.problem
        best_values = self.best.values if self.best else None
        comp = {}
        v = self.verification
        m = p.metric

        def get(which, motion):
            d = v.get(which, {}).get(motion) or {}
            return d.get(m)

        for a, b, name in ((("best", "fixed"), ("original", "fixed"), "best_vs_original_task_motion"),
                           (("best", "optimal"), ("original", "optimal"), "best_vs_original_optimal_motion"),
                           (("best", "optimal"), ("original", "fixed"), "best_optimal_vs_original_task_motion"),
                           (("original", "optimal"), ("original", "fixed"), "original_optimal_vs_task_motion")):
            x, y = get(*a), get(*b)
            comp[name] = {"value": x, "reference": y, "change_pct": None if x is None or not y else 100.0 * (x - y) / y}
        return {
            "format": "prototype-design", "version": 1,
            "rig": p.rig.name, "rig_file": str(p.rig.path) if p.rig.path else None,
            "cost": p.cost, "cost_metric": m, "cost_unit": p.unit, "motion": p.motion, "method": self.method,
            "budget": self.budget, "seed": self.seed, "search_fidelity": p.fidelity if p.motion == "fixed" else "reduced",
            "search_optimizer": ({"spline": p.spline, "breakpoints": p.breakpoints, "ftol": p.ftol,
                                  "max_iterations": p.max_iterations} if p.motion == "optimal" else None),
            "verification_optimizer": {"spline": p.spline, "breakpoints": p.final_breakpoints, "verify": True},
            "variables": [{"key": x.key, "low": x.low, "high": x.high, "original": self.original.values.get(x.key),
                           "best": None if best_values is None else best_values[x.key]} for x in p.variables],
            "task": p.task, "limits": p.resolved_limits,
            "original": {"values": self.original.values, "search_cost": self.original.cost,
                         "status": self.original.status, "reason": self.original.reason,
                         "task_motion": v.get("original", {}).get("fixed"),
                         "optimal_motion": v.get("original", {}).get("optimal")},
            "best": None if self.best is None else {
                "values": best_values, "search_cost": self.best.cost, "stage": self.best.stage,
                "evaluation": self.best.index, "overrides": self.best_overrides, "rig_file": "best_rig.toml",
                "task_motion": v.get("best", {}).get("fixed"), "optimal_motion": v.get("best", {}).get("optimal")},
            "comparison": comp,
            "surrogate": {k: val for k, val in self.surrogate.items() if not k.startswith("_")},
            "counts": {"evaluated": len(self.evaluations),
                       "feasible": sum(1 for e in self.evaluations if e.feasible),
                       "infeasible": sum(1 for e in self.evaluations if e.status == "infeasible"),
                       "failed": sum(1 for e in self.evaluations if e.status == "failed"),
                       "limits": sum(1 for e in self.evaluations if e.status == "limits"),
                       "cases_run_now": self.fresh_cases},
            "wall_time_s": self.wall_time_s,
            "evaluations": [e.to_dict() for e in self.evaluations],
        }


def _verification_subset(row, metric):
    if row is None:
        return None
    m = row.get("metrics") or {}
    out = {"status": row["status"], "error": row.get("error"), metric: m.get(metric)}
    for k in ("grid_energy_J", "peak_grid_power_W", "max_tracking_error_deg", "losses_J", "limits_ok",
              "peak_motor_torque_Nm"):
        if k in m:
            out[k] = m[k]
    if isinstance(m.get("optimize"), dict):
        out["optimize"] = {k: m["optimize"].get(k) for k in ("success", "message", "nit", "verified_on", "feasible")}
    return out


def run_design(problem: DesignProblem, method="global", budget=200, *, out=None, workers=None, scheduler=None,
               dask_local=False, seed=0, progress=True, figures=True, verify=True, _stop_after=None) -> DesignResult:
    """Search the design box (see the module docstring) and write the outputs into ``out`` (if given).

    Parameters
    ----------
    problem : DesignProblem
    method : {'local', 'global'}
    budget : int
        Candidate designs the search may evaluate.
    out : path, optional
        Output folder (``design.json``, ``best_rig.toml``, ``design.md``, ``design.csv``, figures); the
        store ``design.db`` lives there (without ``out``: a temporary store).
    workers, scheduler, dask_local
        Where the cases run (:class:`prototype.batch.BatchRunner`; ``workers=0``: in this process).
    seed : int
        Seed of the design of experiments and of the search on the surrogate.
    progress : bool
        One progress line per evaluated design (logged, :mod:`prototype.progress`).
    verify : bool
        Run the verification batch (original and best on multibody, with the task and the optimal motion).
    """
    import tempfile

    from .batch import BatchRunner
    from .store import CaseStore

    if method not in METHODS:
        raise DesignError(f"--method {method!r}: allowed: {', '.join(METHODS)}")
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1:
        raise DesignError(f"--budget {budget!r}: an integer >= 1")
    if method == "global" and budget < problem.d + 3:
        raise DesignError(f"--budget {budget}: a global search over {problem.d} variable(s) needs at least "
                          f"{problem.d + 3} designs")
    stream = bool(progress)
    clock = time.perf_counter()
    walls = {}
    tmp = None
    if out is None:
        tmp = tempfile.TemporaryDirectory()
        store_path = Path(tmp.name) / "design.db"
    else:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        store_path = out / "design.db"
    t0 = time.perf_counter()
    problem.resolve_limits()
    walls["setup_s"] = time.perf_counter() - t0
    store = CaseStore(store_path)
    try:
        store.lock()
        with BatchRunner(workers=workers, scheduler=scheduler, dask_local=dask_local) as runner:
            ev = _Evaluator(problem, store, runner, stream)
            ev.stop_after = _stop_after
            t0 = time.perf_counter()
            x0 = [problem.original_values()[v.key] for v in problem.variables]
            original = ev([x0], "original")[0]
            if original.cost is None:
                raise DesignError(f"the original design of rig '{problem.rig.name}' cannot be evaluated for this "
                                  f"study ({original.status}: {original.reason}); nothing to compare with")
            ref_cost = abs(original.cost) or 1.0
            surrogate = {}
            if method == "local":
                u0 = np.array([np.clip(v.unit_of(x), 0.0, 1.0) for v, x in zip(problem.variables, x0)])
                # one variable: Brent over the whole interval; several: COBYQA's first trust region a quarter box
                _local(problem, ev, u0, budget, "local", 1.0 if problem.d == 1 else 0.25, ref_cost)
            else:
                surrogate = _global(problem, ev, budget, seed, ref_cost, show=bool(stream))
            walls["search_s"] = time.perf_counter() - t0
            feasible = [e for e in ev.records if e.feasible]
            # no feasible design at all (the original breaks a limit too): the original is reported
            best = min(feasible, key=lambda e: e.cost) if feasible else original
            # the verification: original and best, the task motion and their own optimal motion, on multibody
            t0 = time.perf_counter()
            verification = {}
            if verify:
                cases, keys = [], []
                for which, e in (("original", original), ("best", best)):
                    rig = problem.rig_for(e.values)
                    for motion in ("fixed", "optimal"):
                        cases.append(ev._case(rig, e.values, final=True, motion=motion))
                        keys.append((which, motion))
                rows = ev.run_cases(cases, "design verification", show=bool(stream))
                for (which, motion), (row, _) in zip(keys, rows):
                    verification.setdefault(which, {})[motion] = _verification_subset(row, problem.metric)
            walls["verification_s"] = time.perf_counter() - t0
    finally:
        store.close()
        if tmp is not None:
            tmp.cleanup()
    walls["total_s"] = time.perf_counter() - clock
    result = DesignResult(problem=problem, method=method, budget=budget, seed=seed, evaluations=ev.records,
                          best=best, original=original, verification=verification, surrogate=surrogate,
                          wall_time_s=walls, fresh_cases=ev.fresh, best_overrides=problem.overrides(best.values))
    if out is not None:
        write_outputs(result, out, figures=figures)
    return result


# --------------------------------------------------------------------------- outputs


def _table_rows(result: DesignResult):
    rows = []
    v = result.verification
    for which in ("original", "best"):
        e = result.original if which == "original" else result.best
        for motion in ("fixed", "optimal"):
            d = (v.get(which) or {}).get(motion) or {}
            rows.append([which, "task (Poly5 on the input)" if motion == "fixed" else "own optimum",
                         _label(e.values), d.get("grid_energy_J"), d.get("peak_grid_power_W"),
                         d.get("max_tracking_error_deg"), d.get("status")])
    return rows


def write_outputs(result: DesignResult, out, figures=True) -> dict:
    """Write ``design.json``, ``best_rig.toml``, ``design.md``, ``design.csv`` and figures into ``out``."""
    from . import jsonio

    out = Path(out)
    p = result.problem
    written = {}
    data = result.to_dict()
    best_name = f"{p.rig.name}-design"
    comments = [f"Best design of `prototype design` on rig '{p.rig.name}' ({p.cost}, motion {p.motion}, method "
                f"{result.method}, budget {result.budget}, seed {result.seed}):",
                "  " + _label(result.best.values),
                "The task is stated in output coordinates ([cycle] coordinates = \"output\"), so the input angles "
                "follow from these dimensions."]
    text = rig_file_text(p.rig, result.best_overrides, out / "best_rig.toml", comments=comments, name=best_name)
    (out / "best_rig.toml").write_text(text, encoding="utf-8")
    written["rig"] = out / "best_rig.toml"
    (out / "design.json").write_text(jsonio.dumps(data) + "\n")
    written["json"] = out / "design.json"
    # every evaluated design
    keys = [x.key for x in p.variables]
    header = ["index", "stage", *keys, "status", p.metric, "predicted", "grid_energy_J", "peak_grid_power_W",
              "reason"]
    lines = [",".join(header)]
    for e in result.evaluations:
        d = e.to_dict()
        cells = [e.index, e.stage, *[e.values[k] for k in keys], e.status, e.cost, e.predicted,
                 d.get("grid_energy_J"), d.get("peak_grid_power_W"),
                 '"' + (e.reason or "").replace('"', "'") + '"']
        lines.append(",".join("" if c is None else str(c) for c in cells))
    (out / "design.csv").write_text("\n".join(lines) + "\n")
    written["csv"] = out / "design.csv"
    # the table
    rows = _table_rows(result)
    md = [f"# Design study: rig {p.rig.name}, cost {p.cost}, motion {p.motion}, method {result.method}", "",
          f"Varied: {', '.join(f'{x.key} in [{x.low:g}, {x.high:g}]' for x in p.variables)}; budget "
          f"{result.budget}, seed {result.seed}; {len(result.evaluations)} designs evaluated "
          f"({data['counts']['feasible']} feasible), {result.fresh_cases} cases run now.", "",
          "Verification on the multibody prototype (grid energy and peak grid power of the first cycle):", "",
          "| design | motion | values | grid energy [J] | peak grid power [W] | max tracking error [deg] | status |",
          "|---|---|---|---:|---:|---:|---|"]
    for r in rows:
        md.append("| " + " | ".join("" if c is None else (f"{c:.4f}" if isinstance(c, float) else str(c))
                                    for c in r) + " |")
    md.append("")
    for name, c in data["comparison"].items():
        if c["change_pct"] is not None:
            md.append(f"- {name.replace('_', ' ')}: {c['value']:.6g} against {c['reference']:.6g} {p.unit} "
                      f"({c['change_pct']:+.2f} %)")
    s = data["surrogate"]
    if s.get("loo_rmse") is not None:
        md += ["", f"Surrogate: {s['kind']}; {s['points']} points, smoothing {s['smoothing']:g}; leave-one-out "
                   f"error RMSE {s['loo_rmse']:.4g} {p.unit} ({100 * s['loo_rmse_of_range']:.2f} % of the cost's "
                   f"range), largest {s['loo_max_abs']:.4g} {p.unit}."]
        po = s.get("prediction_at_optimum")
        if po and po.get("true") is not None:
            md.append(f"At the surrogate's optimum it predicted {po['predicted']:.6g} {p.unit}; the true cost is "
                      f"{po['true']:.6g} {p.unit}.")
    md += ["", f"Wall time: {', '.join(f'{k} {v:.1f} s' for k, v in result.wall_time_s.items())}.", ""]
    (out / "design.md").write_text("\n".join(md))
    written["table"] = out / "design.md"
    if figures:
        from . import plots

        surr = result.surrogate.get("_surrogate")
        written["figures"] = plots.design_figures(result, surr, out)
    return written
