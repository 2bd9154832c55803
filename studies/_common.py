"""Shared helpers of the study scripts: optimised laws (memoised), Markdown tables.

Studies import this module by path (``sys.path`` gets the ``studies`` folder),
so ``prototype study all`` reuses the optima one study computed in the next
(``costs`` and ``losses`` use the same five laws).
"""
from __future__ import annotations

import json
import sys
import time

from prototype.rig import load_rig
from prototype.simulation import Simulation, cam_from_rig

_MEMO: dict = {}

#: optimiser settings of the full studies and of their quick versions (tests, a first look)
FULL = dict(fidelity="reduced", verify=True, max_iterations=100)
QUICK = dict(fidelity="reduced", verify=False, max_iterations=6, polish_iterations=0)


def optimised(rig, cost, spline="cubic", breakpoints=10, quick=False, starts=None, overrides=None):
    """OptimizeResult of ``prototype.optimize.optimize`` for these settings, memoised in-process."""
    from prototype.optimize import optimize

    rig_obj = load_rig(rig)
    if overrides:
        rig_obj = rig_obj.with_overrides(overrides)
    if starts is None:
        starts = 1 if quick or cost in ("energy", "torque_rms") else 3
    key = json.dumps([rig_obj.to_flat_dict(), cost, str(spline), breakpoints, quick, starts], sort_keys=True,
                     default=str)
    if key not in _MEMO:
        t0 = time.perf_counter()
        settings = QUICK if quick else FULL
        from prototype.costs import InfeasibleLimitsError

        try:
            res = optimize(rig_obj, cost=cost, spline=spline, breakpoints=breakpoints, starts=starts, progress=False,
                           **settings)
        except InfeasibleLimitsError as exc:  # report the least-violating law as not converged
            if exc.result is None:
                raise
            res = exc.result
            res.success = False
        print(f"  optimised {cost:11s} {spline} n={breakpoints:<2d}{' ' + str(overrides) if overrides else ''}: "
              f"{'ok' if res.success else 'NOT CONVERGED'} in {time.perf_counter() - t0:.1f} s", file=sys.stderr)
        _MEMO[key] = res
    return _MEMO[key]


def evaluate(rig, cam=None, fidelity="multibody", overrides=None, cycles=1):
    """First-cycle metrics (summary dict) of a cam on a rig (default: the rig's Poly5 cycle)."""
    rig_obj = load_rig(rig)
    if overrides:
        rig_obj = rig_obj.with_overrides(overrides)
    sim = Simulation(rig_obj, cam if cam is not None else cam_from_rig(rig_obj), fidelity=fidelity)
    try:
        return sim.run(cycles=cycles).summary()
    finally:
        sim.close()


def pct(new, ref):
    """Relative change in percent."""
    return 100.0 * (new - ref) / ref if ref else float("nan")


def markdown_table(header, rows, fmt):
    """A Markdown table; ``fmt`` is one format spec per column (e.g. ``"{:.3f}"``)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---:" for _ in header) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(f.format(v) for f, v in zip(fmt, r)) + " |")
    return "\n".join(lines)


def write_csv(path, header, rows):
    with open(path, "w") as fh:
        fh.write(",".join(header) + "\n")
        for r in rows:
            fh.write(",".join(str(v) for v in r) + "\n")
