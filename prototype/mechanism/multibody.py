"""Planar multibody model of the slider-crank in Exudyn (MODEL.md section 2).

This is the only module of the project that imports :mod:`exudyn`.

Model
-----
Bodies (all planar, in the x-y plane; gravity ``g`` along ``-y``):

* crank: ``NodeRigidBody2D`` + ``ObjectRigidBody2D``; node reference point at
  the pivot ``O``, centre of gravity at ``(p[P_XC], p[P_YC])`` in the crank
  frame, inertia ``J_cO`` about the pivot;
* rod: ``NodeRigidBody2D`` + ``ObjectRigidBody2D``; node reference point at the
  crank-pin end, centre of gravity at ``(p[P_XR], p[P_YR])`` in the rod frame,
  inertia about the reference point ``J_rG + m_r |g_r|^2`` (Exudyn's
  ``inertia`` is taken about the body's reference point, not about the CoG);
* slider (plus payload): ``NodePoint2D`` + ``ObjectMassPoint2D`` of mass
  ``p[P_MS]``.

Joints: ``ObjectJointRevolute2D`` crank-ground (at ``O``), crank-rod (crank
pin) and rod-slider; the guide is a ``CoordinateConstraint`` holding the slider
on ``x = 0``. Friction (E2, E3) runs in C++ as
``ObjectConnectorCoordinateSpringDamperExt`` elements, one on the crank
rotation coordinate (``dynamicFrictionForce = mu_c``, ``damping = v_c``,
``frictionProportionalZone = p[P_WZ]``) and one on the slider ``y`` coordinate
(``mu_s``, ``v_s``, ``p[P_VZ]``): the force is ``mu sat(v / zone) + v_visc
v`` with ``sat = clip(., -1, 1)``, exactly the law of
:func:`prototype.mechanism.kinematics.friction_torque`. The motor torque is a
``LoadCoordinate`` on the crank rotation coordinate. In the inverse mode a
further ``CoordinateConstraint`` between ground and the crank rotation
prescribes the crank motion (see below); in the forward mode it is inactive.

All node reference coordinates are zero, so a node's ``Coordinates`` are its
absolute position and rotation.

Conventions
-----------
* Crank angle ``theta`` [rad] from ``+y``, counter-clockwise (about ``+z``)
  positive; speed ``omega = dtheta/dt`` [rad/s]. At ``theta = 0`` the slider is
  at top dead centre, ``y_s = c + r``.
* Motor torque ``tau`` [N m]: the torque the motor applies to the crank, about
  ``+z`` (positive accelerates ``theta`` positively). In the inverse mode the
  reported ``torque`` is the torque the motor must apply for the prescribed
  motion, i.e. the same quantity as (E8)
  :func:`~prototype.mechanism.kinematics.inverse_dynamics_torque`.
* ``bearing_force`` [N], shape ``(n + 1, 2)``: the force the ground (crank bearing)
  exerts ON the crank, in global ``(x, y)``. At rest it holds up the whole
  linkage: ``bearing_force[:, 1] = (m_c + m_r + m_s) g`` (the frictionless
  guide only pushes horizontally). The force on the bearing is its negative.
* ``slider_y`` [m], ``slider_v`` [m/s]: slider position and speed along ``y``.

Sampling and timing
-------------------
``run`` and ``run_inverse`` integrate on a fixed grid ``t_k = k step``,
``k = 0 .. n`` (``n = round(t_end / step)``) and return every quantity at every
``t_k``, the last sample being the final state. All samples are point values
of the converged solution at ``t_k``: ``torque[k]`` is the torque the
integrator applies AT ``t_k`` and ``bearing_force[k]`` the joint reaction at
``t_k`` computed with that torque (``k = 0``: the initial reaction Exudyn
computes with the torque set before the run).

Exudyn's generalized-alpha evaluates loads at the END of a step: the equations
of motion of step ``[t_k, t_k+1]`` are solved at ``t_k+1`` with the load value
current at that moment, and the start-of-step acceleration comes from the
previous step. A torque set during ``prestep(t_k)`` is therefore the torque AT
``t_k+1``; between grid points the integrator effectively interpolates (it is
not a zero-order hold). Consequences, measured on the reference rise
(0 -> 100 deg Poly5 in 0.12 s, E8 torque fed open loop, step 62.5 us):

* torque evaluated at ``t_k+1``: crank angle error 1.8e-6 rad (second order);
  work of the motor ``trapz(torque * omega)`` over the returned samples equals
  the change of kinetic + potential energy plus the friction work to 5e-9 of
  the motor work (2e-6 when lowering the slider, where it is small);
* torque evaluated at the step mid-point ``t_k + step/2`` (e.g. a step mean):
  the torque acts about half a step late; angle error 8.5e-4 rad (first
  order), and the zero-order-hold work ``sum torque_k (theta_k+1 - theta_k)``
  misses the energy balance by 0.3 % to 1.8 %.

So a coupled drive train should pass the torque at the END of the step (for a
sampled drive with a zero-order-hold current, its end-of-step air-gap torque).

Coupling
--------
``run(t_end, step, prestep)`` calls ``prestep(t_k)`` once before every step
``k = 0 .. n-1`` with the step's START time, while
:meth:`MultibodyModel.crank_state` returns the state at ``t_k``; the callable
sets the torque for the end of the step with :meth:`MultibodyModel.set_torque`.
(Exudyn's own ``PreStepUserFunction`` receives the END time of the coming step;
this class translates.) The torque at ``t_0`` (used for the initial
accelerations) is the one set before ``run`` (zero after :meth:`reset`).

Inverse mode
------------
A ``CoordinateConstraint`` between ground and the crank rotation, inactive in
the forward mode, prescribes the crank SPEED (``velocityLevel=True``; its
offset is set to ``omega*(t_k+1)`` before every step). The angle follows from
the integrator and drifts from ``theta*(t)`` by O(step^2) (2.4e-7 rad over the
reference rise at 62.5 us). A position-level (index-3) prescription was
rejected: its constraint force rings at the start of a motion with non-zero
initial jerk (1.3e-3 of the peak torque at 62.5 us, proportional to the step)
and its speed errors (4e-5 rad/s) are amplified by the steep friction
regularisation into torque errors of 5e-3 N m; the velocity-level version
agrees with (E8) to 3e-5 of the peak torque. Held at rest its force carries a
bounded step-to-step alternation of 3e-7 relative. Exudyn ignores the time
dependence of the offset in the initial accelerations, so the prescribed
motion must start with zero acceleration (point-to-point laws do).

Build once, run many: Exudyn leaks memory when systems with Python user
functions are rebuilt without ``SystemContainer.Reset()``; build one
:class:`MultibodyModel`, call :meth:`~MultibodyModel.reset` between runs and
:meth:`~MultibodyModel.close` (or use it as a context manager) at the end.
Two runs from the same :meth:`~MultibodyModel.reset` are bit-identical.
A run without a preceding reset continues from the final state of the last
one (times in its result count from 0 again; generalized-alpha restarts with
freshly computed accelerations). Nothing is written to files.
"""
from __future__ import annotations

