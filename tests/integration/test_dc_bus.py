"""The DC bus stays physical over extreme capacitances and payloads (issue #10, docs/physics.md section 5).

Sweep: capacitance 1e-6 .. 1 F (7 values, one per decade) x payload 0, 1, 5 kg on
the paper rig, Poly5 cycle, reduced fidelity. Before the envelope clamp, 2e-5 F
with 1 kg reached 1183 V (chopper at 890 V) and a 70 kW grid peak.

Bounds, and their tolerances
----------------------------
* Lower: a six-pulse bridge holds the bus at or above its output envelope,
  minimum ``v_dc_up cos 30 deg``. The kernel clamps the capacitor energy at
  the end of every sub-step, and ``v_dc`` is logged at sub-step boundaries,
  so the bound holds to the rounding of ``sqrt(2 E / C)``: 1e-9 relative.
* Upper: the chopper holds the bus at ``v_on_R``. Physically the bus could
  overshoot by one step's worth of regenerated energy,
  ``dV = max(-P_inv) h / (C v_on_R)``; the kernel drains within the sub-step,
  so the logged voltage meets the tighter bound ``v_on_R`` (1e-9 relative).
  Both are asserted.
* ``P_el >= 0``: the rectifier is passive; every sub-step's grid energy is
  ``max(E_load - E_cand, 0)``: exact.
* No drain while the bus is below ``v_on_R``: with one sub-step per step (step
  62.5 us) every step with drained energy must end with the bus at ``v_on_R``
  (1e-9 relative). With two sub-steps per step the drain could sit in the first
  sub-step and the bus move off ``v_on_R`` in the second, so the exact check
  needs the sub-step grid.
* Ledger: 0.5 % of the grid energy (docs/physics.md section 8); measured <= 1.2e-6.
"""

import math

import numpy as np
import pytest

from prototype import Simulation, load_rig

CAPACITANCES = np.logspace(-6, 0, 7)  # [F]
PAYLOADS = (0.0, 1.0, 5.0)  # [kg]
LEDGER_RTOL = 5e-3
ROUNDING = 1e-9

RIG = load_rig("paper")
V_UP = RIG.drive.dc_bus_peak_voltage
V_ON = RIG.drive.chopper_on_voltage
V_MIN = math.sqrt(3.0) / 2.0 * V_UP


def _run(capacitance, payload, **grid):
    rig = RIG.with_payload(payload).with_overrides({"drive.capacitance": float(capacitance)})
    sim = Simulation(rig, fidelity="reduced", **grid)
    try:
        return sim.run()
    finally:
        sim.close()


@pytest.fixture(scope="module")
def sweep():
    """{(C, m): Result} of the whole sweep, and the extremes (printed with -s)."""
    out = {(c, m): _run(c, m) for c in CAPACITANCES for m in PAYLOADS}
    v = np.concatenate([r["v_dc"] for r in out.values()])
    print(f"\nDC-bus sweep: v_dc {v.min():.2f} .. {v.max():.2f} V, max ledger residual "
          f"{max(r.per_cycle[0]['ledger_residual_rel'] for r in out.values()):.2e}, grid peak "
          f"{max(r.per_cycle[0]['peak_grid_power_W'] for r in out.values()):.1f} W")
    return out


@pytest.mark.parametrize("payload", PAYLOADS)
@pytest.mark.parametrize("capacitance", CAPACITANCES)
def test_bus_voltage_within_the_bridge_envelope_and_the_chopper_level(sweep, capacitance, payload):
    r = sweep[(capacitance, payload)]
    v = r["v_dc"]
    h = r.meta["step_s"]
    assert v.min() >= V_MIN * (1 - ROUNDING), f"bus at {v.min():.2f} V below the envelope minimum {V_MIN:.2f} V"
    one_step = max(float(-r["p_inv"].min()), 0.0) * h / (capacitance * V_ON)
    assert v.max() <= V_ON + one_step + ROUNDING * V_ON
    assert v.max() <= V_ON * (1 + ROUNDING), f"bus at {v.max():.2f} V above the chopper level {V_ON} V"


@pytest.mark.parametrize("payload", PAYLOADS)
@pytest.mark.parametrize("capacitance", CAPACITANCES)
def test_grid_power_non_negative_and_ledger_closes(sweep, capacitance, payload):
    r = sweep[(capacitance, payload)]
    assert r["p_el"].min() >= 0.0
    c = r.per_cycle[0]
    assert c["ledger_residual_rel"] < LEDGER_RTOL
    assert math.isfinite(c["grid_energy_J"]) and c["grid_energy_J"] > 0.0


def test_sweep_reaches_both_bounds(sweep):
    """The sweep is not vacuous: small capacitors do hit the envelope and the chopper."""
    small = sweep[(CAPACITANCES[0], PAYLOADS[-1])]
    assert small["v_dc"].min() == pytest.approx(V_MIN, rel=1e-6)
    assert small["v_dc"].max() == pytest.approx(V_ON, rel=1e-6)
    assert small.per_cycle[0]["losses_J"]["drain_resistor"] > 0.0
    big = sweep[(CAPACITANCES[-1], PAYLOADS[0])]
    # 1 F: the ripple i / (6 f C) is millivolts, the bus sits at v_dc_up
    np.testing.assert_allclose(big["v_dc"], V_UP, rtol=1e-3)


def test_large_capacitance_limit_is_the_stiff_bus(sweep):
    """With 1 F the grid energy converges to the stiff-bus value (0.1 F and 1 F within 0.01 %)."""
    for m in PAYLOADS:
        e1 = sweep[(CAPACITANCES[-1], m)].per_cycle[0]["grid_energy_J"]
        e01 = sweep[(CAPACITANCES[-2], m)].per_cycle[0]["grid_energy_J"]
        assert e01 == pytest.approx(e1, rel=1e-4)


@pytest.mark.parametrize("capacitance", [1e-6, 2e-5, 1e-4])
def test_no_drain_while_the_bus_is_below_the_chopper_level(capacitance):
    r = _run(capacitance, 5.0, step=62.5e-6, substeps=1)
    drained = np.flatnonzero(r["p_d"] > 0.0)
    assert drained.size > 0  # these small capacitors do regenerate into the chopper
    v_end = np.append(r["v_dc"][1:], math.sqrt(2.0 * r.end_state["capacitor_energy_J"] / capacitance))
    np.testing.assert_allclose(v_end[drained], V_ON, rtol=ROUNDING)
    # the energy drained is at most what the inverter returned in those steps (motoring never drains)
    assert np.all(r["p_d"][drained] <= -r["p_inv"][drained] * (1 + ROUNDING) + ROUNDING)


def test_reference_rig_grid_energy_unchanged():
    """The clamp acts only where (E23) broke down: the paper rig (470 uF) keeps its figures.

    45.983 J (reduced) / 45.99 J (multibody, README) for the first Poly5 cycle; its bus
    stays above 559 V, far from the 489 V envelope minimum, so the value must not move
    (1e-6 relative: it is the same arithmetic). 45.983372466144324 J: measured on main at 28adac0,
    before the clamp.
    """
    r = Simulation("paper", fidelity="reduced").run()
    assert r["v_dc"].min() > V_MIN  # the clamp acts only at the envelope minimum (measured: 70 V above it)
    assert r.per_cycle[0]["grid_energy_J"] == pytest.approx(45.983372466144324, rel=1e-6)
