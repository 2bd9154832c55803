"""Every study script runs in quick mode through `prototype study` and writes its table, CSV and figures."""
from pathlib import Path

import pytest

from prototype.cli import STUDIES, main as cli_main

ROOT = Path(__file__).resolve().parents[2]


def test_every_study_has_a_script():
    assert [s for s in STUDIES if not (ROOT / "studies" / f"{s}.py").exists()] == []


@pytest.mark.parametrize("name", STUDIES)
def test_study_quick(name, tmp_path):
    assert cli_main(["study", name, "--quick", "--out", str(tmp_path)]) == 0
    files = {p.suffix for p in tmp_path.iterdir()}
    assert ".csv" in files and ".png" in files
    assert ".md" in files


def test_study_all_quick_writes_index(tmp_path):
    assert cli_main(["study", "all", "--quick", "--out", str(tmp_path)]) == 0
    index = (tmp_path / "index.md").read_text()
    for name in STUDIES:
        assert f"## {name}" in index and (tmp_path / name).is_dir()


def test_robustness_corners_are_a_full_factorial():
    from importlib import util

    spec = util.spec_from_file_location("robustness_study", ROOT / "studies" / "robustness.py")
    mod = util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    corners = mod.corners("paper")
    assert len(corners) == 8 and len({c[0] for c in corners}) == 8
    kt = [ov["motor.torque_constant"] for _, ov in corners]
    assert sorted(set(round(v, 9) for v in kt)) == [round(3.23 * 0.9, 9), round(3.23 * 1.1, 9)]


def test_payload_study_physics(tmp_path):
    from importlib import util

    spec = util.spec_from_file_location("payload_study", ROOT / "studies" / "payload.py")
    mod = util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    rows = mod.main(tmp_path, quick=True)["table"]
    (m0, ipk0, irms0, e0, E0, P0), (m1, ipk1, irms1, e1, E1, P1) = rows
    # a heavier slider needs more current, more energy and follows less closely
    assert m1 > m0 and ipk1 > ipk0 and irms1 > irms0 and E1 > E0 and P1 > P0 and e1 > e0
    assert (tmp_path / "payload.md").read_text().count("|") > 10


def _table(path):
    import numpy as np

    lines = path.read_text().splitlines()[1:]
    return np.array([[float(x) for x in line.split(",")[3:]] for line in lines])


def test_study_with_workers_matches_in_process(tmp_path):
    """--workers runs the optimisations as a batch (worker processes, resumable store): same table.

    Same to 1e-8 relative, not bit for bit: the workers run single-threaded BLAS, the test process
    may not, and SLSQP's linear algebra then rounds differently (measured: 1e-10 relative).
    """
    import sys

    import numpy as np

    def forget():  # the studies memoise optima in-process: start each run afresh
        if "_common" in sys.modules:
            sys.modules["_common"]._MEMO.clear()

    a, b = tmp_path / "a", tmp_path / "b"
    forget()
    assert cli_main(["study", "robustness", "--quick", "--out", str(a)]) == 0
    forget()
    assert cli_main(["study", "robustness", "--quick", "--workers", "2", "--out", str(b)]) == 0
    ta, tb = _table(a / "robustness.csv"), _table(b / "robustness.csv")
    np.testing.assert_allclose(tb[:, :3], ta[:, :3], rtol=1e-8)  # energies [J]
    np.testing.assert_allclose(tb[:, 3:], ta[:, 3:], atol=1e-5)  # differences of them [%]
    assert (b / "robustness.db").exists()
    first = (b / "robustness.csv").read_text()
    # a second run resumes from the store: nothing is optimised again, the table is bit-identical
    forget()
    assert cli_main(["study", "robustness", "--quick", "--workers", "2", "--out", str(b)]) == 0
    assert (b / "robustness.csv").read_text() == first
