"""The optimisation driver: :func:`optimize`, its result and its summary (see the package docstring)."""
from __future__ import annotations

import logging
import time

import numpy as np
from scipy.optimize import OptimizeResult

from ..costs import DEFAULT_STEP, InfeasibleLimitsError, Limits, LimitsError, resolve_limits
from ..errors import SimulationError
from ..motion.laws import spline_name
from ..progress import LINE
from .gradients import ReducedTangent
from .problem import (
    FD_STEP,
    margin_vector,
    FEASIBILITY_TOL,
    CamProblem,
    OptimizationError,
    _active,
    _check_kinematic_feasibility,
    _check_size,
    _describe_violation,
    _max_violation,
    _pack_for,
    _start_points,
    _stroke,
    _summaries_margins,
    check_settings,
)

log = logging.getLogger(__name__)

#: a correction round whose knots moved less than this (fraction of the stroke) ends the polish
POLISH_XTOL = 1e-7


def _corrected_polish(problem, red, mb, win, rounds, ftol, maxiter, cost_obj, stream):
    """The multibody polish by measured correction (exact gradients).

    Round k: the defect ``d = y_mb(x_k) - y_red(x_k)`` of every output (cost, window peaks, the window
    maxima of ``|tau_m|`` and ``|eps|``) is measured with one multibody run at ``x_k`` (the first is the
    start check's run of the reduced optimum); SLSQP then solves the reduced problem with its outputs
    shifted by ``d`` (``y_red(x) + d``: zeroth-order output space mapping; exact reduced gradients, a few
    iterations from ``x_k``; every simulated limit aimed ``CORRECTION_MARGIN`` of it inside), and the
    multibody run at its solution ``x_(k+1)`` is the next round's measurement. A round is accepted when
    that law is feasible on multibody and lowers the multibody cost (or the previous one was infeasible),
    or when no law has been feasible yet and it lowers the violation; the polish ends at the first round
    that is not accepted, that moves the knots less than ``POLISH_XTOL`` of the stroke, or after ``rounds``
    rounds: at most ``rounds`` multibody runs besides the start check.
    """
    x = np.asarray(win["x"], dtype=float)
    out_mb = mb.outputs(x)
    best_x, best_cost, best_feasible = x, out_mb.cost, mb.feasible(x)
    best_violation = float(mb.violation(x))
    start_cost = out_mb.cost
    label = f"[{cost_obj.name} multibody polish]"
    report = {"done": True, "method": "measured correction: reduced problem + multibody defect, exact gradients",
              "rounds": [], "multibody_runs": 0, "nit": 0, "nfev": 0, "accepted": False, "solver_success": True}
    t0 = time.perf_counter()
    message = f"{rounds} round(s) done"
    y_red = red.raw_outputs(x)
    for k in range(rounds):
        if out_mb.error is not None or y_red.error is not None:
            message = "a run failed: polish stopped"
            break
        d = out_mb.vector() - y_red.vector()
        # a fresh problem per round: its evaluations (and their feasibility) belong to this defect only
        corr = problem("reduced", "polish", offset=d + margin_vector(y_red, mb.limits))
        corr.start = win["index"]
        sol = corr.solve(x, maxiter=maxiter, ftol_rel=ftol, start_index=win["index"], label=f"{label} round {k + 1}",
                         f0=win["f0"], sigma=win["sigma"], variables=win["variables"])
        report["nit"] += sol["nit"]
        report["nfev"] += sol["nfev"]
        x_new = np.asarray(sol["x"], dtype=float)
        moved = float(np.max(np.abs(x_new - x))) / corr.stroke
        entry = {"round": k + 1, "defect_cost": float(d[0]), "defect_max_abs": float(np.max(np.abs(d))),
                 "knots_moved_stroke": moved, "reduced_nit": sol["nit"], "reduced_solver_feasible": sol["feasible"]}
        if moved < POLISH_XTOL:
            entry["result"] = "knots unchanged: converged"
            report["rounds"].append(entry)
            message = f"converged after {k + 1} round(s): the corrected reduced optimum did not move"
            break
        out_new = mb.outputs(x_new)
        report["multibody_runs"] += 1
        feas_new = out_new.error is None and mb.feasible(x_new)
        viol_new = float(mb.violation(x_new))
        entry.update(multibody_cost=float(out_new.cost), multibody_feasible=bool(feas_new),
                     multibody_max_violation=viol_new)
        better = (feas_new and (not best_feasible or out_new.cost < best_cost)) or (
            not feas_new and not best_feasible and viol_new < best_violation)
        if better:  # a feasible law of lower cost, or (none feasible yet) a smaller violation
            entry["result"] = "accepted" if feas_new else "accepted (less violation)"
            best_x, best_cost, best_feasible, best_violation = x_new, out_new.cost, feas_new, viol_new
            report["accepted"] = True
            x, out_mb = x_new, out_new
            y_red = corr.raw_outputs(x)
            report["rounds"].append(entry)
            if stream:
                log.info(f"{label} round {k + 1}: multibody cost {out_new.cost:.6g} {cost_obj.unit} (accepted)",
                         extra=LINE)
        else:
            entry["result"] = "rejected"
            report["rounds"].append(entry)
            message = f"stopped after {k + 1} round(s): the corrected law did not improve on multibody"
            if stream:
                log.info(f"{label} round {k + 1}: multibody cost {out_new.cost:.6g} {cost_obj.unit}, feasible "
                         f"{feas_new} (rejected)", extra=LINE)
            break
    report.update(message=message, wall_time_s=time.perf_counter() - t0, feasible=bool(best_feasible),
                  cost_change=float(best_cost - start_cost) if report["accepted"] else 0.0)
    return best_x, report


