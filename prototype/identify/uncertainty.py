"""Standard errors of an identification that survive correlated residuals (linear algebra at the solution).

All are computed at the solution from the weighted Jacobian ``J`` and
residuals ``r`` (:func:`combine_errors`), all reported, the largest used:
``classical`` ``s^2 (J^T J)^-1`` (independent residuals assumed: too small
for sampled signals, shown for comparison, :func:`cov_classical`);
``n_eff``: the sandwich covariance with each block's residual correlation
(``tau``, :func:`cov_neff`); ``bootstrap``: a moving-block bootstrap over
contiguous time blocks of every run (all signals of a block together;
linearised at the solution: one Gauss-Newton step per replicate,
:func:`cov_bootstrap`); ``between_runs``: the spread of separate fits of each
run (standard error of their mean, :func:`between_runs_fits`), where a run
alone determines the parameter. All are conditional on the parameters held
fixed. Statistics: docs/physics.md section 14.
"""
from __future__ import annotations

import math

import numpy as np

from .problem import Infeasible, lsq_pass
from .request import BOOTSTRAP_REPLICATES, label

#: the bootstrap's block length in integrated correlation times of the residuals
BOOTSTRAP_BLOCK_TAUS = 5.0
#: a parameter is not determined (by the data, or by a run alone) above this relative standard error
RELATIVE_ERROR_LIMIT = 0.5
#: the standard errors an identification reports, and what each assumes
METHODS = {
    "classical": "classical s^2 (J^T J)^-1 (independent residuals: too small, for comparison)",
    "n_eff": "covariance inflated by each block's effective sample size (residual autocorrelation)",
    "bootstrap": "block bootstrap over contiguous time blocks",
    "between_runs": "spread between separate fits of each run (standard error of their mean)",
}


def pinv_psd(A):
    """Pseudo-inverse of a symmetric positive semi-definite matrix (eigenvalues below 1e-12 of the largest: 0)."""
    A = 0.5 * (A + A.T)
    w, V = np.linalg.eigh(A)
    top = float(w.max()) if w.size else 0.0
    keep = w > 1e-12 * max(top, 1e-300)
    inv_w = np.where(keep, 1.0 / np.where(keep, w, 1.0), 0.0)
    return (V * inv_w) @ V.T


def layout(runs):
    """Per residual of the stacked vector: its block number and its (global) bootstrap time block."""
    block, tblock = [], []
    nb = 0
    offset = 0
    for r in runs:
        tb = r.time_block if r.time_block is not None else np.zeros(r.rows.size, dtype=int)
        for b in r.blocks:
            block.append(np.full(b.pos.size, nb))
            nb += 1
            tblock.append(tb[b.pos] + offset)
        offset += int(tb.max()) + 1
    return np.concatenate(block), np.concatenate(tblock)


def all_blocks(runs):
    return [b for r in runs for b in r.blocks]


def cov_classical(J, r, runs):
    """``s^2 (J^T J)^-1`` with the weights ``1 / sigma`` only: residuals taken as independent (too small for
    correlated residuals; shown for comparison). ``J``, ``r``: weighted Jacobian and residuals of the fit."""
    block, _ = layout(runs)
    f = np.array([b.factor for b in all_blocks(runs)])[block]
    Js, rs = J / f[:, None], r / f
    dof = max(r.size - J.shape[1], 1)
    s2 = float(rs @ rs) / dof
    return s2 * pinv_psd(Js.T @ Js)


def cov_neff(J, r, runs):
    """Sandwich covariance ``A^-1 (sum_b tau_b v_b J_b^T J_b) A^-1``, ``A = J^T J``.

    ``v_b``: mean square weighted residual of block ``b``, ``tau_b`` its
    integrated autocorrelation time: a block of ``n`` correlated residuals
    carries the information of ``n / tau_b`` independent ones (valid when the
    Jacobian varies slowly over the correlation time).
    """
    block, _ = layout(runs)
    blocks = all_blocks(runs)
    Ainv = pinv_psd(J.T @ J)
    meat = np.zeros_like(Ainv)
    for i, b in enumerate(blocks):
        sel = block == i
        if not np.any(sel):
            continue
        Jb, rb = J[sel], r[sel]
        v = float(rb @ rb) / rb.size
        meat += b.tau * v * (Jb.T @ Jb)
    return Ainv @ meat @ Ainv


