"""DC bus, passive rectifier and brake chopper (E23-E25).

The power drawn by the inverter (E20) and its losses (E21, E22) are integrated in the drive train's
electrical sub-step (:mod:`prototype.drivetrain.train`), with the motor's rates: the conduction loss
``R_inv i_q^2``, the switching loss ``K_igbt |i_inv|`` and the load-independent loss ``P_li``; this module
takes the energy ``E_inv`` they add up to.

Energy form of the recursive model, on the drive-train step ``dt``. Let
``E_inv = P_inv dt`` be the energy drawn by the inverter in the step and
``E_cand = E_C - E_inv`` what the capacitor would hold if it alone supplied
(or absorbed) it. The rectifier conducts once the capacitor falls to the
loaded rectifier level ``v_load = v_dc_up - v_r / 2`` with the load ripple
``v_r = i_inv / (6 f C)`` (E23); the brake chopper drains whatever would lift
the bus above ``v_on_R`` (E25)::

    E_load = C v_load^2 / 2,   E_on = C v_on_R^2 / 2
    E_cand <  E_load :  grid supplies E_el = E_load - E_cand,  E_C = E_load   (loading, E23)
    E_cand >  E_on   :  chopper drains E_D = E_cand - E_on,    E_C = E_on     (E25)
    otherwise        :  E_C = E_cand                                          (E24)

The load current in (E23) is the inverter current averaged over a rectifier
period (a first-order filter with time constant ``dGamma = 1 / (6 f)``, kept
by the drive-train state): the ripple ``v_r`` is the voltage the capacitor
loses between two rectified peaks, so the mean bus voltage cannot follow the
current faster than that. Fed with the instantaneous current of the previous
step instead, the capacitor energy would jump with every current-loop sample
and the grid power would carry spikes that grow as the step shrinks (seen:
+29 % peak grid power when halving the step).

In steady loading this is ``P_el = P_inv + dE_C/dt``, i.e. (E23) with the
capacitor's own energy change accounted for, so that the ledger of section 1
closes. Because each branch takes over exactly where the capacitor energy
crosses its threshold, the switch is located inside the step: grid energy and
drained energy are continuous functions of the motion (docs/physics.md section 5
warns that a naive fixed-grid switch makes them jump). The loading condition
is the loaded level rather than ``v_dc <= v_dc_up``, which removes the jump
of ``v_r / 2`` at the switch.

Bounds of the loaded level. (E23) is the small-ripple formula; read
literally it goes negative once ``v_r > 2 v_dc_up`` (a small capacitor or a
large current), and ``E = C v^2 / 2`` of a negative level would make the bus
jump *up* (seen: 1183 V at ``C = 2e-5 F`` with a 1 kg payload). A six-pulse
bridge cannot pull the bus below its own output: the envelope of the six
line-to-line voltages, ``v_dc_up |cos|`` over +-30 deg around each peak, whose
minimum is ``v_dc_up cos 30 deg = sqrt(3)/2 v_dc_up`` (:data:`ENVELOPE_MIN`).
Whenever the bus falls below the envelope the diodes conduct, so the
capacitor is held at or above it whatever the load: the loaded level is
clamped to ``[sqrt(3)/2 v_dc_up, v_dc_up]``. Taking the envelope minimum
(rather than its mean ``3/pi v_dc_up``) is the conservative choice for the
current controller's voltage limit, which is computed from the bus voltage.
The clamp is continuous in the load current, so the branch switch stays
located inside the step. Since ``v_dc_up < v_on_R`` (checked with the rig),
a loaded bus is always below the chopper level, and the chopper clamps the
capacitor energy to ``E_on`` at the end of every sub-step: the bus never
exceeds ``v_on_R`` (it is held there, within rounding, while energy flows
back from the motor).

With an active front end the bus is held at ``v_dc_up`` and ``E_el = E_inv``
(negative in regeneration).
"""
from __future__ import annotations

import math

from numba import njit

#: minimum of a six-pulse bridge's output envelope, as a fraction of v_dc_up: cos 30 deg [-]
ENVELOPE_MIN = math.sqrt(3.0) / 2.0


@njit(cache=True)
def dc_bus_step(e_c, e_inv, i_inv_prev, v_up, v_on, cap, freq, afe):
    """Advance the DC bus over one step.

    Parameters
    ----------
    e_c : float
        Capacitor energy at the start of the step [J].
    e_inv : float
        Energy into the inverter during the step [J] (negative in regeneration).
    i_inv_prev : float
        Inverter DC current averaged over a rectifier period [A] (load ripple).
    v_up, v_on, cap, freq : float
        ``v_dc_up`` [V], ``v_on_R`` [V], ``C`` [F], grid ``f`` [Hz].
    afe : bool
        Active front end (regenerative rectifier).

    Returns
    -------
    e_c_new, e_grid, e_drain : float
        Capacitor energy at the end [J], energy from the grid [J], energy
        dissipated in the drain resistor [J].
    """
    if afe:
        return 0.5 * cap * v_up * v_up, e_inv, 0.0
    ripple = max(i_inv_prev, 0.0) / (6.0 * freq * cap)
    # (E23), held within the bridge's output envelope [sqrt(3)/2 v_up, v_up] (module docstring)
    v_load = max(v_up - 0.5 * ripple, ENVELOPE_MIN * v_up)
    e_load = 0.5 * cap * v_load * v_load
    e_on = 0.5 * cap * v_on * v_on
    cand = e_c - e_inv
    if cand < e_load:
        return e_load, e_load - cand, 0.0
    if cand > e_on:
        return e_on, 0.0, cand - e_on
    return cand, 0.0, 0.0


@njit(cache=True)
def bus_voltage(e_c, cap):
    """DC-bus voltage [V] from the capacitor energy [J]."""
    return math.sqrt(2.0 * e_c / cap)
