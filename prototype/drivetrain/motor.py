"""PMSM in the rotor dq frame with an iron-loss resistance (docs/physics.md section 3).

Pure, numba-compilable functions of scalars (they also work on NumPy arrays).
States are the magnetising currents ``i_dm``, ``i_qm`` [A]; inputs the applied
voltages ``v_d``, ``v_q`` [V] and the crank speed ``omega`` [rad/s] (direct
drive: electrical speed ``w_e = p omega``). Amplitude-invariant Park
transform: ``psi = 2 K_t / (3 p)``.

Eliminating the derivatives from (E10)-(E12) gives the core-branch currents
directly: ``i_dc = (v_d - R i_dm) / (R + R_c)`` and
``i_qc = (v_q - R i_qm) / (R + R_c)``: the core resistance sees the terminal
voltage minus the stator drop.
"""
from __future__ import annotations

import numpy as np
from numba import njit

# indices of the motor parameter vector
M_R = 0  #: stator resistance R [ohm]
M_RC = 1  #: iron-loss resistance R_c [ohm]
M_LD = 2  #: L_d [H]
M_LQ = 3  #: L_q [H]
M_P = 4  #: pole pairs p
M_KT = 5  #: torque constant K_t [N m/A]
M_PSI = 6  #: PM flux linkage psi [V s]
N_MOTOR = 7


def motor_parameters(resistance, iron_loss_resistance, inductance_d, inductance_q, pole_pairs, torque_constant):
    """Pack motor parameters (SI) into a vector; ``psi = 2 K_t / (3 p)``."""
    m = np.zeros(N_MOTOR)
    m[M_R], m[M_RC], m[M_LD], m[M_LQ] = resistance, iron_loss_resistance, inductance_d, inductance_q
    m[M_P], m[M_KT] = pole_pairs, torque_constant
    m[M_PSI] = 2.0 * torque_constant / (3.0 * pole_pairs)
    return m


@njit(cache=True)
def derivatives(i_dm, i_qm, v_d, v_q, omega, m):
    """``di_dm/dt``, ``di_qm/dt`` [A/s] (E10, E11)."""
    r = m[M_R]
    k = m[M_RC] / (m[M_RC] + r)
    we = m[M_P] * omega
    did = (k * (v_d - r * i_dm) + we * m[M_LQ] * i_qm) / m[M_LD]
    diq = (k * (v_q - r * i_qm) - we * (m[M_LD] * i_dm + m[M_PSI])) / m[M_LQ]
    return did, diq


@njit(cache=True)
def terminal_currents(i_dm, i_qm, v_d, v_q, m):
    """Stator currents ``i_d``, ``i_q`` and core currents ``i_dc``, ``i_qc`` [A] (E12, E13)."""
    g = 1.0 / (m[M_R] + m[M_RC])
    i_dc = (v_d - m[M_R] * i_dm) * g
    i_qc = (v_q - m[M_R] * i_qm) * g
    return i_dm + i_dc, i_qm + i_qc, i_dc, i_qc


@njit(cache=True)
def torque(i_dm, i_qm, m):
    """Air-gap torque ``tau_m`` [N m] (E14)."""
    return m[M_KT] * i_qm + 1.5 * m[M_P] * (m[M_LD] - m[M_LQ]) * i_dm * i_qm


@njit(cache=True)
def rates(i_dm, i_qm, v_d, v_q, omega, m):
    """Everything of one state the time step needs: the one place E10-E18 are evaluated together.

    Returns ``di_dm/dt, di_qm/dt`` [A/s] (E10/E11), the terminal current ``i_q``
    [A] (E13), ``tau_m`` [N m] (E14), and ``P_pmsm, P_Cu, P_Fe`` [W] (E15,
    E17, E18). :func:`powers` and the drive train's sub-step both read it.
    """
    did, diq = derivatives(i_dm, i_qm, v_d, v_q, omega, m)
    i_d, i_q, i_dc, i_qc = terminal_currents(i_dm, i_qm, v_d, v_q, m)
    tau = torque(i_dm, i_qm, m)
    p_pmsm = 1.5 * (v_q * i_q + v_d * i_d)
    p_cu = 1.5 * m[M_R] * (i_d * i_d + i_q * i_q)
    p_fe = 1.5 * m[M_RC] * (i_dc * i_dc + i_qc * i_qc)
    return did, diq, i_q, tau, p_pmsm, p_cu, p_fe


@njit(cache=True)
def powers(i_dm, i_qm, v_d, v_q, omega, m):
    """Power terms [W]: ``P_pmsm, P_mech, P_Cu, P_Fe, P_dq`` (E15-E18).

    ``P_pmsm = P_mech + P_Cu + P_Fe + P_dq`` holds identically.
    """
    did, diq, _, tau, p_pmsm, p_cu, p_fe = rates(i_dm, i_qm, v_d, v_q, omega, m)
    p_mech = tau * omega
    p_dq = 1.5 * (m[M_LD] * i_dm * did + m[M_LQ] * i_qm * diq)
    return p_pmsm, p_mech, p_cu, p_fe, p_dq


@njit(cache=True)
def magnetic_energy(i_dm, i_qm, m):
    """Energy stored in the stator inductances [J]: ``3/4 (L_d i_dm^2 + L_q i_qm^2)``."""
    return 0.75 * (m[M_LD] * i_dm * i_dm + m[M_LQ] * i_qm * i_qm)
