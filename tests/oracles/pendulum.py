"""An inverted pendulum balanced by a zero-free-length spring: a design case with a known answer.

The arm (mass ``m``, centre of gravity at ``R`` from the pivot along the arm,
turned by the motor about the pivot, the input angle from +y) has the gravity
potential ``m g R cos(theta)``. A spring of free length 0 from the ground
point ``(0, h)`` to the arm's point at ``b`` has ``l^2 = h^2 + b^2 - 2 h b
cos(theta)``, so ``V_s = k (h^2 + b^2) / 2 - k h b cos(theta)``: with
``k* = m g R / (h b)`` the potential is constant at every angle and the arm
moves as if there were no gravity and no spring (the classic exact balance of
a pendulum by a zero-free-length spring).

The arm also drives a light follower (a rod to a slider on a horizontal
guide through the pivot's height, the rod's centre of gravity at the slider
pin): neither's height changes, so the balance stays exact, and the reduced
inertia varies with the angle, as in any real linkage (the reduced model's
tables need a varying ``J_red``). Built with the generic rig schema, the drive
train of the bundled ``fourbar`` rig (the reference motor and drive, gains for
a small inertia). Invented test case.
"""
from __future__ import annotations

import copy
import math

#: the arm: mass [kg], centre of gravity from the pivot [m], inertia about the CoG [kg m^2], spring point [m]
MASS, R_COG, J_COG, B_HOOK = 4.0, 0.05, 1e-4, 0.10
#: the spring's ground point above the pivot [m]
H_ANCHOR = 0.30
#: bearing friction: Coulomb [N m] larger than the residual torques near the balance (keeps sign(tau) = sign(w))
COULOMB = 0.3
GRAVITY = 9.81
#: the follower: crank pin on the arm [m], rod length [m], slider and rod masses [kg], rod inertia [kg m^2]
A_PIN, L_ROD, M_SLIDER, M_ROD, J_ROD = 0.06, 0.20, 0.05, 1e-3, 1e-7
#: rotor inertia of the fourbar rig's motor [kg m^2] (direct drive: reflected 1:1)
J_ROTOR = 1.3e-4


def _slider_x0():
    """Slider x [m] in the assembly pose (theta = 0: the pin at (0, a))."""
    return math.sqrt(L_ROD ** 2 - A_PIN ** 2)


def _rod_angle_deg():
    """Rotation of the rod frame [deg] that puts its slider end (0, -L) at (x0, 0) from the pin (0, a)."""
    return math.degrees(math.atan2(_slider_x0(), A_PIN))


def follower_inertia(theta):
    """Reduced inertia of the follower [kg m^2] and its theta-derivative: (m_s + m_r) (dx_s/dtheta)^2.

    ``x_s = -a sin(theta) + sqrt(L^2 - a^2 cos(theta)^2)``; the rod's own rotation (J_rod = 1e-7 kg m^2,
    d phi/d theta <= a / sqrt(L^2 - a^2) = 0.31) adds below 1e-8 and is left out.
    """
    import numpy as np

    c, s = np.cos(theta), np.sin(theta)
    root = np.sqrt(L_ROD ** 2 - (A_PIN * c) ** 2)
    dx = -A_PIN * c + A_PIN ** 2 * c * s / root
    # d/dtheta of dx
    ddx = (A_PIN * s + A_PIN ** 2 * (c * c - s * s) / root - A_PIN ** 4 * c ** 2 * s ** 2 / root ** 3)
    m = M_SLIDER + M_ROD
    return m * dx * dx, 2.0 * m * dx * ddx


def balancing_stiffness(mass=MASS, r=R_COG, h=H_ANCHOR, b=B_HOOK, g=GRAVITY):
    """k* = m g R / (h b) [N/m]: 65.4 N/m for the defaults."""
    return mass * g * r / (h * b)