# --------------------------------------------------------------------------- the driver


def optimize(rig="paper", cost="energy", spline="cubic", breakpoints=10, fidelity="reduced", starts=1,
             limits=None, verify=True, progress=True, seed=0, *, cycle=0, max_iterations=100,
             polish_iterations=3, ftol=1e-7, report_cycles=1, step=DEFAULT_STEP, substeps=2, precondition=True,
             gradients="exact"):
    """Optimise the free segments of a rig's cam for one cost.

    Parameters
    ----------
    rig : Rig, str or Path
        The rig (bundled name, file or :class:`prototype.rig.Rig`).
    cost : str
        ``energy``, ``peak_power``, ``torque_rms`` or ``torque_peak`` (:data:`prototype.costs.COSTS`).
    spline : str or int
        ``cubic`` / 3 or ``quintic`` / 5.
    breakpoints : int
        Subintervals per free segment, ``n > 3`` (``n - 3`` free knots each).
    fidelity : {'reduced', 'multibody'}
        Fidelity of the optimisation (the polish and the verification use multibody).
    starts : int
        Number of SLSQP starts (0: Poly5 knots; the others perturbed, see ``seed``).
    limits : None, dict or Limits
        None: the defaults (:func:`prototype.costs.resolve_limits`); a dict:
        overrides of them (keys of :data:`prototype.costs.LIMIT_KEYS`); a
        :class:`Limits`: used as given (``None`` fields not imposed).
    verify : bool
        Polish and verify on the multibody prototype. Without, the summaries
        are on ``fidelity``.
    progress : bool
        Log one progress record per SLSQP iteration (logger ``prototype.optimize``, INFO): a bar on a
        terminal or in a notebook, one line per iteration otherwise (:mod:`prototype.progress`).
    seed : int
        Seed of the multi-start perturbations.
    cycle : int
        Cycle the cost is evaluated on (0: the first from rest, the reference
        case); the constraints hold over cycles ``0 .. cycle``.
    max_iterations : int
        SLSQP iterations per start.
    polish_iterations : int
        Multibody polish (0: none). With exact gradients: the most rounds of the measured correction,
        one multibody run each (see the package docstring); with finite differences: SLSQP iterations
        on the multibody prototype.
    ftol : float
        SLSQP's tolerance on the relative change of the cost.
    report_cycles : int
        Cycles of the verification runs (the summaries; >= cycle + 1).
    step, substeps
        Simulation grid (:class:`prototype.simulation.Simulation`).
    precondition : bool
        SLSQP on variables preconditioned by the reference torque's Gauss-Newton metric.
    gradients : {'exact', 'finite-difference'}
        ``exact`` (default): derivatives of the simulated outputs from the reduced fidelity's tangent-linear
        kernel (:mod:`prototype.optimize.tangent`), on ``multibody`` with the multibody values;
        ``finite-difference``: central differences (``FD_STEP``) of the optimisation fidelity.

    Returns
    -------
    CamOptimizeResult
        A :class:`scipy.optimize.OptimizeResult` with a short repr: ``x`` (free knots [rad]), ``fun`` (cost of the final law on its final
        fidelity, in the cost's unit), ``success``, ``status``, ``message``,
        ``nfev`` (all evaluations), ``nit`` (all SLSQP iterations), ``cam``
        (the optimal Cam), ``initial`` (summary of the Poly5 law),
        ``initial_spline`` (of the spline that samples it), ``optimal``
        (summary of the final law) -- on the multibody prototype when
        ``verify`` --, ``initial_cam``, ``history`` (every evaluation: x,
        cost, max_violation, fidelity, wall time, stage, start, probe),
        ``active_constraints``, ``max_constraint_violation``, ``feasible``,
        ``wall_time_s``, ``timing``, ``start`` (index of the winning start),
        ``starts`` (per-start reports), ``limits``, ``polish``, ``epigraph``,
        ``fd_step``, ``gradients``, ``cost``, ``spline``, ``breakpoints``, ``fidelity``,
        ``cycle``, and the two verification Results ``initial_result`` and
        ``optimal_result``.

    Raises
    ------
    CostError, LawError, OptimizationError, LimitsError
        Bad settings.
    InfeasibleLimitsError
        Limits no law can meet, or no feasible point found at all.
    """
    from ..rig import load_rig
    from ..simulation import Simulation, cam_from_rig

    clock = time.perf_counter()
    cost_obj, degree = check_settings(cost, spline, breakpoints, fidelity, starts, cycle, polish_iterations,
                                       max_iterations, gradients)
    stream = bool(progress)
    rig = load_rig(rig)
    poly5 = cam_from_rig(rig)
    base = poly5.with_spline(degree, int(breakpoints))
    if base.n_free == 0:
        raise OptimizationError(f"rig '{rig.name}': the cam has no free segment to optimise")
    _check_size(base, step, starts, max_iterations, polish_iterations)
    x0 = base.free_parameters()
    stroke = _stroke(base)
    p = _pack_for(rig, base, step, substeps)
    cycles = cycle + 1
    report_cycles = max(int(report_cycles), cycles)
    timing = {}

    # ---- limits (validated before anything is simulated)
    if isinstance(limits, Limits):
        lim = limits
        given = None
    elif limits is None or isinstance(limits, dict):
        given = dict(limits or {})
        resolve_limits(rig, given, reference_cam=poly5, reference_torque_peak=1.0)  # validate before simulating
        lim = None
    else:
        raise LimitsError(f"limits {limits!r}: must be None, a dict of limits or a Limits")

    sims = {}
    tangents = []

    def simulation(fid):
        if fid not in sims:
            sims[fid] = Simulation(rig, base, fidelity=fid, step=step, substeps=substeps, check_stability=False)
        return sims[fid]

    def tangent_model():
        if not tangents:
            tangents.append(ReducedTangent(simulation("reduced"), base))
        return tangents[0]

    try:
        # ---- the Poly5 reference on the optimisation fidelity (stability checked once here)
        t0 = time.perf_counter()
        needs_sim = cost_obj.needs_prototype or lim is None or lim.needs_simulation
        ref_opt = None
        if needs_sim:
            sim_opt = simulation(fidelity)
            sim_opt.check_stability = True
            ref_opt = sim_opt.run(cycles=cycles, cam=poly5)
            sim_opt.check_stability = False
        if lim is None:
            lim = resolve_limits(
                rig, given, reference_cam=poly5,
                reference_torque_peak=lambda: float(np.max(np.abs(ref_opt["tau_m"]))),
                torque_source=f"Poly5 peak |tau_m| ({fidelity}, {cycles} cycle(s))",
            )
        _check_kinematic_feasibility(base, lim)
        timing["setup_s"] = time.perf_counter() - t0

        history: list = []

        def problem(fid, stage, grad=gradients, **kw):
            needs = cost_obj.needs_prototype or lim.needs_simulation
            sim = simulation(fid) if needs else None
            tm = tangent_model() if (grad == "exact" and needs) else None
            return CamProblem(base_cam=base, cost=cost_obj, limits=lim, sim=sim, p=p, step=step, cycle=cycle,
                              stroke=stroke, stage=stage, fidelity=fid, history=history, clock=clock,
                              progress=stream, gradients=grad, tangent=tm, **kw)

        # ---- multi-start on the optimisation fidelity
        t0 = time.perf_counter()
        prob = problem(fidelity, "optimize")
        points = _start_points(base, x0, starts, seed, stroke)
        runs = []
        f0 = None
        for k, xs in enumerate(points):
            label = f"[{cost_obj.name} {fidelity} start {k + 1}/{starts}]"
            if stream:
                log.info(f"{label} SLSQP over {base.n_free} knots"
                         f"{' (epigraph form)' if cost_obj.is_peak else ''} ...", extra=LINE)
            if f0 is None:
                f0 = prob.outputs(x0).cost
            run = prob.solve(xs, maxiter=max_iterations, ftol_rel=ftol, start_index=k, label=label, f0=f0,
                             precondition=precondition)
            run["index"] = k
            run["x_start"] = xs
            run["kind"] = "poly5 knots" if k == 0 else f"poly5 knots + perturbation (seed {seed})"
            runs.append(run)
            if stream:
                log.info(f"{label} {run['message']} after {run['nit']} iterations, {run['nfev']} evaluations: "
                         f"cost {run['cost']:.6g} {cost_obj.unit}, feasible {run['feasible']}", extra=LINE)
        timing["optimize_s"] = time.perf_counter() - t0

        feasible_runs = [r for r in runs if r["feasible"]]
        if feasible_runs:
            win = min(feasible_runs, key=lambda r: r["cost"])
        else:
            win = min(runs, key=lambda r: r["max_violation"])

        # ---- every start's optimum on the multibody prototype
        t0 = time.perf_counter()
        check = None
        if verify:
            # one multibody problem for the starts' check, the polish and the final run (its Results kept)
            check = CamProblem(base_cam=base, cost=cost_obj, limits=lim, sim=simulation("multibody"), p=p, step=step,
                               cycle=cycle, stroke=stroke, stage="verify", fidelity="multibody", history=history,
                               clock=clock, progress=None, gradients=gradients,
                               tangent=tangent_model() if gradients == "exact" else None, keep_results=4)
            check.needs_sim = True
            for r in runs:
                check.start = r["index"]
                o = check.outputs(r["x"])
                r["multibody"] = {**(o.metrics or {}), "cost": o.cost, "max_violation": check.violation(r["x"]),
                                  "error": o.error}
        timing["verify_starts_s"] = time.perf_counter() - t0

        # ---- polish on multibody
        t0 = time.perf_counter()
        polish = {"done": False, "message": ("the optimisation ran on multibody" if fidelity == "multibody" else
                                             "not requested (verify=False)" if not verify else
                                             "no feasible optimum to polish")}
        x_final, fid_final = win["x"], fidelity
        solver_ok = win["solver_success"]
        nit_total = sum(r["nit"] for r in runs)
        if verify and fidelity != "multibody" and feasible_runs:
            check.stage = "polish"
            check.start = win["index"]
            mb_feasible = check.feasible(win["x"])
            if polish_iterations == 0:
                polish["message"] = "polish_iterations = 0"
            elif not cost_obj.needs_prototype and mb_feasible:
                polish["message"] = ("skipped: the cost does not depend on the fidelity and the optimum is feasible "
                                     "on multibody")
            elif gradients == "exact":
                x_pol, rep = _corrected_polish(problem, prob, check, win, polish_iterations, ftol, max_iterations,
                                               cost_obj, stream)
                polish.update(rep)
                nit_total += rep["nit"]
                if rep["accepted"]:
                    x_final, fid_final = x_pol, "multibody"
            else:
                pol = problem("multibody", "polish")
                pol.start = win["index"]
                label = f"[{cost_obj.name} multibody polish]"
                if stream:
                    log.info(f"{label} {polish_iterations} SLSQP iteration(s) from start {win['index'] + 1}'s optimum",
                             extra=LINE)
                pr = pol.solve(win["x"], maxiter=polish_iterations, ftol_rel=ftol, start_index=win["index"],
                               label=label, f0=f0, sigma=win["sigma"], variables=win["variables"])
                nit_total += pr["nit"]
                polish.update(done=True, method="finite-difference SLSQP on multibody", message=pr["message"],
                              nit=pr["nit"], nfev=pr["nfev"], multibody_runs=pr["nfev"],
                              wall_time_s=pr["wall_time_s"], feasible=pr["feasible"])
                start_cost_mb = pol.outputs(win["x"]).cost
                if pr["feasible"] and (not mb_feasible or pr["cost"] <= start_cost_mb):
                    x_final, fid_final = pr["x"], "multibody"
                    polish["accepted"] = True
                    polish["cost_change"] = pr["cost"] - start_cost_mb
                else:
                    polish["accepted"] = False
                    if not mb_feasible:
                        best = pol.best_feasible()
                        if best is not None:
                            x_final, fid_final = best[0], "multibody"
                # the iteration limit of a polish is its normal end, not a failure
                polish["solver_success"] = pr["solver_success"] or pr["status"] == 9
            polish["start_feasible_on_multibody"] = bool(mb_feasible)
        timing["polish_s"] = time.perf_counter() - t0

        # ---- verification on the full prototype
        t0 = time.perf_counter()
        final_cam = base.with_free_parameters(x_final)
        vfid = "multibody" if verify else fidelity
        verify_error = None
        simulate_v = verify or cost_obj.needs_prototype or lim.needs_simulation
        vprob = problem(vfid, "verify")
        _, _, kin_m = vprob.kin.evaluate(np.asarray(x_final))
        labels = vprob.labels()
        initial_result = spline_result = optimal_result = None
        if simulate_v:
            vsim = simulation(vfid)
            vsim.check_stability = True
            try:
                runs_v = {}
                for name, cam_v in (("initial", poly5), ("initial_spline", base), ("optimal", final_cam)):
                    tv = time.perf_counter()
                    reused = None
                    if name == "optimal" and check is not None and vfid == "multibody" and report_cycles == cycles:
                        reused = check.results.get(np.asarray(x_final, dtype=float).tobytes())
                    try:
                        if reused is not None:  # the polish's (or the start check's) multibody run of this law
                            vsim.assert_stable(cam_v)
                            runs_v[name] = reused
                        else:
                            runs_v[name] = vsim.run(cycles=report_cycles, cam=cam_v)
                    except SimulationError as exc:
                        if name != "optimal":
                            raise
                        verify_error = str(exc)
                        history.append({
                            "stage": "verify", "start": win["index"], "fidelity": vfid, "probe": False,
                            "law": name, "x": [float(v) for v in x_final], "cost": float("nan"),
                            "max_violation": float("inf"), "wall_time_s": time.perf_counter() - tv,
                            "elapsed_s": time.perf_counter() - clock, "error": verify_error,
                        })
                        continue
                    c = runs_v[name].per_cycle[cycle]
                    history.append({
                        "stage": "verify", "start": win["index"], "fidelity": vfid, "probe": False, "law": name,
                        "x": [float(v) for v in (cam_v.free_parameters() if name != "initial" else x0)],
                        "cost": float(cost_obj(runs_v[name], cycle)), "max_violation": None,
                        "wall_time_s": time.perf_counter() - tv, "elapsed_s": time.perf_counter() - clock,
                        "error": None, "grid_energy_J": c["grid_energy_J"],
                        "peak_grid_power_W": c["peak_grid_power_W"], "reused_run": reused is not None,
                    })
            finally:
                vsim.check_stability = False
            initial_result, spline_result = runs_v["initial"], runs_v["initial_spline"]
            optimal_result = runs_v.get("optimal")
            if optimal_result is not None:
                margins = _summaries_margins(optimal_result, lim, vprob.edges, cycles, kin_m)
                fun = float(cost_obj(optimal_result, cycle))
            else:
                margins = {**kin_m, "simulation": np.array([-np.inf])}
                fun = float("nan")
        else:  # kinematics-only cost and limits: nothing to simulate
            margins = dict(kin_m)
            fun = float(vprob.outputs(np.asarray(x_final)).cost)
        viol = _max_violation(margins)
        margins.pop("simulation", None)
        active = _active(margins, labels, lim)
        feasible = viol <= FEASIBILITY_TOL
        if simulate_v and verify_error is None:
            history[-1]["max_violation"] = viol
        timing["verify_s"] = time.perf_counter() - t0
        nfev = sum(1 for _ in history)

        success = bool(solver_ok and feasible and win["feasible"])
        if not feasible_runs:
            message = "no feasible point found"
        elif not win["solver_success"]:
            message = f"SLSQP did not converge ({win['message']}); best feasible point reported"
        elif verify_error is not None:
            message = f"the optimum cannot be simulated on {vfid}: {verify_error}"
        elif not feasible:
            message = f"the optimum violates the limits on {vfid} by {viol:.3g} (fraction of the limit)"
        else:
            message = f"SLSQP: {win['message']}"
        if cost_obj.is_peak:
            message += " [epigraph form: min s subject to window peaks <= s]"
        start_reports = []
        for r in runs:
            start_reports.append({
                "index": r["index"], "start": r["kind"], "cost": r["cost"], "feasible": r["feasible"],
                "max_violation": r["max_violation"], "solver_success": r["solver_success"],
                "message": r["message"], "nit": r["nit"], "nfev": r["nfev"], "wall_time_s": r["wall_time_s"],
                "x": [float(v) for v in r["x"]], "multibody": r.get("multibody"),
            })
        wall = time.perf_counter() - clock
        out = CamOptimizeResult(
            x=np.asarray(x_final, dtype=float), fun=fun, success=success, status=0 if success else 1,
            message=message, nfev=nfev, nit=nit_total, cam=final_cam, initial_cam=poly5, spline_cam=base,
            initial=initial_result.summary() if initial_result else None,
            initial_spline=spline_result.summary() if spline_result else None,
            optimal=optimal_result.summary() if optimal_result else None,
            initial_result=initial_result, optimal_result=optimal_result,
            history=history, active_constraints=active, max_constraint_violation=viol, feasible=feasible,
            wall_time_s=wall, timing=timing, start=win["index"], starts=start_reports, limits=lim,
            polish=polish, epigraph=cost_obj.is_peak, fd_step=FD_STEP, gradients=gradients, cost=cost_obj.name,
            spline=spline_name(degree), breakpoints=int(breakpoints), fidelity=fidelity,
            final_fidelity=fid_final, verified_on=vfid, cycle=cycle, unit=cost_obj.unit,
        )
        if not feasible_runs:
            lim_viol = runs[0]["max_violation"]
            raise InfeasibleLimitsError(
                f"infeasible limits: no evaluated law satisfies them ({len(history)} evaluations, {starts} "
                f"start(s)); the Poly5 start violates them by {_describe_violation(prob, x0)}; the least "
                f"violation found is {min(r['max_violation'] for r in runs):.3g} (start 0: {lim_viol:.3g}, "
                "fractions of the limit)",
                result=out,
            )
        if stream and out.optimal is not None:
            c0, c1 = out.initial["per_cycle"][cycle], out.optimal["per_cycle"][cycle]
            log.info(f"[{cost_obj.name}] {message}; on {vfid}: grid energy {c0['grid_energy_J']:.3f} -> "
                     f"{c1['grid_energy_J']:.3f} J, peak grid power {c0['peak_grid_power_W']:.1f} -> "
                     f"{c1['peak_grid_power_W']:.1f} W; {nit_total} iterations, {nfev} evaluations, {wall:.1f} s",
                     extra=LINE)
        return out
    finally:
        for s in sims.values():
            s.close()


