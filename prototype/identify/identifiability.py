"""What the data determine and what the result depends on: correlations, weak parameters, sensitivities.

The correlation matrix and the condition number of the fit; for each weakly
determined parameter (:func:`weak_parameters`) the effect of dropping it
(fixing it at its start value, :func:`drop_effects`) and, for the most
influential fixed parameters, of adding them (:func:`add_effects`); per
signal (and per segment) estimates (:func:`group_estimates`), with a warning
when two of them pull a parameter apart (:func:`pull_apart_warnings`); the
fixed parameters and the motion starts the result depends on most
(:func:`sensitivities`); the warnings on the fit (:func:`fit_warnings`).
"""
from __future__ import annotations

import math
import re

import numpy as np

from .problem import Infeasible
from .request import ZERO_SCALES, label, unit
from .uncertainty import RELATIVE_ERROR_LIMIT, correlation_of, cov_neff, layout, all_blocks, pinv_psd, std_of

#: two parameters are warned about above this correlation, the fit above this condition number
CORRELATION_LIMIT = 0.95
CONDITION_LIMIT = 1e3
#: a parameter is "weakly determined" above this relative standard error, variance inflation or correlation
WEAK_RELATIVE_ERROR = 0.1
WEAK_VIF = 50.0
WEAK_CORRELATION = 0.95
#: two signal groups pull a parameter apart when their estimates differ by more than this many combined errors
PULL_APART_Z = 3.0
#: a signal group "determines" a parameter (for the comparison) when its relative standard error is below this
GROUP_DETERMINES = 0.5
#: relative step of the fixed-parameter sensitivities (the effect is quoted per 1 % change)
SENSITIVITY_STEP = 0.01


def group_cov(J, r, runs, sel_rows, subset):
    """Sandwich covariance of the parameters ``subset`` estimated from the rows ``sel_rows`` alone."""
    block, _ = layout(runs)
    blocks = all_blocks(runs)
    Js = J[np.ix_(sel_rows, subset)]
    Ainv = pinv_psd(Js.T @ Js)
    meat = np.zeros_like(Ainv)
    bsel = block[sel_rows]
    rs = r[sel_rows]
    for i in np.unique(bsel):
        m = bsel == i
        v = float(rs[m] @ rs[m]) / max(np.count_nonzero(m), 1)
        meat += blocks[i].tau * v * (Js[m].T @ Js[m])
    return Ainv, Ainv @ meat @ Ainv


def group_estimates(J, r, runs, x, scales, group_of_block):
    """Linearised estimate of each parameter from each group of residual blocks alone.

    One Gauss-Newton step from the joint solution on the group's rows, with
    the parameters the group does not determine (relative standard error
    above :data:`GROUP_DETERMINES`, removed one by one from the worst) held at
    the joint values. Returns ``{group: {"values", "std_errors"}}`` (NaN
    where the group does not determine a parameter).
    """
    block, _ = layout(runs)
    values = x * scales
    out = {}
    groups = sorted({g for g in group_of_block if g is not None})
    info_all = np.sum(J * J, axis=0)
    for gname in groups:
        ids = [i for i, g in enumerate(group_of_block) if g == gname]
        sel = np.nonzero(np.isin(block, ids))[0]
        # a parameter the group hardly sees (a millionth of the information of all the data) is not its to estimate
        info = np.sum(J[sel] ** 2, axis=0)
        subset = [i for i in range(J.shape[1]) if info[i] > 1e-6 * info_all[i]]
        est = np.full(J.shape[1], np.nan)
        se = np.full(J.shape[1], np.nan)
        while subset:
            Ag = J[np.ix_(sel, subset)].T @ J[np.ix_(sel, subset)]
            w = np.linalg.eigvalsh(Ag)
            if w.min() <= 1e-10 * w.max():  # singular: drop the parameter with the least relative information
                subset.pop(int(np.argmin(info[subset] / info_all[subset])))
                continue
            Ainv, cov = group_cov(J, r, runs, sel, subset)
            s = std_of(cov) * scales[subset]
            with np.errstate(divide="ignore", invalid="ignore"):
                rel = np.where(values[subset] != 0, s / np.abs(values[subset]), np.inf)
            rel = np.where(np.diag(Ainv) > 0, rel, np.inf)
            worst = int(np.argmax(rel))
            if rel[worst] > GROUP_DETERMINES:
                subset.pop(worst)
                continue
            Js = J[np.ix_(sel, subset)]
            step = -Ainv @ (Js.T @ r[sel])
            est[subset] = (x[subset] + step) * scales[subset]
            se[subset] = s
            break
        out[gname] = {"values": est, "std_errors": se}
    return out