def bootstrap_block_length(runs) -> tuple:
    """Length of the bootstrap blocks [s] and a note when it had to be shortened.

    :data:`BOOTSTRAP_BLOCK_TAUS` times the longest residual correlation time
    of any block, at least three filter windows and 20 samples; at most an
    eighth of the shortest run (so that every run has 8 blocks or more).
    """
    h = max(r.trace.sample_period for r in runs)
    tau = max((b.tau * r.trace.sample_period for r in runs for b in r.blocks), default=h)
    filt = max((b.n_f * r.trace.sample_period for r in runs for b in r.blocks), default=h)
    want = max(BOOTSTRAP_BLOCK_TAUS * tau, 3.0 * filt, 20.0 * h)
    shortest = min(float(np.ptp(r.trace.time[r.rows])) for r in runs)
    cap = shortest / 8.0
    note = None
    if want > cap:
        note = (f"bootstrap blocks shortened to {cap * 1e3:.3g} ms (wanted {want * 1e3:.3g} ms: {BOOTSTRAP_BLOCK_TAUS:g} "
                f"residual correlation times): blocks shorter than the correlation make the bootstrap error too small; "
                "the n_eff error does not have this limit")
        want = cap
    return want, note


def cov_bootstrap(J, r, runs, replicates=BOOTSTRAP_REPLICATES, seed=0):
    """Moving-block bootstrap over contiguous time blocks, linearised at the solution.

    Every run is cut into contiguous time blocks (:func:`time_blocks`; every
    signal of a block together, so the correlation between signals is kept);
    a replicate draws each run's blocks with replacement, and its estimate is
    one Gauss-Newton step from the solution, ``-(sum c_k A_k)^-1 sum c_k g_k``
    with ``A_k = J_k^T J_k``, ``g_k = J_k^T r_k`` of block ``k`` drawn ``c_k``
    times. Returns ``(covariance, replicates)``.
    """
    _, tblock = layout(runs)
    n = J.shape[1]
    K = int(tblock.max()) + 1
    A = np.zeros((K, n, n))
    g = np.zeros((K, n))
    for k in range(K):
        sel = tblock == k
        if np.any(sel):
            A[k] = J[sel].T @ J[sel]
            g[k] = J[sel].T @ r[sel]
    # blocks of each run
    groups = []
    off = 0
    for run in runs:
        nk = int(run.time_block.max()) + 1
        groups.append(np.arange(off, off + nk))
        off += nk
    rng = np.random.default_rng(seed)
    C = np.zeros((replicates, K))
    for idx in groups:
        draws = rng.integers(0, idx.size, size=(replicates, idx.size))
        for j in range(idx.size):
            np.add.at(C, (np.arange(replicates), idx[draws[:, j]]), 1.0)
    As = np.einsum("bk,kij->bij", C, A)
    gs = C @ g
    ridge = 1e-12 * np.trace(A.sum(axis=0)) / max(n, 1)
    As = As + ridge * np.eye(n)[None]
    steps = -np.linalg.solve(As, gs[..., None])[..., 0]
    full = -np.linalg.solve(A.sum(axis=0) + ridge * np.eye(n), g.sum(axis=0))
    dev = steps - full
    return (dev.T @ dev) / max(replicates - 1, 1), replicates


def std_of(cov):
    return np.sqrt(np.clip(np.diag(cov), 0.0, None))


def correlation_of(cov):
    s = std_of(cov)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = cov / np.outer(s, s)
    return np.nan_to_num(c)


