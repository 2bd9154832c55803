"""Benchmark: the reduced-fidelity energy optimum with exact gradients against finite differences (issue #13).

The default optimisation (rig ``paper``, cost ``energy``, cubic, ``n = 10``:
14 free knots, one start, the default limits) on the reduced fidelity only
(``verify=False``: no multibody stage), once with ``gradients="exact"`` (the
tangent-linear kernel) and once with ``gradients="finite-difference"``
(central differences, ``2 n`` runs per gradient), each ``REPEATS`` times after
a warm-up that loads every compiled kernel; one core. Printed: the median wall
time of each, the speed-up, the optimal grid energies and their difference,
iterations and simulations. Targets: speed-up >= 4, the same optimum within
0.05 J.

    python studies/benchmark_gradients.py [OUT_DIR] [--rig RIG] [--repeats N]
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

TARGET_SPEEDUP = 4.0
TARGET_ENERGY_J = 0.05
REPEATS = 3


def _warm_up(rig):
    from prototype.optimize import optimize

    t0 = time.perf_counter()
    for g in ("exact", "finite-difference"):
        optimize(rig, progress=False, verify=False, max_iterations=2, gradients=g)
    return time.perf_counter() - t0


def main(out_dir="out/benchmark_gradients", rig="paper", repeats=REPEATS):
    from prototype.optimize import optimize

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    warm = _warm_up(rig)
    print(f"warm-up (load or compile the kernels): {warm:.1f} s")
    rows = {}
    for g in ("exact", "finite-difference"):
        walls, res = [], None
        for _ in range(repeats):
            t0 = time.perf_counter()
            res = optimize(rig, cost="energy", progress=False, verify=False, gradients=g)
            walls.append(time.perf_counter() - t0)
        sims = [h for h in res.history if h["stage"] == "optimize"]
        rows[g] = {
            "wall_s": statistics.median(walls), "walls_s": walls, "grid_energy_J": res.fun, "success": bool(res.success),
            "iterations": int(res.nit), "simulations": len(sims),
            "simulations_with_tangents": sum(1 for h in sims if h.get("tangent")),
            "message": res.message,
        }
    e, f = rows["exact"], rows["finite-difference"]
    speedup = f["wall_s"] / e["wall_s"]
    d_energy = abs(e["grid_energy_J"] - f["grid_energy_J"])
    print(f"\nreduced energy optimum, rig '{rig}', cubic n = 10 (14 knots), verify=False, median of {repeats}")
    print(f"{'gradients':18s} {'wall [s]':>9s} {'E opt [J]':>10s} {'iterations':>10s} {'simulations':>11s} "
          f"{'with tangents':>13s}")
    for g, r in rows.items():
        print(f"{g:18s} {r['wall_s']:9.2f} {r['grid_energy_J']:10.4f} {r['iterations']:10d} {r['simulations']:11d} "
              f"{r['simulations_with_tangents']:13d}")
    print(f"speed-up {speedup:.1f}x ({'meets' if speedup >= TARGET_SPEEDUP else 'MISSES'} >= {TARGET_SPEEDUP:g}x); "
          f"optima differ by {d_energy * 1e3:.2f} mJ ({'meets' if d_energy <= TARGET_ENERGY_J else 'MISSES'} "
          f"<= {TARGET_ENERGY_J * 1e3:g} mJ)")
    doc = {"rig": rig, "repeats": repeats, "warm_up_s": warm, "rows": rows, "speedup": speedup,
           "energy_difference_J": d_energy}
    (out / "benchmark_gradients.json").write_text(json.dumps(doc, indent=2) + "\n")
    return doc


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", default="out/benchmark_gradients")
    ap.add_argument("--rig", default="paper")
    ap.add_argument("--repeats", type=int, default=REPEATS)
    a = ap.parse_args()
    main(a.out, a.rig, a.repeats)
