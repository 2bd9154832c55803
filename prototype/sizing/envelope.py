"""The torque-speed envelope: peak torque and the voltage limit of the dq steady state with ``i_d = 0``."""
from __future__ import annotations

import math

import numpy as np

from .ratings import MotorModel, MotorRatings


def voltage_limited_torque(speed, v_dc, motor: MotorModel, motoring=True):
    """Largest |torque| [N m] the voltage allows at a speed, dq steady state, ``i_d = 0``.

    With ``i_d = 0``: ``v_d = -w_e L_q i_q``, ``v_q = R i_q + w_e psi`` and
    ``v_d^2 + v_q^2 <= (v_dc/sqrt 3)^2`` is a quadratic in ``i_q``:
    ``(R^2 + w_e^2 L_q^2) i_q^2 + 2 R w_e psi i_q + (w_e psi)^2 - V^2 <= 0``.
    For ``w >= 0`` motoring is the upper root, braking (generating) the lower one,
    ``|tau| = K_t |i_q|``; the envelope is symmetric under ``w -> -w, tau -> -tau``.
    Zero where even ``i_q = 0`` needs more than the available voltage (back-EMF above it).
    Iron loss (R_c) and the inverter's voltage drops are neglected.

    Parameters
    ----------
    speed : float or array
        Motor speed |w| [rad/s].
    v_dc : float or array
        DC-bus voltage [V].
    motoring : bool
        True for torque and speed of the same sign, False for braking.
    """
    w = np.abs(np.asarray(speed, dtype=float))
    v = np.asarray(v_dc, dtype=float) / math.sqrt(3.0)
    we = motor.pole_pairs * w
    r, lq, psi = motor.resistance, motor.inductance_q, motor.flux_linkage
    a = r * r + (we * lq) ** 2
    b = 2.0 * r * we * psi
    c = (we * psi) ** 2 - v * v
    disc = b * b - 4.0 * a * c
    root = np.sqrt(np.maximum(disc, 0.0))
    iq = (-b + root) / (2.0 * a) if motoring else (b + root) / (2.0 * a)  # |lower root| for braking
    iq = np.where(disc >= 0.0, np.maximum(iq, 0.0), 0.0)
    return motor.torque_constant * iq


def envelope(speed, v_dc, motor: MotorModel, ratings: MotorRatings, motoring=True):
    """Allowed |torque| [N m] at |speed|: ``min(M_max, voltage limit)`` (voltage limit alone without M_max)."""
    vl = voltage_limited_torque(speed, v_dc, motor, motoring)
    return vl if ratings.peak_torque is None else np.minimum(vl, ratings.peak_torque)