def pull_apart_warnings(estimates, keys, what):
    """Warnings for pairs of groups whose estimates of a parameter differ by more than :data:`PULL_APART_Z`."""
    out = []
    names = list(estimates)
    for i, k in enumerate(keys):
        for a in range(len(names)):
            for b in range(a + 1, len(names)):
                ea, eb = estimates[names[a]], estimates[names[b]]
                va, vb, sa, sb = ea["values"][i], eb["values"][i], ea["std_errors"][i], eb["std_errors"][i]
                if not (np.isfinite(va) and np.isfinite(vb)):
                    continue
                z = (va - vb) / math.sqrt(sa * sa + sb * sb) if sa > 0 or sb > 0 else 0.0
                if abs(z) > PULL_APART_Z:
                    out.append(
                        f"{what} {names[a]} and {names[b]} pull {label(k)} apart: {va:.5g} +- {sa:.2g} from "
                        f"{names[a]}, {vb:.5g} +- {sb:.2g} from {names[b]} {unit(k)} ({z:+.1f} combined standard "
                        "errors): the model cannot fit both with one value; a model-form error, a wrong fixed "
                        "parameter or a mis-scaled signal"
                    )
    return out


def weak_parameters(cov, A, values, se):
    """Indices of weakly determined parameters, with the reason of each."""
    corr = correlation_of(cov)
    Ainv = pinv_psd(A)
    out = {}
    for i in range(len(values)):
        why = []
        rel = se[i] / abs(values[i]) if values[i] != 0 else math.inf
        if rel > WEAK_RELATIVE_ERROR:
            why.append(f"relative standard error {rel:.1%}")
        vif = float(A[i, i] * Ainv[i, i])
        if vif > WEAK_VIF:
            why.append(f"variance inflation {vif:.3g} (the others explain {1 - 1 / vif:.1%} of its effect)")
        others = [abs(corr[i, j]) for j in range(len(values)) if j != i]
        if others and max(others) > WEAK_CORRELATION:
            j = [jj for jj in range(len(values)) if jj != i][int(np.argmax(others))]
            why.append(f"correlation {corr[i, j]:+.3f} with parameter {j}")
        if why:
            out[i] = why
    return out


def drop_effects(A, x, x_start, scales, se, i):
    """Linearised effect of fixing parameter ``i`` at its start value: how far the others move.

    ``delta_others = -A_oo^-1 A_oi (x_i0 - x_i)`` (scaled), returned in rig
    units and in reported standard errors, with the increase of the weighted
    cost.
    """
    n = len(x)
    o = [j for j in range(n) if j != i]
    d = x_start[i] - x[i]
    if o:
        delta = -pinv_psd(A[np.ix_(o, o)]) @ A[o, i] * d
    else:
        delta = np.zeros(0)
    moves = {}
    for jj, j in enumerate(o):
        dv = delta[jj] * scales[j]
        moves[j] = {"delta": float(dv), "in_std_errors": float(dv / se[j]) if se[j] > 0 else math.inf}
    Ainv = pinv_psd(A)
    cost = float(d * d / Ainv[i, i]) if Ainv[i, i] > 0 else math.inf
    return {"fixed_at": float(x_start[i] * scales[i]), "moves": moves, "cost_increase": 0.5 * cost}


