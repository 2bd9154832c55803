"""Closed-form slider-crank: an independent test oracle for the generic linkage.

The project's mechanism is a generic planar linkage (``prototype.mechanism``);
this module keeps the closed-form kinematics and reduced dynamics of the
reference rig's slider-crank (E1-E8 of the physics notes), written
independently of the generic code, so that the tests can check the generic
position analysis, ``J_red``, ``dJ_red/dtheta``, ``dW_p/dtheta`` and the E8
torque against it. Pure functions of arrays. The crank angle ``theta`` [rad] is measured from the
``+y`` axis (the slider direction); at ``theta = 0`` the slider is at top dead
centre. Positive ``theta`` turns the crank counter-clockwise about ``+z``.

Every function takes the mechanism parameter vector ``p`` built by
:func:`parameter_vector` (indices ``P_*`` below), so that the same source runs
vectorised under NumPy and compiled under numba; :func:`dynamics_terms` is a
fused second copy of the same formulas (trigonometry shared), tested equal.

Body frames (the "canonical" frames of the rig, see ``prototype/rig/``): the
crank's frame has the pivot at the origin and the crank pin on ``+y`` at
distance ``c``; the rod's frame has the crank-pin end at the origin and the
slider end on ``+y`` at distance ``r``. A body at rotation angle ``phi`` maps
a frame point ``(x, y)`` to ``R(phi) (x, y)``. Centre-of-gravity coordinates
in the parameter vector are in these frames.

Friction (E2, E3) is regularised near zero speed with a linear saturation,
``sat(v / v_zone) = clip(v / v_zone, -1, 1)``: the same law as Exudyn's
``ObjectConnectorCoordinateSpringDamperExt`` with ``frictionProportionalZone =
v_zone``, so the multibody model and this reduced model use one friction law.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

# Indices into the mechanism parameter vector.
P_C = 0  #: crank length c [m]
P_R = 1  #: rod length r [m]
P_G = 2  #: gravity g [m/s^2] (acts along -y)
P_MC = 3  #: crank mass m_c [kg]
P_XC = 4  #: crank CoG x in the crank frame [m]
P_YC = 5  #: crank CoG y in the crank frame [m]
P_JCO = 6  #: crank (plus rotor) moment of inertia about the pivot J_cO [kg m^2]
P_MR = 7  #: rod mass m_r [kg]
P_XR = 8  #: rod CoG x in the rod frame [m]
P_YR = 9  #: rod CoG y in the rod frame [m]
P_JRG = 10  #: rod moment of inertia about its CoG J_rG [kg m^2]
P_MS = 11  #: slider plus payload mass m_s + m_e [kg]
P_MUC = 12  #: crank bearing Coulomb torque mu_c [N m]
P_VC = 13  #: crank bearing viscous coefficient v_c [N m s]
P_MUS = 14  #: slider guide Coulomb force mu_s [N]
P_VS = 15  #: slider guide viscous coefficient v_s [N s/m]
P_WZ = 16  #: crank speed of the friction regularisation zone [rad/s]
P_VZ = 17  #: slider speed of the friction regularisation zone [m/s]
N_PARAMS = 18


def parameter_vector(
    crank_length,
    rod_length,
    gravity,
    crank_mass,
    crank_com,
    crank_inertia_pivot,
    rod_mass,
    rod_com,
    rod_inertia_com,
    slider_mass,
    crank_coulomb,
    crank_viscous,
    slider_coulomb,
    slider_viscous,
    crank_speed_zone,
    slider_speed_zone,
):
    """Pack mechanism parameters into the vector the functions here take.

    Parameters
    ----------
    crank_length, rod_length : float
        ``c`` and ``r`` [m].
    gravity : float
        ``g`` [m/s^2].
    crank_mass, rod_mass, slider_mass : float
        [kg]; ``slider_mass`` includes the payload.
    crank_com, rod_com : sequence of 2 floats
        CoG in the body's canonical frame [m].
    crank_inertia_pivot : float
        ``J_cO`` about the pivot [kg m^2] (including the rotor, if any).
    rod_inertia_com : float
        ``J_rG`` about the rod's CoG [kg m^2].
    crank_coulomb, crank_viscous : float
        ``mu_c`` [N m], ``v_c`` [N m s].
    slider_coulomb, slider_viscous : float
        ``mu_s`` [N], ``v_s`` [N s/m].
    crank_speed_zone, slider_speed_zone : float
        Regularisation zones of the Coulomb terms [rad/s], [m/s].
    """
    p = np.zeros(N_PARAMS)
    p[P_C], p[P_R], p[P_G] = crank_length, rod_length, gravity
    p[P_MC], p[P_XC], p[P_YC], p[P_JCO] = crank_mass, crank_com[0], crank_com[1], crank_inertia_pivot
    p[P_MR], p[P_XR], p[P_YR], p[P_JRG] = rod_mass, rod_com[0], rod_com[1], rod_inertia_com
    p[P_MS] = slider_mass
    p[P_MUC], p[P_VC], p[P_MUS], p[P_VS] = crank_coulomb, crank_viscous, slider_coulomb, slider_viscous
    p[P_WZ], p[P_VZ] = crank_speed_zone, slider_speed_zone
    return p


@njit(cache=True)
def saturation(x):
    """Regularised sign: ``clip(x, -1, 1)`` (works on scalars and arrays)."""
    return np.minimum(np.maximum(x, -1.0), 1.0)


@njit(cache=True)
def slider_position(theta, p):
    """Slider position ``y_s`` [m] (E1) and its first two derivatives.

    Returns
    -------
    y_s, dy_s, ddy_s : numeric
        ``y_s`` [m], ``dy_s/dtheta`` [m/rad], ``d^2 y_s/dtheta^2`` [m/rad^2].
    """
    c = p[P_C]
    r = p[P_R]
    s = np.sin(theta)
    co = np.cos(theta)
    d = np.sqrt(r * r - c * c * s * s)
    y = c * co + d
    dy = -c * s - c * c * s * co / d
    ddy = -c * co - c * c * (co * co - s * s) / d - c**4 * s * s * co * co / d**3
    return y, dy, ddy


@njit(cache=True)
def crank_angle_from_slider(y_s, p):
    """Inverse of (E1) on ``theta in [0, pi]``: crank angle [rad] for slider position [m]."""
    c = p[P_C]
    r = p[P_R]
    return np.arccos((y_s * y_s + c * c - r * r) / (2.0 * y_s * c))


@njit(cache=True)
def rod_angle(theta, p):
    """Rod angle ``theta_r`` [rad] from ``+y`` and its first two derivatives in theta."""
    c = p[P_C]
    r = p[P_R]
    s = np.sin(theta)
    co = np.cos(theta)
    d = np.sqrt(r * r - c * c * s * s)
    th_r = -np.arcsin(c * s / r)
    dth_r = -c * co / d
    ddth_r = c * s / d - c**3 * s * co * co / d**3
    return th_r, dth_r, ddth_r


@njit(cache=True)
def _rotate(phi, x, y):
    cp = np.cos(phi)
    sp = np.sin(phi)
    return cp * x - sp * y, sp * x + cp * y


@njit(cache=True)
def rod_com_position(theta, p):
    """Rod centre of gravity ``(x_r, y_r)`` [m] and its first two theta-derivatives.

    Returns
    -------
    x, y, dx, dy, ddx, ddy : numeric
    """
    c = p[P_C]
    th_r, dth_r, ddth_r = rod_angle(theta, p)
    # crank pin P = R(theta) (0, c); P' = R(theta) S (0, c); P'' = -P
    px, py = _rotate(theta, 0.0, c)
    dpx, dpy = _rotate(theta, -c, 0.0)
    gx, gy = _rotate(th_r, p[P_XR], p[P_YR])  # R(th_r) g
    sgx, sgy = -gy, gx  # S R g  (S = rotation by +90 deg)
    ssgx, ssgy = -gx, -gy  # S S R g
    x = px + gx
    y = py + gy
    dx = dpx + sgx * dth_r
    dy = dpy + sgy * dth_r
    ddx = -px + ssgx * dth_r * dth_r + sgx * ddth_r
    ddy = -py + ssgy * dth_r * dth_r + sgy * ddth_r
    return x, y, dx, dy, ddx, ddy


@njit(cache=True)
def crank_com_position(theta, p):
    """Crank centre of gravity ``(x_c, y_c)`` [m] and ``dy_c/dtheta`` [m/rad]."""
    x, y = _rotate(theta, p[P_XC], p[P_YC])
    dy = np.cos(theta) * p[P_XC] - np.sin(theta) * p[P_YC]
    return x, y, dy


@njit(cache=True)
def reduced_inertia(theta, p):
    """``J_red`` (E5) [kg m^2] and ``dJ_red/dtheta`` [kg m^2/rad]."""
    _, dys, ddys = slider_position(theta, p)
    _, dth_r, ddth_r = rod_angle(theta, p)
    _, _, dxr, dyr, ddxr, ddyr = rod_com_position(theta, p)
    mr = p[P_MR]
    j = p[P_JCO] + mr * (dxr * dxr + dyr * dyr) + p[P_JRG] * dth_r * dth_r + p[P_MS] * dys * dys
    dj = 2.0 * (mr * (dxr * ddxr + dyr * ddyr) + p[P_JRG] * dth_r * ddth_r + p[P_MS] * dys * ddys)
    return j, dj


@njit(cache=True)
def potential_energy(theta, p):
    """``W_p`` (E6) [J] and ``dW_p/dtheta`` [J/rad] (zero level at y = 0)."""
    ys, dys, _ = slider_position(theta, p)
    _, yc, dyc = crank_com_position(theta, p)
    _, yr, _, dyr, _, _ = rod_com_position(theta, p)
    g = p[P_G]
    wp = g * (p[P_MC] * yc + p[P_MR] * yr + p[P_MS] * ys)
    dwp = g * (p[P_MC] * dyc + p[P_MR] * dyr + p[P_MS] * dys)
    return wp, dwp


@njit(cache=True)
def kinetic_energy(theta, omega, p):
    """``W_k = 1/2 J_red omega^2`` (E4) [J]."""
    j, _ = reduced_inertia(theta, p)
    return 0.5 * j * omega * omega


@njit(cache=True)
def friction_torque(theta, omega, p):
    """Friction torque at the crank (E7, regularised) [N m].

    ``tau_f = mu_c sat(w / w_zone) + v_c w + F_fs dy_s/dtheta`` with the slider
    guide force ``F_fs = mu_s sat(ydot_s / v_zone) + v_s ydot_s`` (E3). For
    speeds outside the zones this is exactly (E7).
    """
    _, dys, _ = slider_position(theta, p)
    ydot = dys * omega
    tau_c = p[P_MUC] * saturation(omega / p[P_WZ]) + p[P_VC] * omega
    force_s = p[P_MUS] * saturation(ydot / p[P_VZ]) + p[P_VS] * ydot
    return tau_c + force_s * dys


@njit(cache=True)
def friction_power(theta, omega, p):
    """Friction power ``P_f = tau_f w`` (E9) [W]."""
    return friction_torque(theta, omega, p) * omega


@njit(cache=True)
def inverse_dynamics_torque(theta, omega, alpha, p):
    """Motor torque for a prescribed motion (E8) [N m].

    ``tau_m = J_red alpha + 1/2 dJ_red/dtheta w^2 + dW_p/dtheta + tau_f``.
    """
    j, dj = reduced_inertia(theta, p)
    _, dwp = potential_energy(theta, p)
    return j * alpha + 0.5 * dj * omega * omega + dwp + friction_torque(theta, omega, p)


@njit(cache=True)
def crank_acceleration(theta, omega, torque, p):
    """Forward dynamics of (E8): crank acceleration [rad/s^2] for a motor torque [N m]."""
    j, dj = reduced_inertia(theta, p)
    _, dwp = potential_energy(theta, p)
    return (torque - 0.5 * dj * omega * omega - dwp - friction_torque(theta, omega, p)) / j


@njit(cache=True)
def inverse_dynamics_series(theta, omega, alpha, p):
    """:func:`inverse_dynamics_torque` over 1-D arrays, as a compiled scalar loop [N m]."""
    out = np.empty(theta.shape[0])
    for i in range(theta.shape[0]):
        j, dj, dwp, tau_f, _ = dynamics_terms(theta[i], omega[i], p)
        out[i] = j * alpha[i] + 0.5 * dj * omega[i] * omega[i] + dwp + tau_f
    return out


@njit(cache=True)
def mechanical_energy_series(theta, omega, p):
    """Kinetic plus potential energy ``W_k + W_p`` over 1-D arrays, as a compiled scalar loop [J]."""
    out = np.empty(theta.shape[0])
    for i in range(theta.shape[0]):
        j, _, _, _, wp = dynamics_terms(theta[i], omega[i], p)
        out[i] = 0.5 * j * omega[i] * omega[i] + wp
    return out


@njit(cache=True)
def friction_power_series(theta, omega, p):
    """Friction power over 1-D arrays, as a compiled scalar loop [W]."""
    out = np.empty(theta.shape[0])
    for i in range(theta.shape[0]):
        out[i] = dynamics_terms(theta[i], omega[i], p)[3] * omega[i]
    return out


@njit(cache=True)
def dynamics_terms(theta, omega, p):
    """``J_red``, ``dJ_red/dtheta``, ``dW_p/dtheta``, ``tau_f`` and ``W_p`` at one state, in one pass.

    Same formulas as :func:`reduced_inertia`, :func:`potential_energy` and
    :func:`friction_torque` with the trigonometry shared (the rod angle's sine
    and cosine follow from E1 without inverse trigonometric functions); this is
    what the compiled simulation loops call. Scalars only.
    """
    c = p[P_C]
    r = p[P_R]
    s = math.sin(theta)
    co = math.cos(theta)
    d = math.sqrt(r * r - c * c * s * s)
    # slider (E1)
    ys = c * co + d
    dys = -c * s - c * c * s * co / d
    ddys = -c * co - c * c * (co * co - s * s) / d - c**4 * s * s * co * co / d**3
    # rod angle: sin(th_r) = -c s / r, cos(th_r) = d / r
    sr = -c * s / r
    cr = d / r
    dthr = -c * co / d
    ddthr = c * s / d - c**3 * s * co * co / d**3
    # rod CoG G_r = P + R(th_r) g_r
    gx = cr * p[P_XR] - sr * p[P_YR]
    gy = sr * p[P_XR] + cr * p[P_YR]
    px = -s * c
    py = co * c
    dpx = -co * c
    dpy = -s * c
    dxr = dpx - gy * dthr
    dyr = dpy + gx * dthr
    ddxr = -px - gx * dthr * dthr - gy * ddthr
    ddyr = -py - gy * dthr * dthr + gx * ddthr
    mr = p[P_MR]
    j = p[P_JCO] + mr * (dxr * dxr + dyr * dyr) + p[P_JRG] * dthr * dthr + p[P_MS] * dys * dys
    dj = 2.0 * (mr * (dxr * ddxr + dyr * ddyr) + p[P_JRG] * dthr * ddthr + p[P_MS] * dys * ddys)
    # potential energy
    yc = s * p[P_XC] + co * p[P_YC]
    dyc = co * p[P_XC] - s * p[P_YC]
    g = p[P_G]
    wp = g * (p[P_MC] * yc + mr * (py + gy) + p[P_MS] * ys)
    dwp = g * (p[P_MC] * dyc + mr * dyr + p[P_MS] * dys)
    # friction (E7, regularised)
    ydot = dys * omega
    tau_f = (p[P_MUC] * min(max(omega / p[P_WZ], -1.0), 1.0) + p[P_VC] * omega
             + (p[P_MUS] * min(max(ydot / p[P_VZ], -1.0), 1.0) + p[P_VS] * ydot) * dys)
    return j, dj, dwp, tau_f, wp