def time_blocks(run, length):
    """Bootstrap block index of every compared row of a run (contiguous blocks of ``length`` [s])."""
    t = run.trace.time[run.rows]
    k = np.floor((t - t[0]) / length).astype(int)
    # the last block, if short, joins the one before
    n = int(k.max()) + 1
    if n > 1 and np.count_nonzero(k == n - 1) < 0.5 * length / run.trace.sample_period:
        k[k == n - 1] = n - 2
    return k


def between_runs_fits(problem, x, J, max_nfev, diff_step, say):
    """Separate fit of each run (from the joint solution). Returns ``(values per run, std errors per run,
    determined per run)``; a run alone determines a parameter when its n_eff relative error is below
    :data:`RELATIVE_ERROR_LIMIT` and the fit does not end at a bound."""
    vals, ses, det = [], [], []
    row0 = 0
    for r in problem.runs:
        n = sum(b.pos.size for b in r.blocks)
        Jr = J[row0:row0 + n]
        row0 += n
        try:
            sol = lsq_pass(problem, x, max(8, max_nfev // 3), diff_step, runs=[r])
            xr = sol.x
        except Infeasible:
            xr = np.full_like(x, np.nan)
        v = xr * problem.scales
        rr = problem.residual(x, [r])
        s = std_of(cov_neff(Jr, rr, [r])) * problem.scales
        lb, ub = problem.lower, problem.upper
        with np.errstate(invalid="ignore", divide="ignore"):
            rel = s / np.abs(v)
        at_bound = (np.abs(v - lb) <= 1e-6 * problem.scales) | (np.abs(ub - v) <= 1e-6 * problem.scales)
        ok = np.isfinite(v) & (rel < RELATIVE_ERROR_LIMIT) & ~at_bound
        vals.append(v)
        ses.append(s)
        det.append(ok)
        say(f"  run {r.label} alone: " + ", ".join(f"{label(k)} = {vi:.5g}" for k, vi in zip(problem.keys, v)))
    return np.array(vals), np.array(ses), np.array(det)


def combine_errors(problem, x, J, r, bootstrap, seed, between):
    """All standard errors [rig units] and the covariance used: ``(errors dict, reported, covariance, notes)``.

    ``between``: ``(values, std_errors, determined)`` per run or None.
    """
    sc = problem.scales
    notes = []
    c_cls = cov_classical(J, r, problem.runs)
    c_neff = cov_neff(J, r, problem.runs)
    errors = {"classical": std_of(c_cls) * sc, "n_eff": std_of(c_neff) * sc}
    if bootstrap:
        length, note = bootstrap_block_length(problem.runs)
        for run in problem.runs:
            run.time_block = time_blocks(run, length)
        c_boot, b = cov_bootstrap(J, r, problem.runs, bootstrap, seed)
        errors["bootstrap"] = std_of(c_boot) * sc
        notes.append(f"block bootstrap: {b} replicates of {sum(int(rr.time_block.max()) + 1 for rr in problem.runs)} "
                     f"contiguous blocks of {length * 1e3:.3g} ms (linearised at the solution)")
        if note:
            notes.append(note)
    if between is not None:
        vals, _, det = between
        spread = np.full(len(x), np.nan)
        for i in range(len(x)):
            v = vals[det[:, i], i]
            if v.size >= 2:
                spread[i] = float(np.std(v, ddof=1) / math.sqrt(v.size))
        errors["between_runs"] = spread
    stack = np.vstack([e for e in errors.values()])
    reported = np.nanmax(stack, axis=0)
    # the covariance of the report: the n_eff one scaled up to the reported errors (its correlations kept)
    base = std_of(c_neff) * sc
    with np.errstate(invalid="ignore", divide="ignore"):
        f = np.where(base > 0, reported / base, 1.0)
    cov = c_neff * np.outer(f, f)
    return errors, reported, cov, notes


__all__ = ["BOOTSTRAP_BLOCK_TAUS", "RELATIVE_ERROR_LIMIT", "METHODS", "cov_classical", "cov_neff", "cov_bootstrap",
           "bootstrap_block_length", "between_runs_fits", "combine_errors", "std_of", "correlation_of", "pinv_psd"]