class CamOptimizeResult(OptimizeResult):
    """The result of :func:`optimize`: a :class:`scipy.optimize.OptimizeResult` with a short repr.

    scipy's own repr lists every field (tens of kB here: the evaluation
    history, the per-start reports, two time-series Results). This one shows
    scipy's core names (``message``, ``success``, ``fun``, ``x``, ``nit``,
    ``nfev``) and a summary line of the verified change in grid energy and
    peak grid power; ``_repr_html_`` gives the same as a table in a notebook.
    Every field is still there (``res.keys()``, ``res.history`` ...).
    """

    _CORE = ("message", "success", "fun", "x", "nit", "nfev")

    def _summary_rows(self) -> list[tuple[str, str]]:
        def get(key, default=None):
            return self[key] if key in self else default

        x = np.asarray(get("x", np.zeros(0)), dtype=float).reshape(-1)
        if x.size > 6:
            x_text = (np.array2string(x[:3], precision=4, separator=" ")[:-1] + " ... "
                      + np.array2string(x[-2:], precision=4, separator=" ")[1:])
        else:
            x_text = np.array2string(x, precision=4, separator=" ")
        fun = get("fun")
        unit = get("unit", "")
        rows = [
            ("message", str(get("message", ""))),
            ("success", str(get("success"))),
            ("fun", f"{fun:.6g} {unit}".rstrip() if isinstance(fun, (int, float, np.floating)) else repr(fun)),
            ("x", f"{x_text} ({x.size} knots, rad)"),
            ("nit", str(get("nit"))),
            ("nfev", str(get("nfev"))),
        ]
        if "cost" in self:
            rows.append(("cost", f"{get('cost')}, {get('spline')} spline n={get('breakpoints')}, {get('fidelity')}"
                                 f" -> verified on {get('verified_on')}"))
        initial, optimal, cyc = get("initial"), get("optimal"), get("cycle", 0)
        if initial and optimal:
            try:
                a, b = initial["per_cycle"][cyc], optimal["per_cycle"][cyc]
                parts = []
                for key, label, unit_ in (("grid_energy_J", "grid energy", "J"), ("peak_grid_power_W", "peak grid power",
                                                                                   "W")):
                    change = f" ({100 * (b[key] - a[key]) / a[key]:+.1f} %)" if a[key] else ""
                    parts.append(f"{label} {a[key]:.4g} -> {b[key]:.4g} {unit_}{change}")
                rows.append(("verified", "; ".join(parts)))
            except (KeyError, IndexError, TypeError):
                pass
        if "wall_time_s" in self:
            rows.append(("wall_time_s", f"{get('wall_time_s'):.1f}"))
        others = [k for k in self.keys() if k not in self._CORE]
        rows.append(("other fields", f"{len(others)}: " + ", ".join(others[:8]) + (", ..." if len(others) > 8 else "")))
        return rows

    def __repr__(self) -> str:
        rows = self._summary_rows()
        width = max(len(k) for k, _ in rows)
        return "\n".join(f"{k.rjust(width)}: {v}" for k, v in rows)

    def __str__(self) -> str:
        return self.__repr__()

    def _repr_html_(self) -> str:
        import html

        body = "".join(f"<tr><th style='text-align:left'>{html.escape(k)}</th><td style='text-align:left'>"
                       f"{html.escape(v)}</td></tr>" for k, v in self._summary_rows())
        return f"<table><caption>CamOptimizeResult</caption>{body}</table>"


