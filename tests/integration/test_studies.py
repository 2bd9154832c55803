"""Every study script runs in quick mode through `prototype study` and writes its table, CSV and figures."""
from pathlib import Path

import pytest

from prototype.cli import ON_DEMAND, STUDIES, main as cli_main

ROOT = Path(__file__).resolve().parents[2]


def test_every_study_has_a_module_in_the_package():
    """The studies ship with the package (a plain install has no studies/ folder of a checkout)."""
    assert [s for s in STUDIES + ON_DEMAND if not (ROOT / "prototype" / "studies" / f"{s}.py").exists()] == []


#: the studies whose tables hold optima (and so a column of their status)
WITH_OPTIMA = ("breakpoints", "costs", "losses", "robustness")
#: what the status column may say (prototype.studies._common.optimum_status; "-" for Poly5, not an optimum)
STATUSES = {"converged", "NOT CONVERGED", "INFEASIBLE", "-"}


def _flags(folder):
    """The statuses in the optimum columns of every CSV table under ``folder`` (None: no such column)."""
    import csv

    found = None
    for path in folder.rglob("*.csv"):
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
        cols = [i for i, h in enumerate(rows[0]) if "optimum" in h and "[" not in h]
        if cols:
            found = (found or []) + [r[i] for r in rows[1:] for i in cols]
    return found


@pytest.mark.parametrize("name", STUDIES + ON_DEMAND)
def test_study_quick(name, tmp_path):
    """Each study writes its files; the exit status is 1 exactly when its table flags an optimum that did not
    converge or is infeasible (quick mode runs 6 SLSQP iterations: those optima are flagged), else 0."""
    code = cli_main(["study", name, "--quick", "--out", str(tmp_path)])
    files = {p.suffix for p in tmp_path.iterdir()}
    assert ".csv" in files and ".png" in files
    assert ".md" in files
    flags = _flags(tmp_path)
    if name in WITH_OPTIMA:
        assert flags and set(flags) <= STATUSES
        assert code == (1 if set(flags) - {"converged", "-"} else 0)
    else:
        assert flags is None and code == 0


def test_study_all_quick_writes_index(tmp_path):
    code = cli_main(["study", "all", "--quick", "--out", str(tmp_path)])
    index = (tmp_path / "index.md").read_text()
    for name in STUDIES:
        assert f"## {name}" in index and (tmp_path / name).is_dir()
    for name in ON_DEMAND:  # minutes long: run by name only
        assert f"## {name}" not in index and not (tmp_path / name).exists()
    flagged = set(_flags(tmp_path)) - {"converged", "-"}
    assert code == (1 if flagged else 0)
    assert ("did not converge or are infeasible" in index) == bool(flagged)


def test_robustness_corners_are_a_full_factorial():
    from prototype.studies import robustness as mod

    corners = mod.corners("paper")
    assert len(corners) == 8 and len({c[0] for c in corners}) == 8
    kt = [ov["motor.torque_constant"] for _, ov in corners]
    assert sorted(set(round(v, 9) for v in kt)) == [round(3.23 * 0.9, 9), round(3.23 * 1.1, 9)]


def test_payload_study_physics(tmp_path):
    from prototype.studies import payload as mod

    rows = mod.main(tmp_path, quick=True)["table"]
    (m0, ipk0, irms0, e0, E0, P0), (m1, ipk1, irms1, e1, E1, P1) = rows
    # a heavier slider needs more current, more energy and follows less closely
    assert m1 > m0 and ipk1 > ipk0 and irms1 > irms0 and E1 > E0 and P1 > P0 and e1 > e0
    assert (tmp_path / "payload.md").read_text().count("|") > 10


def test_machine_bus_study_physics(tmp_path):
    """On separate buses the settled cycle's energy does not depend on the phase (each axis repeats its own
    cycle); a shared bus never costs more than separate buses beyond the bus-voltage effect on the switching
    losses (1e-3, tests/integration/test_machine.py), and with the drives' own chopper (890 V: each 470 uF
    link stores its axis's braking energy, the bus stays below 585 V) no phase burns anything."""
    import numpy as np

    from prototype.studies import machine_bus as mod

    rows = np.array(mod.main(tmp_path, quick=True)["table"])
    for v_on in mod.CHOPPER_LEVELS_V:
        sub = rows[rows[:, 0] == v_on]
        assert np.ptp(sub[:, 3]) <= 1e-4 * sub[0, 3]
        assert np.all(sub[:, 2] <= sub[:, 3] * (1 + 1e-3))
    own = rows[rows[:, 0] == 890.0]
    assert np.all(own[:, 4] == 0.0) and np.all(own[:, 5] == 0.0)
    low = rows[rows[:, 0] == min(mod.CHOPPER_LEVELS_V)]
    assert np.min(low[:, 4]) < 0.1 * low[0, 5]  # some phase lets the shared bus use what separate buses burn


def _table(path):
    import numpy as np

    lines = path.read_text().splitlines()[1:]
    return np.array([[float(x) for x in line.split(",")[3:8]] for line in lines])  # the numbers, not the status


def test_study_with_workers_matches_in_process(tmp_path):
    """--workers runs the optimisations as a batch (worker processes, resumable store): same table.

    Same to 1e-8 relative, not bit for bit: the workers run single-threaded BLAS, the test process
    may not, and SLSQP's linear algebra then rounds differently (measured: 1e-10 relative).
    """
    import numpy as np

    from prototype.studies import _common

    def forget():  # the studies memoise optima in-process: start each run afresh
        _common._MEMO.clear()

    a, b = tmp_path / "a", tmp_path / "b"
    forget()
    code = cli_main(["study", "robustness", "--quick", "--out", str(a)])
    assert code == (1 if set(_flags(a)) - {"converged"} else 0)
    forget()
    assert cli_main(["study", "robustness", "--quick", "--workers", "2", "--out", str(b)]) == code
    assert _flags(b) == _flags(a)  # the same statuses from the batch's store
    ta, tb = _table(a / "robustness.csv"), _table(b / "robustness.csv")
    np.testing.assert_allclose(tb[:, :3], ta[:, :3], rtol=1e-8)  # energies [J]
    np.testing.assert_allclose(tb[:, 3:], ta[:, 3:], atol=1e-5)  # differences of them [%]
    assert (b / "robustness.db").exists()
    first = (b / "robustness.csv").read_text()
    # a second run resumes from the store: nothing is optimised again, the table is bit-identical
    forget()
    assert cli_main(["study", "robustness", "--quick", "--workers", "2", "--out", str(b)]) == code
    assert (b / "robustness.csv").read_text() == first