def add_effects(J, r, runs, column, scales, se):
    """Linearised effect of adding a fixed parameter to the fit; ``column``: change of the weighted residuals
    per 1 % change of it. Returns its estimated change [%], standard error [%] and the moves of the others."""
    Ja = np.column_stack([J, column])
    A = Ja.T @ Ja
    step = -pinv_psd(A) @ (Ja.T @ r)
    cov = cov_neff(Ja, r, runs)
    s = std_of(cov)
    n = J.shape[1]
    moves = {j: {"delta": float(step[j] * scales[j]),
                 "in_std_errors": float(step[j] * scales[j] / se[j]) if se[j] > 0 else math.inf}
             for j in range(n)}
    return {"change_percent": float(step[n]), "std_error_percent": float(s[n]), "moves": moves}


def fixed_candidates(rig, keys, traces, bodies=False):
    """Fixed rig parameters whose values a result may depend on: friction of every joint, the motor, the
    drive's losses and bus, the transmission, with ``bodies`` also the masses and inertias of the bodies (each
    needs the linkage tables rebuilt: about 2 s a run); not the identified ones, not run conditions, not those
    at 0 without a scale."""
    flat = rig.to_flat_dict()
    cond = set()
    for t in traces:
        cond |= set(t.run_conditions())
        if t.payload_mass is not None:
            cond.add("bodies.payload.mass")
    out = []
    for k, v in flat.items():
        if k in keys or k in cond or isinstance(v, bool) or not isinstance(v, (int, float)):
            continue
        sec = k.split(".")
        ok = ((sec[0] == "joints" and sec[-1] in ("coulomb", "viscous"))
              or k in ("motor.resistance", "motor.iron_loss_resistance", "motor.inductance_d", "motor.inductance_q",
                       "motor.torque_constant", "motor.rotor_inertia", "drive.inverter_resistance",
                       "drive.igbt_loss_factor", "drive.load_independent_losses", "drive.capacitance",
                       "drive.dc_bus_peak_voltage", "transmission.inertia", "transmission.drag_torque")
              or (bodies and sec[0] == "bodies" and sec[-1] in ("mass", "inertia_about_origin", "inertia_at_com")
                  and k != "bodies.payload.mass"))
        if not ok:
            continue
        if v == 0 and k not in ZERO_SCALES:
            continue
        out.append((k, float(v)))
    return out


def sensitivities(problem, x, J, r, se, rig, traces, bodies=False):
    """Effect of each fixed parameter (per 1 % change) and of each motion start (per sample) on the
    identified values, in rig units and in reported standard errors; sorted, largest first.

    Linearised: ``dx = -A^-1 J^T dr`` with ``dr`` the change of the weighted
    residuals (a new simulation with the fixed parameter changed).
    """
    values = x * problem.scales
    Ainv = pinv_psd(J.T @ J)
    out = []
    columns = {}
    for key, v in fixed_candidates(rig, problem.keys, traces, bodies):
        dv = SENSITIVITY_STEP * (v if v != 0 else ZERO_SCALES[key])
        try:
            raw = problem.raw(values, extra={key: v + dv})
        except Infeasible as exc:
            out.append({"key": key, "label": label(key), "value": v, "unit": unit(key), "per": "1 %",
                        "effects": {}, "score": math.nan, "note": f"not evaluated: {exc}"})
            continue
        dr = problem.weigh(problem.runs, raw) - r
        columns[key] = dr
        dx = -Ainv @ (J.T @ dr)
        eff = {problem.keys[i]: {"delta": float(dx[i] * problem.scales[i]),
                                 "in_std_errors": float(dx[i] * problem.scales[i] / se[i]) if se[i] > 0 else math.inf}
               for i in range(len(x))}
        out.append({"key": key, "label": label(key), "value": v, "unit": unit(key),
                    "per": "1 %" if v != 0 else f"{dv:g} {unit(key)}", "effects": eff,
                    "score": max(abs(e["in_std_errors"]) for e in eff.values())})
    for i, run in enumerate(problem.runs):
        h = run.trace.sample_period
        starts = [rr.start + (h if rr is run else 0.0) for rr in problem.runs]
        dr = problem.weigh(problem.runs, problem.raw(values, starts=starts)) - r
        dx = -Ainv @ (J.T @ dr)
        eff = {problem.keys[j]: {"delta": float(dx[j] * problem.scales[j]),
                                 "in_std_errors": float(dx[j] * problem.scales[j] / se[j]) if se[j] > 0 else math.inf}
               for j in range(len(x))}
        se_start = run.motion_start.std_error
        out.append({"key": f"motion_start[{run.label}]", "label": f"motion start of {run.label}",
                    "value": run.start, "unit": "s", "per": f"1 sample ({h * 1e6:.4g} us)", "effects": eff,
                    "score": max(abs(e["in_std_errors"]) for e in eff.values()),
                    "note": f"its own standard error is {se_start * 1e6:.2g} us ({se_start / h:.3g} samples)"})
    out.sort(key=lambda d: -(d["score"] if math.isfinite(d["score"]) else -1.0))
    return out, columns