def build_problem(rig="paper", cost="energy", spline="cubic", breakpoints=10, fidelity="reduced", limits=None,
                  cycle=0, step=DEFAULT_STEP, substeps=2, gradients="exact", power_cap=None):
    """The optimiser's problem on its own (for studies and tests): ``(problem, x0)``.

    ``x0`` are the Poly5 knots [rad]. ``limits`` as in :func:`optimize` (None: defaults, the torque
    limit from a Poly5 run on ``fidelity``); ``gradients`` as in :func:`optimize`; ``power_cap`` [W]
    a cap on the peak grid power (:class:`CamProblem`). The caller closes ``problem.sim`` (and, with
    exact gradients on multibody, ``problem.tangent.sim``) if not None.
    """
    from ..rig import load_rig
    from ..simulation import Simulation, cam_from_rig

    cost_obj, degree = check_settings(cost, spline, breakpoints, fidelity, 1, cycle, 0, 1, gradients)
    rig = load_rig(rig)
    poly5 = cam_from_rig(rig)
    base = poly5.with_spline(degree, int(breakpoints))
    sim = Simulation(rig, base, fidelity=fidelity, step=step, substeps=substeps, check_stability=False)
    if isinstance(limits, Limits):
        lim = limits
    else:
        lim = resolve_limits(rig, limits, reference_cam=poly5,
                             reference_torque_peak=lambda: float(np.max(np.abs(sim.run(cycle + 1, poly5)["tau_m"]))))
    if not (cost_obj.needs_prototype or lim.needs_simulation):
        sim.close()
        sim = None
    tangent = None
    if gradients == "exact" and sim is not None:
        red = sim if fidelity == "reduced" else Simulation(rig, base, fidelity="reduced", step=step, substeps=substeps,
                                                            check_stability=False)
        tangent = ReducedTangent(red, base)
    prob = CamProblem(base_cam=base, cost=cost_obj, limits=lim, sim=sim, p=_pack_for(rig, base, step, substeps),
                      step=step, cycle=cycle, stroke=_stroke(base), stage="study", fidelity=fidelity, history=[],
                      clock=time.perf_counter(), progress=None, gradients=gradients, tangent=tangent,
                      power_cap=power_cap)
    return prob, base.free_parameters()


