"""Rig files: loading, bundled variants, validation errors (one line, file + key + value)."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from prototype.cli import main as cli_main
from prototype.errors import RigError
from prototype.rig import bundled_rigs, consistency_report, load_rig

RIGS = Path(__file__).resolve().parents[2] / "prototype" / "rigs"
MESHES = Path(__file__).resolve().parents[2] / "meshes" / "paper_rig"


def test_bundled_rigs_exist_and_load():
    assert {"paper", "paper-published", "paper-cad"} <= set(bundled_rigs())
    paper = load_rig("paper")
    assert paper.linkage.crank_length == 0.138 and paper.linkage.rod_length == 0.387
    assert paper.controller.velocity_integral_gain == 2600.0
    assert paper.drive.load_independent_losses == 29.0
    assert load_rig("paper-published").controller.velocity_integral_gain == 26000.0
    # published overrides on 'paper', mesh values on 'paper-cad'
    assert paper.crank.inertia_about_origin() == pytest.approx(4.39e-3, rel=1e-12)
    assert paper.rod.inertia_at_com == 2.27e-2
    cad = load_rig("paper-cad")
    assert cad.rod.sources["inertia"] == "mesh" and cad.crank.sources["inertia"] == "mesh"
    # the crank mesh was designed to give the published J_cO: within 5 %
    assert cad.crank.inertia_about_origin() == pytest.approx(4.39e-3, rel=0.05)


def test_rig_by_path_equals_bundled_name():
    a = load_rig("paper")
    b = load_rig(str(RIGS / "paper.toml"))
    assert np.array_equal(a.mechanism_parameters(), b.mechanism_parameters())


def test_consistency_report_flags_published_rod_inertia():
    rows = {r["body"]: r for r in consistency_report(load_rig("paper"))}
    assert any("physically impossible" in f for f in rows["rod"]["flags"])
    assert not any("physically impossible" in f for f in rows["crank"]["flags"])
    rows_cad = {r["body"]: r for r in consistency_report(load_rig("paper-cad"))}
    assert rows_cad["rod"]["flags"] == []


def test_payload_and_overrides():
    rig = load_rig("paper").with_payload(1.0)
    p0 = load_rig("paper").mechanism_parameters()
    p1 = rig.mechanism_parameters()
    from prototype.mechanism import kinematics as kin

    assert p1[kin.P_MS] - p0[kin.P_MS] == pytest.approx(1.0)
    r2 = load_rig("paper").with_overrides({"motor.torque_constant": 3.5, "payload.mass": 0.5})
    assert r2.motor.torque_constant == 3.5 and r2.payload_mass == 0.5
    with pytest.raises(RigError, match="torque_constant"):
        load_rig("paper").with_overrides({"motor.torque_constant": -1.0})
    with pytest.raises(RigError, match="not a parameter"):
        load_rig("paper").with_overrides({"motr.torque_constant": 1.0})


def _write_variant(tmp_path, old, new, name="bad.toml"):
    text = (RIGS / "paper.toml").read_text()
    assert old in text, old
    text = text.replace(old, new)
    # mesh paths relative to the copied file
    text = text.replace("../../meshes/paper_rig/", str(MESHES) + "/")
    path = tmp_path / name
    path.write_text(text)
    return path


BAD_CASES = [
    # (old text, new text, fragments the message must contain)
    ("crank_viscous = 0.036", "crank_viscus = 0.036", ["crank_viscus", "unknown key", "allowed keys"]),
    ("resistance = 0.68 ", "# removed ", ["resistance", "missing required key"]),
    ("mass = 0.24 ", "mass = -0.24 ", ["mass", "-0.24", "must be > 0"]),
    ("crank_length = 0.138 ", "crank_length = 0.0 ", ["crank_length", "0.0", "must be > 0"]),
    ("rod_length = 0.387 ", "rod_length = 0.1 ", ["rod_length", "0.1", "must be > crank_length"]),
    ('capacitance = 470e-6', 'capacitance = "big"', ["capacitance", "'big'", "must be a number"]),
]


@pytest.mark.parametrize("old,new,fragments", BAD_CASES)
def test_bad_rig_gives_clear_error(tmp_path, old, new, fragments):
    path = _write_variant(tmp_path, old, new)
    with pytest.raises(RigError) as info:
        load_rig(str(path))
    msg = str(info.value)
    assert str(path) in msg and "\n" not in msg
    for frag in fragments:
        assert frag in msg, msg


def _box_stl(path, scale=1.0, drop_face=False):
    box = trimesh.creation.box(extents=[0.03 * scale, 0.02 * scale, 0.01 * scale])
    if drop_face:
        box = trimesh.Trimesh(vertices=box.vertices, faces=box.faces[:-1], process=False)
    box.export(path)
    return path


def test_mesh_errors_reach_the_rig(tmp_path):
    leaky = _box_stl(tmp_path / "leaky.stl", drop_face=True)
    path = _write_variant(tmp_path, 'mesh = "../../meshes/paper_rig/slider.stl"', f'mesh = "{leaky}"')
    with pytest.raises(RigError, match="watertight"):
        load_rig(str(path))
    path = _write_variant(tmp_path, 'mesh = "../../meshes/paper_rig/slider.stl"', 'mesh = "/nonexistent/slider.stl"')
    with pytest.raises(RigError, match="does not exist|not found|no such"):
        load_rig(str(path))
    mm = _box_stl(tmp_path / "mm.stl", scale=1000.0)  # coordinates in millimetres
    path = _write_variant(tmp_path, 'mesh = "../../meshes/paper_rig/slider.stl"', f'mesh = "{mm}"')
    with pytest.raises(RigError, match="millimetres"):
        load_rig(str(path))


def test_unknown_rig_name():
    with pytest.raises(RigError, match="bundled rigs"):
        load_rig("no-such-rig")


def test_cli_bad_rig_one_line_exit_2_no_traceback(tmp_path):
    path = _write_variant(tmp_path, "crank_viscous = 0.036", "crank_viscus = 0.036")
    proc = subprocess.run([sys.executable, "-m", "prototype.cli", "rig", str(path)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "crank_viscus" in lines[0] and lines[0].startswith("prototype: error:")


def test_cli_simulate_bad_rig_writes_nothing(tmp_path, capsys):
    path = _write_variant(tmp_path, "rod_length = 0.387 ", "rod_length = 0.1 ")
    out = tmp_path / "out"
    assert cli_main(["simulate", "--rig", str(path), "--fidelity", "reduced", "--out", str(out)]) == 2
    assert not out.exists()
    assert "rod_length" in capsys.readouterr().err


def test_cli_mesh_json_crank_inertia(capsys):
    import json

    assert cli_main(["mesh", str(MESHES / "crank.stl"), "--mass", "0.54", "--about", "0", "0", "0", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["mass_kg"] == pytest.approx(0.54)
    assert rep["inertia_about_point_kg_m2"][2][2] == pytest.approx(4.39e-3, rel=0.05)
    assert rep["watertight"] is True