def pendulum_rig(stiffness=None, gravity=GRAVITY, master_speed_rpm=60.0, spring=True):
    """The rig (a :class:`prototype.rig.Rig`) with the spring's stiffness (default k*)."""
    from prototype.rig import load_rig, rig_from_dict

    drive = load_rig("fourbar").raw
    raw = {
        "name": "pendulum",
        "description": "inverted pendulum with a zero-free-length balancing spring (test case, invented)",
        "linkage": {"input_joint": "bearing", "input_angle_at_pose_deg": 0.0, "gravity": gravity},
        "bodies": {
            "arm": {"mass": MASS, "center_of_mass": [0.0, R_COG], "inertia_at_com": J_COG, "pose": [0.0, 0.0, 0.0],
                    "points": {"pivot": [0.0, 0.0], "hook": [0.0, B_HOOK], "pin": [0.0, A_PIN]}},
            # the rod from the arm's pin (0, a) down to the slider at (x0, 0): its frame at the pin, +y towards
            # the slider end; its centre of gravity at the slider end (height 0, constant)
            "rod": {"mass": M_ROD, "inertia_at_com": J_ROD, "pose": [0.0, A_PIN, _rod_angle_deg()],
                    "points": {"a": [0.0, 0.0], "b": [0.0, -L_ROD]}, "center_of_mass": [0.0, -L_ROD]},
            "slider": {"mass": M_SLIDER, "pose": [_slider_x0(), 0.0, 0.0], "points": {"pin": [0.0, 0.0]}},
        },
        "joints": {
            "bearing": {"type": "revolute", "body_a": "ground", "point_a": [0.0, 0.0], "body_b": "arm",
                        "point_b": "pivot", "coulomb": COULOMB, "viscous": 0.0, "speed_zone": 0.01},
            "pin": {"type": "revolute", "body_a": "arm", "point_a": "pin", "body_b": "rod", "point_b": "a"},
            "wrist": {"type": "revolute", "body_a": "rod", "point_a": "b", "body_b": "slider", "point_b": "pin"},
            "guide": {"type": "prismatic", "body_a": "ground", "point_a": [0.0, 0.0], "axis": [1.0, 0.0],
                      "body_b": "slider", "point_b": "pin"},
        },
        "output": {"body": "arm", "label": "arm angle"},
        "transmission": {"ratio": 1.0},
        "motor": copy.deepcopy(drive["motor"]),
        "controller": copy.deepcopy(drive["controller"]),
        "drive": copy.deepcopy(drive["drive"]),
        "limits": {"tracking_error_deg": 0.5, "kinematic_factor": 3.0},
        "cycle": {"master_speed_rpm": master_speed_rpm, "start_deg": -60.0, "rise_deg": 120.0,
                  "rise_master_deg": 360.0, "dwell_master_deg": 0.0, "return_master_deg": 360.0},
    }
    # no switching losses (K_igbt = 0, proportional to |i|): every loss that depends on the stiffness is then
    # proportional to the integral of i^2 (copper and conduction), the oracle's quantity
    raw["drive"]["igbt_loss_factor"] = 0.0
    if spring:
        raw["springs"] = {"balance": {"body_a": "ground", "point_a": [0.0, H_ANCHOR], "body_b": "arm",
                                      "point_b": "hook", "free_length": 0.0,
                                      "stiffness": balancing_stiffness() if stiffness is None else stiffness}}
    return rig_from_dict(raw)


def arm_inertia():
    """Inertia of the arm about the pivot plus the rotor [kg m^2]: m R^2 + J_G + J_rotor."""
    return MASS * R_COG ** 2 + J_COG + J_ROTOR


def copper_optimal_stiffness(theta, omega, alpha, mass=MASS, r=R_COG, h=H_ANCHOR, b=B_HOOK, g=GRAVITY):
    """The stiffness that minimises the time integral of the squared input torque of a sampled motion.

    ``tau = J alpha + J'/2 omega^2 - (m g R - k h b) sin(theta) + tau_f`` with ``J(theta)`` the arm's,
    the rotor's and the follower's inertia; d/dk of the integral of tau^2 vanishes at
    ``m g R - k h b = sum(tau_i sin(theta)) / sum(sin(theta)^2)``, ``tau_i`` the inertial torque (the
    friction term cancels over a cycle whose return retraces the rise). Copper and conduction losses are
    proportional to this integral (equally spaced samples).
    """
    import numpy as np

    jf, djf = follower_inertia(theta)
    tau_i = (arm_inertia() + jf) * alpha + 0.5 * djf * omega * omega
    s = np.sin(theta)
    delta = float(np.sum(tau_i * s) / np.sum(s * s))
    return (mass * g * r - delta) / (h * b)
