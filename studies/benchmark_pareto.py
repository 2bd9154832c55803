"""Benchmark: a 10-point energy / peak-power Pareto front of the paper rig on 2 workers (issue #13).

``prototype pareto --rig paper --points 10 --workers 2 --out DIR`` as a user runs
it (in this process, after a warm-up that loads the compiled kernels here; the
two worker processes start and load theirs within the timed run). Printed: the
wall time split into the two single-objective optima and the sweep, and the
front. Target: <= 60 s.

    python studies/benchmark_pareto.py [OUT_DIR] [--rig RIG] [--points N] [--workers N]
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

TARGET_S = 60.0


def main(out_dir="out/benchmark_pareto", rig="paper", points=10, workers=2):
    from prototype import cli
    from prototype.optimize import optimize

    out = Path(out_dir)
    t0 = time.perf_counter()
    optimize(rig, progress=False, verify=False, max_iterations=2)
    print(f"warm-up (load the kernels in this process): {time.perf_counter() - t0:.1f} s")
    t0 = time.perf_counter()
    code = cli.main(["pareto", "--rig", rig, "--points", str(points), "--workers", str(workers), "--quiet",
                     "--out", str(out)])
    wall = time.perf_counter() - t0
    doc = json.loads((out / "pareto.json").read_text())
    print(f"\n{points}-point front of rig '{rig}' on {workers} worker(s): {wall:.1f} s in all "
          f"(optima {doc['timing_s']['optima_s']:.1f} s, sweep {doc['timing_s']['sweep_s']:.1f} s); exit {code}; "
          f"{'meets' if wall <= TARGET_S else 'MISSES'} the {TARGET_S:g} s target")
    (out / "benchmark.json").write_text(json.dumps({"wall_s": wall, "exit_code": code, "timing_s": doc["timing_s"]},
                                                   indent=2) + "\n")
    return wall


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", default="out/benchmark_pareto")
    ap.add_argument("--rig", default="paper")
    ap.add_argument("--points", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()
    main(a.out, a.rig, a.points, a.workers)
