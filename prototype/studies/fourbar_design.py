"""Study: the link lengths of the four-bar pusher (rig ``fourbar``) for the least grid energy, same task.

The task is the bundled rig's in output coordinates: the pusher's 179.2 mm
push from the crank-rocker's stretched limit position, the same timing (0.12 s
push, 0.01 s dwell, 0.12 s return at 500 rpm) and the same product drag. The
crank length ``a`` (``bodies.crank.points.pin.y``, 80 mm bundled) and the
coupler length ``b`` (``bodies.coupler.points.b.y``, 280 mm) are varied; the
poses are re-assembled for each design, the input angles of the task follow
by inverse position analysis. A design whose rocker cannot swing the pusher
through the stroke (a too short crank, a coupler that locks) is infeasible.
The links keep their cross-sections: mass in proportion to the length,
inertia about the centre of gravity with its cube, the centre of gravity
along the link (a uniform bar's scaling of the mesh values). Each design gets
its own optimal motion (reduced, cubic n = 8 in the search), the best and the
bundled design are verified on the multibody prototype with the task motion
and their own optimal motion (n = 10).

Writes ``fourbar_design.md`` and the design run (``design.json``,
``best_rig.toml``, ``map.png`` ...) in ``design/``.

    prototype study fourbar_design --out OUT_DIR [--quick]
    python -m prototype.studies.fourbar_design OUT_DIR [--quick]
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from prototype import plots
from prototype.design import DesignProblem, DesignVariable, run_design
from prototype.rig import load_rig

#: bundled link lengths [m] (rig fourbar)
CRANK, COUPLER = 0.080, 0.280
BOUNDS = {"bodies.crank.points.pin.y": (0.075, 0.140), "bodies.coupler.points.b.y": (0.25, 0.36)}


def link_scaling(rig):
    """``derive(values)``: the crank's and coupler's mass properties scaled with their lengths (uniform bar)."""
    props = rig.body_properties
    spec = rig.bodies
    base = {"crank": ("bodies.crank.points.pin.y", CRANK), "coupler": ("bodies.coupler.points.b.y", COUPLER)}

    def derive(values):
        out = {}
        for body, (key, l0) in base.items():
            s = values.get(key, l0) / l0
            bp = props[body]
            out[f"bodies.{body}.density"] = spec[body].density * s  # the mesh's volume: mass in proportion
            out[f"bodies.{body}.inertia_at_com"] = bp.inertia_at_com * s ** 3
            out[f"bodies.{body}.center_of_mass"] = [bp.com[0], bp.com[1] * s]
        return out

    return derive


def main(out_dir, quick=False, workers=None, scheduler=None):
    t_start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if quick and workers is None and scheduler is None:
        workers = 0  # the quick version's few short cases: in this process (no worker start-up)
    rig = load_rig("fourbar")
    variables = [DesignVariable(k, *b) for k, b in BOUNDS.items()]
    problem = DesignProblem(rig, variables, cost="energy", motion="fixed" if quick else "optimal",
                            derive=link_scaling(rig))
    result = run_design(problem, "local" if quick else "global", 6 if quick else 40, out=out / "design",
                        workers=workers, scheduler=scheduler, seed=0, progress=True, verify=not quick)
    d = result.to_dict()
    v = result.verification
    rows = []
    for which, e in (("bundled (a 80 mm, b 280 mm)", result.original), ("best", result.best)):
        key = "original" if which.startswith("bundled") else "best"
        task = (v.get(key) or {}).get("fixed") or {}
        opt = (v.get(key) or {}).get("optimal") or {}
        vals = e.values
        rows.append([which, vals["bodies.crank.points.pin.y"] * 1e3, vals["bodies.coupler.points.b.y"] * 1e3,
                     problem.rig_for(vals).cycle.rise_deg, task.get("grid_energy_J", e.cost if quick else None),
                     opt.get("grid_energy_J"), task.get("peak_grid_power_W"), opt.get("peak_grid_power_W")])
    header = ["design", "crank a [mm]", "coupler b [mm]", "crank rise [deg]", "Poly5 grid energy [J]",
              "optimal-motion grid energy [J]", "Poly5 peak grid power [W]", "optimal-motion peak grid power [W]"]
    fmt = ["{}", "{:.2f}", "{:.2f}", "{:.2f}", "{:.3f}", "{:.3f}", "{:.0f}", "{:.0f}"]
    lines = [f"# Four-bar link-length study (rig fourbar{', quick' if quick else ''})", "",
             "Same task: the pusher's 179.2 mm push from the stretched limit position, same timing and product "
             "drag; links scaled as uniform bars.", "",
             "| " + " | ".join(header) + " |", "|---|" + "---:|" * (len(header) - 1)]
    for r in rows:
        lines.append("| " + " | ".join("-" if x is None else f.format(x) for f, x in zip(fmt, r)) + " |")
    c = d["counts"]
    lines += ["", f"{c['evaluated']} designs evaluated: {c['feasible']} feasible, {c['infeasible']} infeasible "
                  "(the stroke not reached or the linkage not assembled), "
                  f"{c['failed']} failed, {c['limits']} breaking a limit."]
    for name, comp in d["comparison"].items():
        if comp["change_pct"] is not None:
            lines.append(f"- {name.replace('_', ' ')}: {comp['value']:.3f} against {comp['reference']:.3f} J "
                         f"({comp['change_pct']:+.1f} %)")
    s = d["surrogate"]
    if s.get("loo_rmse") is not None:
        lines.append(f"- Surrogate ({s['points']} points): leave-one-out RMSE {s['loo_rmse']:.3g} J "
                     f"({100 * s['loo_rmse_of_range']:.1f} % of the range {s['cost_range'][0]:.2f}-"
                     f"{s['cost_range'][1]:.2f} J), largest {s['loo_max_abs']:.3g} J.")
    walls = {**result.wall_time_s, "study_s": time.perf_counter() - t_start}
    lines += ["", "Wall time: " + ", ".join(f"{k} {x:.0f} s" for k, x in walls.items()) + ".", "",
              "![map](map.png)", "", "[design run](design/design.md)", ""]
    (out / "fourbar_design.md").write_text("\n".join(lines))
    with open(out / "fourbar_design.csv", "w") as fh:
        fh.write(",".join(header) + "\n")
        for r in rows:
            fh.write(",".join("" if x is None else (f'"{x}"' if isinstance(x, str) else repr(x)) for x in r) + "\n")
    plots.design_figures(result, result.surrogate.get("_surrogate"), out)  # cost_*.png, map.png here too
    return {"rows": rows, "result": result, "wall_time_s": walls}


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit("usage: python -m prototype.studies.fourbar_design OUT_DIR [--quick]")
    main(sys.argv[1], quick="--quick" in sys.argv)