def rejection_reason(text):
    """A rejection reason without the numbers that change from point to point."""
    m = re.search(r"(the sampled \w+ loop is unstable|simulation diverged|[^:;]*unstable[^:;]*)", text)
    return m.group(1) if m else text[:120]


def condition_number(J):
    col = np.linalg.norm(J, axis=0)
    if not np.all(col > 0):
        return float("inf")
    return float(np.linalg.cond(J / col))


def fit_warnings(problem, sol, J, cov, values, se, weak, drops):
    """Warnings on the fit: convergence, correlations, conditioning, undetermined values, bounds, weak ones."""
    keys = problem.keys
    out = []
    if not sol.success or sol.status == 0:
        out.append(f"the least-squares solver stopped without converging ({sol.message}); raise max_nfev")
    corr = correlation_of(cov)
    for i in range(len(keys)):
        for j in range(i + 1, len(keys)):
            if abs(corr[i, j]) > CORRELATION_LIMIT:
                out.append(
                    f"{label(keys[i])} and {label(keys[j])} cannot be told apart by these traces (correlation "
                    f"{corr[i, j]:+.3f}): only a combination of them is determined; fix one, or add a run that "
                    "separates them"
                )
    cond = condition_number(J)
    if cond > CONDITION_LIMIT:
        out.append(f"the problem is ill-conditioned (condition number {cond:.3g} > {CONDITION_LIMIT:g})")
    for i, k in enumerate(keys):
        v, s = values[i], se[i]
        if (v != 0 and abs(s / v) > RELATIVE_ERROR_LIMIT) or (v == 0 and s > 0):
            out.append(f"{label(k)} is not determined by the data (std error {s:.3g} {unit(k)} against value {v:.4g})")
        tol = 1e-6 * problem.scales[i]
        if (np.isfinite(problem.lower[i]) and v - problem.lower[i] <= tol) or \
                (np.isfinite(problem.upper[i]) and problem.upper[i] - v <= tol):
            out.append(f"{label(k)} ended at its bound ({v:.4g} {unit(k)} in [{problem.lower[i]:.4g}, "
                       f"{problem.upper[i]:.4g}])")
    for i, d in drops.items():
        big = {j: m for j, m in d["moves"].items() if abs(m["in_std_errors"]) > 1.0}
        if big:
            moves = ", ".join(f"{label(keys[j])} {m['delta']:+.4g} {unit(keys[j])} ({m['in_std_errors']:+.1f} SE)"
                              for j, m in sorted(big.items(), key=lambda jm: -abs(jm[1]["in_std_errors"])))
            out.append(f"{label(keys[i])} is weakly determined ({'; '.join(weak[i])}): fixing it at "
                       f"{d['fixed_at']:.5g} {unit(keys[i])} moves {moves}")
    return out


__all__ = ["CORRELATION_LIMIT", "CONDITION_LIMIT", "WEAK_RELATIVE_ERROR", "WEAK_VIF", "WEAK_CORRELATION",
           "PULL_APART_Z", "GROUP_DETERMINES", "SENSITIVITY_STEP", "group_estimates", "pull_apart_warnings",
           "weak_parameters", "drop_effects", "add_effects", "fixed_candidates", "sensitivities", "fit_warnings",
           "condition_number", "rejection_reason"]