import math
from typing import Callable, Optional

import exudyn as exu
import exudyn.itemInterface as eii
import numpy as np

from prototype.errors import SimulationError
from prototype.mechanism import kinematics as kin

__all__ = ["MultibodyModel", "DEFAULT_SPECTRAL_RADIUS", "DEFAULT_RELATIVE_TOLERANCE"]

DEFAULT_SPECTRAL_RADIUS = 0.8
"""Spectral radius at infinity of the generalized-alpha integrator [-]."""

DEFAULT_RELATIVE_TOLERANCE = 1e-6
"""Newton relative tolerance [-] (see :class:`MultibodyModel`)."""

DEFAULT_ABSOLUTE_TOLERANCE = 1e-10
"""Newton absolute tolerance (Exudyn's residual norm units) [-]."""

_FORCE = exu.OutputVariableType.Force

# Layout of the ODE2 coordinate vector is read from Exudyn after assembly; the
# local coordinate order of a NodeRigidBody2D is (x, y, phi), of a NodePoint2D
# (x, y).


class MultibodyModel:
    """Exudyn model of the slider-crank, built once from a parameter vector.

    Parameters
    ----------
    p : array_like, shape (kin.N_PARAMS,)
        Mechanism parameter vector, see
        :func:`prototype.mechanism.kinematics.parameter_vector`. ``p[P_MS]``
        is the slider mass including the payload [kg].
    spectral_radius : float, optional
        Spectral radius of generalized-alpha [-], default 0.8 (damps the
        ringing that 1.0 shows on torque and jerk steps).
    relative_tolerance, absolute_tolerance : float, optional
        Newton tolerances (full Newton, ``useModifiedNewton=False``). With
        the default relative tolerance 1e-6 Newton converges in one iteration
        per step on the reference motions and meets every accuracy target of
        ``tests/integration/test_multibody.py`` (energy balance 5e-9
        relative, E8 torque 1e-4 of the peak); 1e-8 takes about two
        iterations per step (12 % slower) for no visible gain.

    Notes
    -----
    Sign conventions and sampling are described in the module docstring.
    """

    def __init__(
        self,
        p,
        *,
        spectral_radius: float = DEFAULT_SPECTRAL_RADIUS,
        relative_tolerance: float = DEFAULT_RELATIVE_TOLERANCE,
        absolute_tolerance: float = DEFAULT_ABSOLUTE_TOLERANCE,
    ) -> None:
        p = np.array(p, dtype=float)
        if p.shape != (kin.N_PARAMS,):
            raise SimulationError(
                f"parameter vector has shape {p.shape}; expected ({kin.N_PARAMS},), "
                "see prototype.mechanism.kinematics.parameter_vector"
            )
        if not np.all(np.isfinite(p)):
            raise SimulationError("parameter vector contains non-finite values")
        if not p[kin.P_R] > p[kin.P_C] > 0.0:
            raise SimulationError(
                f"crank length c={p[kin.P_C]!r} m and rod length r={p[kin.P_R]!r} m: need r > c > 0"
            )
        if p[kin.P_WZ] <= 0.0 or p[kin.P_VZ] <= 0.0:
            raise SimulationError(
                f"friction zones must be > 0 (crank {p[kin.P_WZ]!r} rad/s, slider {p[kin.P_VZ]!r} m/s)"
            )
        self._p = p
        self._spectral_radius = float(spectral_radius)
        self._relative_tolerance = float(relative_tolerance)
        self._absolute_tolerance = float(absolute_tolerance)
        self._closed = False
        self._torque = 0.0
        self._build()
        self.reset()

    # ------------------------------------------------------------------ build
    def _build(self) -> None:
        p = self._p
        c, r, g = p[kin.P_C], p[kin.P_R], p[kin.P_G]
        m_c, m_r, m_s = p[kin.P_MC], p[kin.P_MR], p[kin.P_MS]
        com_c = [p[kin.P_XC], p[kin.P_YC]]
        com_r = [p[kin.P_XR], p[kin.P_YR]]
        # Exudyn's ObjectRigidBody2D.inertia is about the node's reference point
        j_crank_ref = p[kin.P_JCO]
        j_rod_ref = p[kin.P_JRG] + m_r * (com_r[0] ** 2 + com_r[1] ** 2)

        self._sc = exu.SystemContainer()
        mbs = self._sc.AddSystem()
        self._mbs = mbs

        ground = mbs.AddObject(eii.ObjectGround())
        ground_node = mbs.AddNode(eii.NodePointGround())
        m_ground_coord = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=ground_node, coordinate=0))
        m_ground_origin = mbs.AddMarker(eii.MarkerBodyPosition(bodyNumber=ground, localPosition=[0.0, 0.0, 0.0]))

        # crank
        n_crank = mbs.AddNode(eii.NodeRigidBody2D(referenceCoordinates=[0.0, 0.0, 0.0]))
        b_crank = mbs.AddObject(eii.ObjectRigidBody2D(
            nodeNumber=n_crank, mass=m_c, inertia=j_crank_ref, centerOfMass=com_c))
        # rod
        n_rod = mbs.AddNode(eii.NodeRigidBody2D(referenceCoordinates=[0.0, 0.0, 0.0]))
        b_rod = mbs.AddObject(eii.ObjectRigidBody2D(
            nodeNumber=n_rod, mass=m_r, inertia=j_rod_ref, centerOfMass=com_r))
        # slider (+ payload)
        n_slider = mbs.AddNode(eii.NodePoint2D(referenceCoordinates=[0.0, 0.0]))
        b_slider = mbs.AddObject(eii.ObjectMassPoint2D(nodeNumber=n_slider, mass=m_s))

        # joints
        m_crank_pivot = mbs.AddMarker(eii.MarkerBodyPosition(bodyNumber=b_crank, localPosition=[0.0, 0.0, 0.0]))
        m_crank_pin = mbs.AddMarker(eii.MarkerBodyPosition(bodyNumber=b_crank, localPosition=[0.0, c, 0.0]))
        m_rod_a = mbs.AddMarker(eii.MarkerBodyPosition(bodyNumber=b_rod, localPosition=[0.0, 0.0, 0.0]))
        m_rod_b = mbs.AddMarker(eii.MarkerBodyPosition(bodyNumber=b_rod, localPosition=[0.0, r, 0.0]))
        m_slider = mbs.AddMarker(eii.MarkerBodyPosition(bodyNumber=b_slider, localPosition=[0.0, 0.0, 0.0]))
        j_bearing = mbs.AddObject(eii.ObjectJointRevolute2D(markerNumbers=[m_ground_origin, m_crank_pivot]))
        mbs.AddObject(eii.ObjectJointRevolute2D(markerNumbers=[m_crank_pin, m_rod_a]))
        mbs.AddObject(eii.ObjectJointRevolute2D(markerNumbers=[m_rod_b, m_slider]))
        m_slider_x = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=n_slider, coordinate=0))
        m_slider_y = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=n_slider, coordinate=1))
        j_guide = mbs.AddObject(eii.CoordinateConstraint(markerNumbers=[m_ground_coord, m_slider_x]))

        # gravity: force -m g at each centre of gravity
        for body, mass, com in ((b_crank, m_c, com_c), (b_rod, m_r, com_r), (b_slider, m_s, [0.0, 0.0])):
            m_cog = mbs.AddMarker(eii.MarkerBodyPosition(bodyNumber=body, localPosition=[com[0], com[1], 0.0]))
            mbs.AddLoad(eii.LoadForceVector(markerNumber=m_cog, loadVector=[0.0, -mass * g, 0.0]))

        # friction (E2, E3), regularised: mu sat(v/zone) + v_visc v
        m_crank_rot = mbs.AddMarker(eii.MarkerNodeCoordinate(nodeNumber=n_crank, coordinate=2))
        mbs.AddObject(eii.ObjectConnectorCoordinateSpringDamperExt(
            markerNumbers=[m_ground_coord, m_crank_rot], stiffness=0.0, damping=p[kin.P_VC],
            dynamicFrictionForce=p[kin.P_MUC], frictionProportionalZone=p[kin.P_WZ]))
        mbs.AddObject(eii.ObjectConnectorCoordinateSpringDamperExt(
            markerNumbers=[m_ground_coord, m_slider_y], stiffness=0.0, damping=p[kin.P_VS],
            dynamicFrictionForce=p[kin.P_MUS], frictionProportionalZone=p[kin.P_VZ]))

        # motor torque and (inverse mode) prescribed crank angle
        l_torque = mbs.AddLoad(eii.LoadCoordinate(markerNumber=m_crank_rot, load=0.0))
        j_drive = mbs.AddObject(eii.CoordinateConstraint(
            markerNumbers=[m_ground_coord, m_crank_rot], offset=0.0, velocityLevel=True,
            activeConnector=False))

        mbs.SetPreStepUserFunction(self._exudyn_prestep)
        mbs.Assemble()

        sd = mbs.systemData
        self._sd = sd
        self._n_crank, self._n_rod, self._n_slider = n_crank, n_rod, n_slider
        self._j_bearing, self._j_guide, self._j_drive = j_bearing, j_guide, j_drive
        self._l_torque = l_torque
        self._i_crank = list(sd.GetNodeLTGODE2(n_crank))
        self._i_rod = list(sd.GetNodeLTGODE2(n_rod))
        self._i_slider = list(sd.GetNodeLTGODE2(n_slider))
        self._i_theta = self._i_crank[2]
        self._i_sy = self._i_slider[1]
        self._i_bearing = list(sd.GetObjectLTGAE(j_bearing))
        self._i_drive = list(sd.GetObjectLTGAE(j_drive))
        self._n_ode2 = sd.ODE2Size()
        self._n_ae = sd.AEsize()
        # cached bound methods for the per-step hot path
        self._get_q = sd.GetODE2Coordinates
        self._get_v = sd.GetODE2Coordinates_t
        self._get_ae = sd.GetAECoordinates
        self._set_load = mbs.SetLoadParameter
        self._set_object = mbs.SetObjectParameter

        self._solver = exu.MainSolverImplicitSecondOrder()
        self._settings = self._make_settings()
        self._drive_active = False
        self._hook = None  # per-step callable used by _exudyn_prestep

    def _make_settings(self):
        s = exu.SimulationSettings()
        s.solution.file.write = False
        s.solution.sensors.active = False
        s.solution.restart.write = False
        s.solution.file.writeInitialValues = False
        s.show.statistics = False
        s.show.computationTime = False
        s.show.globalTimers = False
        ti = s.timeIntegration
        ti.verboseMode = 0
        ti.verboseModeFile = 0
        ti.adaptiveStep = False
        ti.automaticStepSize = False
        ti.generalizedAlpha.spectralRadius = self._spectral_radius
        ti.generalizedAlpha.computeInitialAccelerations = True
        ti.newton.useModifiedNewton = False
        ti.newton.relativeTolerance = self._relative_tolerance
        ti.newton.absoluteTolerance = self._absolute_tolerance
        ti.newton.maxIterations = 25
        s.linearSolver.solverType = exu.LinearSolverType.EXUdense
        return s

    # ------------------------------------------------------------- properties
    @property
    def parameters(self) -> np.ndarray:
        """Copy of the mechanism parameter vector the model was built from."""
        return self._p.copy()

    @property
    def closed(self) -> bool:
        """True after :meth:`close`."""
        return self._closed

    # ------------------------------------------------------------ state access
    def crank_state(self):
        """Crank angle [rad] and speed [rad/s] of the current state.

        Inside a ``prestep`` callback this is the state at the step start.
        """
        i = self._i_theta
        return self._get_q()[i], self._get_v()[i]

    def set_torque(self, tau: float) -> None:
        """Set the motor torque [N m] (about +z, on the crank).

        Called inside ``prestep(t_k)`` it sets the torque at the step END
        ``t_k+1`` (see the module docstring); called before :meth:`run` it
        sets the torque at the start time too.
        """
        self._torque = tau
        self._set_load(self._l_torque, "load", tau)

    @property
    def torque(self) -> float:
        """The motor torque currently applied [N m]."""
        return self._torque

    def slider_state(self):
        """Slider position [m] and speed [m/s] along y of the current state."""
        i = self._i_sy
        return self._get_q()[i], self._get_v()[i]

    def bearing_force(self) -> np.ndarray:
        """Force [N] the ground exerts on the crank at the pivot, global (x, y)."""
        lam = self._get_ae()
        return -lam[self._i_bearing]

    def guide_force(self) -> float:
        """Force [N] along x the guide exerts on the slider."""
        return -float(self._mbs.GetObjectOutput(self._j_guide, _FORCE))

    def energy(self):
        """Kinetic and potential energy [J] of the current Exudyn state.

        Computed from the bodies' own coordinates and velocities (not from the
        reduced model), with the zero level of potential energy at y = 0.

        Returns
        -------
        kinetic, potential : float
        """
        p = self._p
        q = self._get_q()
        v = self._get_v()
        kinetic = 0.0
        potential = 0.0
        for idx, mass, j_ref, com in (
            (self._i_crank, p[kin.P_MC], p[kin.P_JCO], (p[kin.P_XC], p[kin.P_YC])),
            (self._i_rod, p[kin.P_MR], p[kin.P_JRG] + p[kin.P_MR] * (p[kin.P_XR] ** 2 + p[kin.P_YR] ** 2),
             (p[kin.P_XR], p[kin.P_YR])),
        ):
            phi, w = q[idx[2]], v[idx[2]]
            cp, sp = math.cos(phi), math.sin(phi)
            gx, gy = cp * com[0] - sp * com[1], sp * com[0] + cp * com[1]
            vx = v[idx[0]] - w * gy
            vy = v[idx[1]] + w * gx
            j_cog = j_ref - mass * (com[0] ** 2 + com[1] ** 2)
            kinetic += 0.5 * mass * (vx * vx + vy * vy) + 0.5 * j_cog * w * w
            potential += mass * p[kin.P_G] * (q[idx[1]] + gy)
        svx, svy = v[self._i_slider[0]], v[self._i_slider[1]]
        kinetic += 0.5 * p[kin.P_MS] * (svx * svx + svy * svy)
        potential += p[kin.P_MS] * p[kin.P_G] * q[self._i_slider[1]]
        return float(kinetic), float(potential)

    # ------------------------------------------------------------------ reset
    def consistent_coordinates(self, theta0: float, omega0: float = 0.0):
        """Node coordinates and velocities consistent with a crank state.

        Returns
        -------
        q, v : ndarray, shape (n_ode2,)
            Exudyn ODE2 coordinates [m, rad] and their time derivatives.
        """
        p = self._p
        c = p[kin.P_C]
        theta0 = float(theta0)
        omega0 = float(omega0)
        ys, dys, _ = kin.slider_position(theta0, p)
        th_r, dth_r, _ = kin.rod_angle(theta0, p)
        s, co = math.sin(theta0), math.cos(theta0)
        q = np.zeros(self._n_ode2)
        v = np.zeros(self._n_ode2)
        q[self._i_crank] = [0.0, 0.0, theta0]
        v[self._i_crank] = [0.0, 0.0, omega0]
        # crank pin P = R(theta) (0, c), dP/dtheta = R(theta) (-c, 0)
        q[self._i_rod] = [-c * s, c * co, th_r]
        v[self._i_rod] = [-c * co * omega0, -c * s * omega0, dth_r * omega0]
        q[self._i_slider] = [0.0, ys]
        v[self._i_slider] = [0.0, dys * omega0]
        return q, v

    def reset(self, theta0: float = 0.0, omega0: float = 0.0) -> None:
        """Put every body in the state consistent with crank angle and speed.

        Sets the initial and current coordinates and velocities of all nodes
        from the kinematics (E1 and the rod angle), clears the constraint
        forces, sets the motor torque to zero and the time to zero.

        Parameters
        ----------
        theta0 : float
            Crank angle [rad].
        omega0 : float
            Crank speed [rad/s].
        """
        self._check_open()
        q, v = self.consistent_coordinates(theta0, omega0)
        zero_ae = np.zeros(self._n_ae)
        sd = self._sd
        for config in (exu.ConfigurationType.Initial, exu.ConfigurationType.Current,
                       exu.ConfigurationType.StartOfStep):
            sd.SetODE2Coordinates(q, configuration=config)
            sd.SetODE2Coordinates_t(v, configuration=config)
            sd.SetODE2Coordinates_tt(np.zeros(self._n_ode2), configuration=config)
            sd.SetAECoordinates(zero_ae, configuration=config)
        self.set_torque(0.0)
        self._set_object(self._j_drive, "offset", float(omega0))

    # -------------------------------------------------------------------- run
    def run(self, t_end: float, step: float, prestep: Optional[Callable[[float], None]] = None,
            record: bool = True) -> dict:
        """Forward dynamics: torque in, motion out, from the current state.

        Parameters
        ----------
        t_end : float
            Duration [s]; must be a whole number ``n`` of steps. Times in the
            result count from the start of this run.
        step : float
            Fixed time step [s].
        prestep : callable, optional
            ``prestep(t_start)`` is called before every step with the step's
            start time [s] (``0, step, .., (n-1) step``); it may read
            :meth:`crank_state` (the state at ``t_start``) and sets the
            torque at the step END with :meth:`set_torque`. Without it the
            torque set before ``run`` is held.
        record : bool
            If False, only the final state is returned (arrays of length 1)
            and no per-step reads are made (the cheapest way to run).

        Returns
        -------
        dict of ndarray
            ``t`` [s], ``theta`` [rad], ``omega`` [rad/s], ``slider_y`` [m],
            ``slider_v`` [m/s], ``torque`` [N m] (the motor torque applied at
            ``t``), ``bearing_force`` [N] (shape (n+1, 2), force of the ground
            on the crank); ``n + 1`` samples: every step start plus the final
            state (see the module docstring).

        Raises
        ------
        SimulationError
            If the step does not divide ``t_end`` or the solver fails.
            Exceptions raised by ``prestep`` stop the run and are re-raised.
        """
        return self._run(t_end, step, prestep, record, inverse=None)

    def run_inverse(self, motion: Callable, t_end: float, step: float, record: bool = True) -> dict:
        """Inverse dynamics: crank motion prescribed, motor torque out.

        The model is reset to ``motion(0)`` (angle and speed) and the crank
        speed is constrained to ``motion(t)[1]`` at every step end (velocity
        level, see the module docstring); the constraint force is the motor
        torque.

        Parameters
        ----------
        motion : callable
            ``motion(t) -> (theta, omega, alpha)`` [rad, rad/s, rad/s^2]
            (floats or 0-d arrays). ``theta(0)`` and ``omega(0)`` set the
            initial state, ``omega(t)`` is imposed; the motion must start with
            zero acceleration.
        t_end, step : float
            Duration and fixed step [s].
        record : bool
            As in :meth:`run`.

        Returns
        -------
        dict of ndarray
            As :meth:`run`; ``torque`` is the torque the motor must apply for
            the motion (same sign convention as (E8)), from the constraint
            force; ``theta`` and ``omega`` are Exudyn's (the angle drifts from
            ``theta(t)`` by O(step^2)).
        """
        th0, w0, _ = motion(0.0)
        self.reset(float(th0), float(w0))
        return self._run(t_end, step, None, record, inverse=motion)

    def solver_statistics(self) -> dict:
        """Counters of the last run: steps, Newton iterations, Jacobian evaluations."""
        it = self._solver.it
        return {
            "steps": int(it.numberOfSteps),
            "newton_iterations": int(it.newtonStepsCount),
            "jacobians": int(it.newtonJacobiCount),
            "discontinuous_iterations": int(it.discontinuousIterationsCount),
        }

    # ---------------------------------------------------------------- internal
    def _check_open(self) -> None:
        if self._closed:
            raise SimulationError("MultibodyModel is closed")

    def _exudyn_prestep(self, mbs, t):  # Exudyn passes the END time of the coming step
        hook = self._hook
        if hook is None:
            return True
        try:
            hook()
        except BaseException as exc:  # noqa: BLE001 - re-raised after the solve
            self._hook_error = exc
            return False
        return True

    def _run(self, t_end, step, prestep, record, inverse):
        self._check_open()
        step = float(step)
        t_end = float(t_end)
        if not (step > 0.0 and math.isfinite(step)):
            raise SimulationError(f"step={step!r} s must be > 0")
        n = int(round(t_end / step))
        if n < 1 or abs(n * step - t_end) > 1e-9 * max(t_end, step):
            raise SimulationError(
                f"t_end={t_end!r} s is not a positive whole number of steps of {step!r} s")
        sim = self._settings
        sim.timeIntegration.numberOfSteps = n
        sim.timeIntegration.startTime = 0.0
        sim.timeIntegration.endTime = n * step
        sim.timeIntegration.initialStepSize = step
        sim.timeIntegration.minimumStepSize = step * 0.5

        # start from the current state (after reset() it equals the initial one)
        sd = self._sd
        cur, ini = exu.ConfigurationType.Current, exu.ConfigurationType.Initial
        sd.SetODE2Coordinates(sd.GetODE2Coordinates(configuration=cur), configuration=ini)
        sd.SetODE2Coordinates_t(sd.GetODE2Coordinates_t(configuration=cur), configuration=ini)

        self._hook_error = None
        inverse_mode = inverse is not None
        if inverse_mode != self._drive_active:
            self._set_object(self._j_drive, "activeConnector", inverse_mode)
            self._drive_active = inverse_mode
        if inverse_mode:
            self.set_torque(0.0)

        get_q, get_v, get_ae = self._get_q, self._get_v, self._get_ae
        i_theta, i_sy = self._i_theta, self._i_sy
        ib0, ib1 = self._i_bearing
        i_drive = self._i_drive[0]
        set_offset = self._set_object
        j_drive = self._j_drive

        ts = []
        rows = []  # (theta, omega, y_s, v_s, torque, fx, fy)
        k_box = [0]

        if inverse_mode:
            def hook():
                k = k_box[0]
                q = get_q()
                v = get_v()
                lam = get_ae()
                if record:
                    ts.append(k * step)
                    rows.append((q[i_theta], v[i_theta], q[i_sy], v[i_sy], -lam[i_drive],
                                 -lam[ib0], -lam[ib1]))
                k += 1
                k_box[0] = k
                set_offset(j_drive, "offset", float(inverse(k * step)[1]))
        else:
            model = self

            def hook():
                k = k_box[0]
                if record:
                    q = get_q()
                    v = get_v()
                    lam = get_ae()
                    ts.append(k * step)
                    rows.append((q[i_theta], v[i_theta], q[i_sy], v[i_sy], model._torque,
                                 -lam[ib0], -lam[ib1]))
                if prestep is not None:
                    prestep(k * step)
                k_box[0] = k + 1

        self._hook = hook
        try:
            ok = self._solver.SolveSystem(self._mbs, sim)
        except Exception as exc:  # Exudyn raises RuntimeError on solver failure
            self._hook = None
            if self._hook_error is not None:
                raise self._hook_error from exc
            raise SimulationError(f"Exudyn solver failed: {exc}") from exc
        finally:
            self._hook = None
        if self._hook_error is not None:
            raise self._hook_error
        if not ok or k_box[0] != n:
            raise SimulationError(
                f"Exudyn solver stopped after {k_box[0]} of {n} steps "
                f"({self._solver.GetErrorString() if hasattr(self._solver, 'GetErrorString') else ''})")

        # final state
        q = get_q()
        v = get_v()
        lam = get_ae()
        tau_final = -lam[i_drive] if inverse_mode else self._torque
        ts.append(n * step)
        rows.append((q[i_theta], v[i_theta], q[i_sy], v[i_sy], tau_final, -lam[ib0], -lam[ib1]))
        data = np.array(rows, dtype=float)
        return {
            "t": np.array(ts, dtype=float),
            "theta": data[:, 0].copy(),
            "omega": data[:, 1].copy(),
            "slider_y": data[:, 2].copy(),
            "slider_v": data[:, 3].copy(),
            "torque": data[:, 4].copy(),
            "bearing_force": data[:, 5:7].copy(),
        }

    # ------------------------------------------------------------------ close
    def close(self) -> None:
        """Release the Exudyn system (``SystemContainer.Reset()``); idempotent."""
        if not self._closed:
            self._hook = None
            self._sc.Reset()
            self._closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def __del__(self):  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass
