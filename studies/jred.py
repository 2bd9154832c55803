"""Study: reduced inertia J_red and its derivative over the crank angle.

Writes ``jred.csv`` (crank angle [deg], J_red [kg m^2], dJ_red/dtheta
[kg m^2/rad]) and ``jred.png`` (two y-axes) for the rig given.

    python studies/jred.py OUT_DIR [RIG]      or      prototype jred --rig RIG --out OUT_DIR
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from prototype import load_rig
from prototype import plots
from prototype.mechanism import kinematics as kin


def main(out_dir, quick=False, rig="paper"):
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    r = load_rig(rig)
    theta_deg = np.linspace(0.0, 360.0, 181 if quick else 721)
    j, dj = kin.reduced_inertia(np.radians(theta_deg), r.mechanism_parameters())
    np.savetxt(out / "jred.csv", np.column_stack([theta_deg, j, dj]), delimiter=",", fmt="%.9g",
               header="crank_angle [deg],J_red [kg m^2],dJ_red_dtheta [kg m^2/rad]", comments="")
    plots.jred_figure(theta_deg, j, dj, out / "jred.png", rig_name=r.name)
    i_min, i_max = int(np.argmin(j)), int(np.argmax(j))
    (out / "jred.md").write_text("\n".join([
        f"# Reduced inertia J_red (rig {r.name})", "",
        "| | crank angle [deg] | J_red [kg m^2] |", "|---:|---:|---:|",
        f"| minimum | {theta_deg[i_min]:.1f} | {j[i_min]:.5g} |",
        f"| maximum | {theta_deg[i_max]:.1f} | {j[i_max]:.5g} |", "",
        f"max |dJ_red/dtheta| = {np.max(np.abs(dj)):.4g} kg m^2/rad", "", "![J_red](jred.png)", ""]))
    return {"J_red_min_kg_m2": float(j.min()), "J_red_max_kg_m2": float(j.max())}


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit("usage: python studies/jred.py OUT_DIR [RIG]")
    print(main(sys.argv[1], rig=sys.argv[2] if len(sys.argv) > 2 else "paper"))