# --------------------------------------------------------------------------- reporting


def summary_dict(res) -> dict:
    """JSON-ready summary of an :func:`optimize` result (``summary.json`` of ``prototype optimize``)."""
    cyc = res.cycle
    rel = {}
    for key in ("grid_energy_J", "peak_grid_power_W"):
        if res.initial is None or res.optimal is None:
            rel[key] = None
            continue
        a = res.initial["per_cycle"][cyc][key]
        b = res.optimal["per_cycle"][cyc][key]
        rel[key] = (b - a) / a if a else None
    return {
        "cost": res.cost,
        "cost_unit": res.unit,
        "cost_value": res.fun,
        "cycle": cyc,
        "spline": res.spline,
        "breakpoints": res.breakpoints,
        "fidelity": res.fidelity,
        "verified_on": res.verified_on,
        "final_fidelity": res.final_fidelity,
        "x": [float(v) for v in res.x],
        "x_unit": "rad",
        "iterations": int(res.nit),
        "evaluations": int(res.nfev),
        "success": bool(res.success),
        "message": res.message,
        "feasible": bool(res.feasible),
        "max_constraint_violation": float(res.max_constraint_violation),
        "active_constraints": res.active_constraints,
        "epigraph": bool(res.epigraph),
        "fd_step_scaled": res.fd_step,
        "gradients": res.get("gradients", "finite-difference"),
        "start": int(res.start),
        "starts": res.starts,
        "polish": res.polish,
        "limits": res.limits.to_dict(),
        "wall_time_s": float(res.wall_time_s),
        "timing_s": dict(res.timing),
        "relative_change": rel,
        "initial": res.initial,
        "initial_spline": res.initial_spline,
        "optimal": res.optimal,
    }
