"""Rig files: a whole servo-actuated mechanism described in TOML.

A rig describes a planar one-degree-of-freedom linkage as data, plus the drive
train that moves it (see ``docs/rigs.md`` for the format and
``prototype/rigs/paper.toml`` for a commented example):

``[linkage]``
    gravity, the driven joint (``input_joint``) and the input angle of the
    assembly pose;
``[bodies.NAME]``
    one rigid body each: a mesh (units, mass or density; optional centre of
    gravity and inertia overrides) or explicit mass properties, its pose in
    the assembly ``[x, y, phi_deg]``, named ``points`` in its own frame;
    ``attached_to = "OTHER"`` fixes it rigidly to another body (a payload on
    a slider, a tool on a ram);
``[joints.NAME]``
    ``type = "revolute"`` or ``"prismatic"`` between ``body_a`` (or
    ``"ground"``) and ``body_b``, at ``point_a``/``point_b`` (a point name or
    coordinates in that body's frame; for the ground, assembly coordinates),
    a prismatic joint's ``axis`` in ``body_a``'s frame, and Coulomb + viscous
    friction on the joint's relative coordinate;
``[springs.NAME]``, ``[counterweights.NAME]``, ``[forces.NAME]``
    springs between points, point masses on bodies, process forces (a force
    on a body point along a fixed direction, tabulated against the point's
    position or the master angle);
``[transmission]``
    gearbox ratio, efficiency, inertia at the motor side, drag torque;
``[motor]``, ``[controller]``, ``[drive]``, ``[limits]``, ``[cycle]``
    the PMSM, the cascade controller, the drive, the optimisation limits and
    the rise-dwell-return cycle.

Values are SI unless the key carries a unit suffix (``_deg``, ``_rpm``),
converted here. Unknown or misspelt keys, missing required keys, values out
of range, a linkage that does not have exactly one degree of freedom, joint
points that do not meet in the assembly pose: each is a
:class:`prototype.errors.RigError` whose one-line message names the file, the
key and the value, and what is allowed.

A rig is named by a bundled name (``prototype rig`` lists them) or by a path
to a TOML file; relative mesh paths are resolved against the rig file's
folder. :meth:`Rig.with_overrides` changes values by dotted keys
(``joints.guide.coulomb``, ``bodies.crank.points.pin``, ``motor.resistance``,
``payload.mass``) and re-runs exactly the validation and assembly of a file.
"""
from __future__ import annotations

import copy
import dataclasses
import difflib
import functools
import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from .errors import MeshError, RigError
from .mechanism import linkage as lkmod
from .tomlfile import load_toml

RIGS_DIR = Path(__file__).parent / "rigs"


def bundled_rigs() -> list[str]:
    """Names of the rigs shipped with the package."""
    return sorted(p.stem for p in RIGS_DIR.glob("*.toml"))


def _f(doc, unit="", *, min=None, min_inclusive=False, max=None, default=dataclasses.MISSING, choices=None):
    """A dataclass field with its documentation, unit and allowed range (or choices)."""
    meta = {"doc": doc, "unit": unit, "min": min, "min_inclusive": min_inclusive, "max": max, "choices": choices}
    if default is dataclasses.MISSING:
        return field(metadata=meta)
    return field(default=default, metadata=meta)


# --------------------------------------------------------------------------- sections


@dataclass(frozen=True)
class LinkageSpec:
    """``[linkage]``: the driven joint and gravity."""

    input_joint: str = _f("name of the driven revolute joint between the ground and the input body")
    input_angle_at_pose_deg: float = _f("input angle theta of the assembly pose of the bodies", "deg", default=0.0)
    gravity: float = _f("gravitational acceleration along -y of the motion plane", "m/s^2", min=0.0,
                        min_inclusive=True, default=9.81)


@dataclass(frozen=True)
class BodySpec:
    """``[bodies.NAME]``: one rigid body, from a CAD mesh and/or explicit values.

    Either ``mass`` or ``density`` scales the mesh. ``center_of_mass``,
    ``inertia_at_com`` (about the plane normal through the CoG) and
    ``inertia_about_origin`` (about the plane normal through the frame origin)
    override what the mesh gives. ``pose`` places the body frame in the
    assembly; ``points`` are named points in the body frame [m].
    """

    mesh: str | None = _f("mesh file (STL, OBJ, PLY...), relative to the rig file", default=None)
    units: str = _f("length unit of the mesh coordinates: 'm' or 'mm'", default="m")
    mass: float | None = _f("mass", "kg", min=0.0, min_inclusive=True, default=None)
    density: float | None = _f("density (alternative to mass)", "kg/m^3", min=0.0, default=None)
    center_of_mass: tuple | None = _f("centre of gravity override, in the body frame", "m", default=None)
    inertia_at_com: float | None = _f("moment of inertia about the plane normal through the CoG (override)",
                                      "kg m^2", min=0.0, min_inclusive=True, default=None)
    inertia_about_origin: float | None = _f(
        "moment of inertia about the plane normal through the frame origin (override)", "kg m^2", min=0.0,
        min_inclusive=True, default=None)
    pose: tuple | None = _f("assembly pose of the body frame: [x (m), y (m), phi (deg)]", default=None)
    points: dict | None = _f("named points in the body frame: {name = [x, y]}", "m", default=None)
    attached_to: str | None = _f("body this one is rigidly fixed to (its mass joins that body's)", default=None)
    part: str | None = _f("[cad] assembly: the part this body is (by name)", default=None)
    parts: tuple | None = _f("[cad] assembly: several parts that move together (by name)", default=None)
    points_assembly: dict | None = _f(
        "named points in assembly coordinates (where a pin axis pierces the motion plane): {name = [x, y(, z)]}",
        "m", default=None)


@dataclass(frozen=True)
class CadSpec:
    """``[cad]``: a CAD assembly (STEP, glTF/GLB) as the source of bodies, poses and mass properties.

    Bodies name their part (``part``) or parts (``parts``); their pose in the
    assembly and their mass properties (at the body's ``mass`` or
    ``density``) come from the assembly, projected onto the motion plane.
    """

    assembly: str = _f("assembly file (.step/.stp needs the [cad] extra; .glb/.gltf), relative to the rig file")
    units: str | None = _f("length unit of the file's numbers: 'm' or 'mm' (unset: the unit the file declares)",
                           default=None, choices=(None, "m", "mm"))
    plane: str = _f("motion plane: x-y, y-z or z-x", default="x-y", choices=("x-y", "y-z", "z-x"))
    tolerance_mm: float = _f("STEP tessellation: largest facet-to-surface distance", "mm", min=0.0, default=0.01)
    accept_open: bool = _f("accept parts that are not closed solids (with a warning of their volume error)",
                           default=False)


@dataclass(frozen=True)
class JointSpec:
    """``[joints.NAME]``: a revolute or prismatic joint, with friction on its relative coordinate."""

    type: str = _f("joint type", choices=("revolute", "prismatic"))
    body_a: str = _f("first body, or 'ground'")
    point_a: Any = _f("point of body_a: a point name or [x, y] in body_a's frame (ground: assembly coordinates)", "m")
    body_b: str = _f("second body, or 'ground'")
    point_b: Any = _f("point of body_b: a point name or [x, y] in body_b's frame", "m")
    axis: tuple | None = _f("prismatic: direction of the guide line in body_a's frame", default=None)
    coulomb: float = _f("Coulomb friction on the relative coordinate (torque for revolute, force for prismatic)",
                        "N m or N", min=0.0, min_inclusive=True, default=0.0)
    viscous: float = _f("viscous friction coefficient on the relative coordinate", "N m s or N s/m", min=0.0,
                        min_inclusive=True, default=0.0)
    speed_zone: float | None = _f(
        "relative speed below which the Coulomb friction is regularised linearly (default 0.01 rad/s, 1 mm/s)",
        "rad/s or m/s", min=0.0, default=None)


@dataclass(frozen=True)
class SpringSpec:
    """``[springs.NAME]``: a linear spring between two points, ``V = 1/2 k (l - l0)^2``."""

    body_a: str = _f("first body, or 'ground'")
    point_a: Any = _f("point of body_a (name or [x, y])", "m")
    body_b: str = _f("second body, or 'ground'")
    point_b: Any = _f("point of body_b (name or [x, y])", "m")
    stiffness: float = _f("stiffness k", "N/m", min=0.0, min_inclusive=True)
    free_length: float = _f("free length l0", "m", min=0.0, min_inclusive=True)


@dataclass(frozen=True)
class CounterweightSpec:
    """``[counterweights.NAME]``: a point mass fixed on a body."""

    body: str = _f("body carrying the counterweight")
    point: Any = _f("where: a point name or [x, y] in the body frame", "m")
    mass: float = _f("mass", "kg", min=0.0, min_inclusive=True)


@dataclass(frozen=True)
class ForceSpec:
    """``[forces.NAME]``: a process force on a body point along a fixed direction of the assembly.

    The force ON the body is ``F d`` (``d`` the unit ``direction``); ``F``
    [N] is tabulated against ``position`` (the point's coordinate along ``d``,
    [m]) or ``master_deg`` (the master angle within the cycle); ``acts``
    gates it by the direction of the point's motion along ``d``.
    """

    body: str = _f("body the force acts on")
    point: Any = _f("point of application (name or [x, y] in the body frame)", "m")
    direction: tuple = _f("direction d of the force in the assembly (normalised)")
    force: tuple = _f("table of the force F along d (positive: along d)", "N")
    position: tuple | None = _f("table abscissa: the point's position along d (strictly increasing)", "m", default=None)
    master_deg: tuple | None = _f("table abscissa: the master angle (strictly increasing)", "deg", default=None)
    acts: str = _f("when the force acts", choices=("both", "positive", "negative"), default="both")
    speed_zone: float = _f("speed of the point along d over which 'positive'/'negative' switch on", "m/s",
                           min=0.0, default=1e-3)


@dataclass(frozen=True)
class OutputSpec:
    """``[output]``: the process-relevant output coordinate (cam tables in mm, output-coordinate cams).

    With ``direction``: the travel of ``point`` of ``body`` along that fixed
    direction of the assembly [m]; without: the rotation of ``body`` [rad].
    Both are measured from their value at the cycle's start angle.
    """

    body: str = _f("the output body (slider, rocker, tool carrier)")
    point: Any = _f("point of the output body (name or [x, y] in its frame)", "m", default=None)
    direction: tuple | None = _f("direction of the travel in the assembly (unset: the body's rotation)", default=None)
    label: str = _f("what the output is, for tables and figures", default="")


@dataclass(frozen=True)
class TransmissionSpec:
    """``[transmission]``: gearbox or belt between the motor and the input (default: direct drive)."""

    ratio: float = _f("ratio i_g = motor angle / input angle", "-", min=0.0, default=1.0)
    efficiency: float = _f("mesh efficiency eta in the direction of power flow", "-", min=0.0, max=1.0, default=1.0)
    inertia: float = _f("gearbox inertia at the motor side J_gear", "kg m^2", min=0.0, min_inclusive=True,
                        default=0.0)
    drag_torque: float = _f("no-load drag torque at the motor side", "N m", min=0.0, min_inclusive=True, default=0.0)
    speed_zone: float = _f("motor speed over which drag and efficiency blend through zero", "rad/s", min=0.0,
                           default=0.01)
    torque_zone: float = _f("motor torque over which the efficiency blends through zero power", "N m", min=0.0,
                            default=0.01)


@dataclass(frozen=True)
class MotorSpec:
    """``[motor]``: PMSM dq model with iron-loss resistance (E10-E18)."""

    resistance: float = _f("stator resistance R", "ohm", min=0.0)
    iron_loss_resistance: float = _f("iron-loss (core) resistance R_c", "ohm", min=0.0)
    inductance_d: float = _f("d-axis inductance L_d", "H", min=0.0)
    inductance_q: float = _f("q-axis inductance L_q", "H", min=0.0)
    pole_pairs: int = _f("pole pairs p", "-", min=0.0)
    torque_constant: float = _f("torque constant K_t", "N m/A", min=0.0)
    rotor_inertia: float = _f("rotor moment of inertia J_motor (reflected to the input as i_g^2 J_motor)",
                              "kg m^2", min=0.0, min_inclusive=True, default=0.0)
    # -- ratings and thermal data for sizing (prototype.sizing); optional, datasheet values (RMS currents)
    stall_torque: float | None = _f("continuous standstill torque M_0", "N m", min=0.0, default=None)
    stall_current: float | None = _f("standstill current I_0 (RMS)", "A", min=0.0, default=None)
    rated_torque: float | None = _f("rated torque M_n (S1 at the rated speed)", "N m", min=0.0, default=None)
    rated_speed_rpm: float | None = _f("rated speed n_n", "rpm", min=0.0, default=None)
    peak_torque: float | None = _f("peak torque M_max", "N m", min=0.0, default=None)
    peak_current_rms: float | None = _f("motor peak current I_max (RMS)", "A", min=0.0, default=None)
    max_speed_rpm: float | None = _f("maximum speed n_max", "rpm", min=0.0, default=None)
    catalog_rotor_inertia: float | None = _f("datasheet rotor inertia J_motor (inertia ratio)", "kg m^2", min=0.0,
                                             default=None)
    thermal_time_constant_min: float | None = _f("thermal time constant t_th", "min", min=0.0, default=None)
    max_winding_temperature_c: float | None = _f("winding temperature limit T_max", "degC", min=0.0, default=None)
    magnet_temperature_coefficient: float | None = _f("magnet temperature coefficient alpha_m of K_t", "1/K",
                                                      min=-0.01, min_inclusive=True, max=0.0, default=None)
    thermal_resistance_1: float | None = _f("thermal resistance winding -> housing R_th1", "K/W", min=0.0, default=None)
    thermal_capacitance_1: float | None = _f("heat capacity of the winding C_th1", "J/K", min=0.0, default=None)
    thermal_resistance_2: float | None = _f("thermal resistance housing -> ambient R_th2", "K/W", min=0.0, default=None)
    thermal_capacitance_2: float | None = _f("heat capacity of the housing C_th2", "J/K", min=0.0, default=None)


@dataclass(frozen=True)
class ControllerSpec:
    """``[controller]``: sampled cascade controller (E19), at the motor side."""

    position_gain: float = _f("position P gain K_P^p", "1/s", min=0.0, min_inclusive=True)
    velocity_feedforward: float = _f("velocity feed-forward gain K_FF^p", "-", min=0.0, min_inclusive=True)
    velocity_gain: float = _f("velocity P gain K_P^v", "A s/rad", min=0.0, min_inclusive=True)
    velocity_integral_gain: float = _f("velocity integral gain K_I^v", "A/rad", min=0.0, min_inclusive=True)
    current_gain: float = _f("current P gain K_P^dq", "V/A", min=0.0, min_inclusive=True)
    current_integral_gain: float = _f("current integral gain K_I^dq", "V/(A s)", min=0.0, min_inclusive=True)
    position_period: float = _f("position loop sampling period T_p", "s", min=0.0)
    velocity_period: float = _f("velocity loop sampling period T_v", "s", min=0.0)
    current_period: float = _f("current loop sampling period T_i", "s", min=0.0)


@dataclass(frozen=True)
class DriveSpec:
    """``[drive]``: inverter, DC bus, rectifier and brake chopper (E20-E25)."""

    dc_bus_peak_voltage: float = _f("rectified peak DC voltage v_dc_up = sqrt(2) v_ll", "V", min=0.0)
    chopper_on_voltage: float = _f("brake chopper switch-on voltage v_on_R", "V", min=0.0)
    capacitance: float = _f("DC-bus capacitance C", "F", min=0.0)
    grid_frequency: float = _f("grid frequency f", "Hz", min=0.0)
    inverter_resistance: float = _f("inverter conduction loss resistance R_inv", "ohm", min=0.0, min_inclusive=True)
    igbt_loss_factor: float = _f("inverter switching loss factor K_igbt", "V", min=0.0, min_inclusive=True)
    load_independent_losses: float = _f("load-independent electronics losses P_li", "W", min=0.0, min_inclusive=True)
    peak_current: float = _f("drive peak current (limit on i_q*)", "A", min=0.0)
    active_front_end: bool = _f("regenerative rectifier: P_el may go negative", default=False)
    # -- ratings for sizing (prototype.sizing); optional, datasheet values (RMS currents)
    rated_current_rms: float | None = _f("drive continuous output current (RMS)", "A", min=0.0, default=None)
    peak_current_rms: float | None = _f("drive peak output current (RMS)", "A", min=0.0, default=None)
    brake_resistor_power: float | None = _f("brake resistor continuous power", "W", min=0.0, default=None)
    brake_resistor_resistance: float | None = _f("brake resistor resistance", "ohm", min=0.0, default=None)


@dataclass(frozen=True)
class LimitsSpec:
    """``[limits]``: optimisation limits (input side, except the motor torque). Unset: defaults from Poly5."""

    tracking_error_deg: float = _f("max |theta* - theta| of the input", "deg", min=0.0, default=0.5)
    kinematic_factor: float = _f("unset kinematic limits are this factor times the Poly5 peaks", "-", min=0.0, default=3.0)
    speed: float | None = _f("max |w*| of the input", "rad/s", min=0.0, default=None)
    acceleration: float | None = _f("max |alpha*| of the input", "rad/s^2", min=0.0, default=None)
    jerk: float | None = _f("max |jerk*| of the input", "rad/s^3", min=0.0, default=None)
    torque: float | None = _f("max |tau_m| of the motor (unset: peak of the Poly5 law)", "N m", min=0.0, default=None)


@dataclass(frozen=True)
class CycleSpec:
    """``[cycle]``: the rise-dwell-return electronic cam of the input angle.

    ``coordinates = "input"`` (default): the rise goes from ``start_deg`` by
    ``rise_deg`` of the input. ``coordinates = "output"``: the cycle is the
    task of the ``[output]``: its stroke (``output_stroke_mm`` for a travel,
    ``output_stroke_deg`` for a rotation) from ``output_start_mm`` /
    ``output_start_deg`` (the absolute output coordinate in the assembly:
    ``d . r_P`` along the output direction, or the body's angle; unset: the
    output's limit position, d output/d theta = 0, nearest ``start_deg``).
    The input angles of the rise follow by inverse position analysis
    (:mod:`prototype.motion.outputcam`): ``start_deg`` and ``rise_deg`` are
    then replaced by the derived values (as given they only pick the solution
    nearest ``start_deg``), so that a changed linkage performs the same task.
    The output keys may also be given with ``coordinates = "input"``: they
    then describe the same task for ``prototype design`` and are not used.
    """

    master_speed_rpm: float = _f("master axis speed", "rpm", min=0.0, default=500.0)
    start_deg: float = _f("input angle at the start of the rise (and the end of the return)", "deg", default=0.0)
    rise_deg: float = _f("input stroke of the rise", "deg", min=0.0, default=100.0)
    rise_master_deg: float = _f("master angle of the rise", "deg", min=0.0, default=360.0)
    dwell_master_deg: float = _f("master angle of the dwell", "deg", min=0.0, min_inclusive=True, default=30.0)
    return_master_deg: float = _f("master angle of the return", "deg", min=0.0, default=360.0)
    coordinates: str = _f("what the rise is stated in: 'input' (start_deg, rise_deg) or 'output' (the output_* keys)",
                          default="input", choices=("input", "output"))
    output_stroke_mm: float | None = _f("stroke of the rise along the [output] travel direction (signed)", "mm",
                                        default=None)
    output_start_mm: float | None = _f(
        "[output] travel position at the start of the rise, d . r_P in the assembly (unset: the limit position "
        "nearest start_deg)", "mm", default=None)
    output_stroke_deg: float | None = _f("stroke of the rise of a rotation [output] (signed)", "deg", default=None)
    output_start_deg: float | None = _f(
        "angle of a rotation [output] body at the start of the rise, in the assembly (unset: the limit position "
        "nearest start_deg)", "deg", default=None)


#: scalar sections: name -> spec class (each one table of keys)
_SECTIONS = {
    "linkage": LinkageSpec,
    "cad": CadSpec,
    "output": OutputSpec,
    "transmission": TransmissionSpec,
    "motor": MotorSpec,
    "controller": ControllerSpec,
    "drive": DriveSpec,
    "limits": LimitsSpec,
    "cycle": CycleSpec,
}
_OPTIONAL_SECTIONS = ("cad", "output", "transmission", "limits", "cycle")
#: named sections: name -> spec class (a table of named tables)
_NAMED = {
    "bodies": BodySpec,
    "joints": JointSpec,
    "springs": SpringSpec,
    "counterweights": CounterweightSpec,
    "forces": ForceSpec,
}
_TOP_KEYS = {"name", "description", "notes", *_SECTIONS, *_NAMED}
_DEFAULT_ZONE = {"revolute": 0.01, "prismatic": 1e-3}


# --------------------------------------------------------------------------- resolved bodies


@dataclass(frozen=True)
class BodyProperties:
    """Mass properties of one body as given by its mesh and the rig file (planar, about the plane normal).

    Attributes
    ----------
    name : str
    mass : float
        [kg].
    com : tuple of 2 floats
        CoG in the body frame [m].
    inertia_at_com : float
        Moment of inertia about the plane normal through the CoG [kg m^2].
    sources : dict
        Where each value came from: ``'mesh'``, ``'rig file'``...
    mesh_values : dict
        What the mesh alone gives (``com``, ``inertia_at_com``), if there is a mesh.
    max_distance_from_com : float or None
        Largest distance from the CoG to a point of the mesh [m] (None without mesh).
    """

    name: str
    mass: float
    com: tuple
    inertia_at_com: float
    sources: dict
    mesh_values: dict
    max_distance_from_com: float | None
    mesh_path: str | None = None

    def inertia_about_origin(self) -> float:
        """Moment of inertia about the plane normal through the body frame's origin [kg m^2]."""
        return self.inertia_at_com + self.mass * (self.com[0] ** 2 + self.com[1] ** 2)


@dataclass(frozen=True)
class Rig:
    """A validated rig: every section as a frozen dataclass in SI units, and the assembled linkage.

    Use :func:`load_rig` to make one; :meth:`with_overrides` returns a changed copy.
    """

    name: str
    description: str
    path: Path | None
    linkage_spec: LinkageSpec
    cad: CadSpec | None
    output: OutputSpec | None
    bodies: dict
    joints: dict
    springs: dict
    counterweights: dict
    forces: dict
    transmission: TransmissionSpec
    motor: MotorSpec
    controller: ControllerSpec
    drive: DriveSpec
    limits: LimitsSpec
    cycle: CycleSpec
    notes: tuple = ()
    body_properties: dict = field(default_factory=dict, compare=False)
    linkage: Any = field(default=None, compare=False)
    raw: dict = field(default_factory=dict, compare=False, repr=False)

    # ------------------------------------------------------------------ derived
    @property
    def payload_mass(self) -> float:
        """Mass of the body named ``payload`` [kg] (0 without one)."""
        bp = self.body_properties.get("payload")
        return float(bp.mass) if bp is not None else 0.0

    @property
    def input_body(self) -> str:
        """Name of the body the motor drives."""
        j = self.joints[self.linkage_spec.input_joint]
        return j.body_b if j.body_a == lkmod.GROUND else j.body_a

    def reflected_inertia(self) -> float:
        """Rotor and gearbox inertia reflected to the input, ``i_g^2 (J_motor + J_gear)`` [kg m^2]."""
        tr = self.transmission
        return tr.ratio ** 2 * (self.motor.rotor_inertia + tr.inertia)

    def with_payload(self, mass) -> "Rig":
        """Copy of the rig with the payload mass set [kg] (the rig needs a ``[bodies.payload]``)."""
        if isinstance(mass, bool) or not isinstance(mass, (int, float)) or not math.isfinite(mass) or mass < 0:
            raise RigError(f"payload mass {_plain(mass)!r} kg: must be a finite number >= 0")
        return self.with_overrides({"payload.mass": float(mass)})

    def with_overrides(self, overrides: dict) -> "Rig":
        """Copy of the rig with ``{"dotted.key": value}`` changes, validated like the file.

        Keys are ``SECTION.KEY`` (``motor.resistance``), ``NAMED.NAME.KEY``
        (``joints.guide.coulomb``, ``bodies.crank.mass``), a point
        (``bodies.crank.points.pin``, or one coordinate ``...points.pin.y``),
        and ``payload.mass`` for ``bodies.payload.mass``. The changed file goes
        through exactly the validation, mass-property and assembly steps of
        :func:`load_rig`.
        """
        if not overrides:
            return self
        raw = copy.deepcopy(self.raw)
        for dotted, value in overrides.items():
            _apply_override(raw, str(dotted), value)
        return rig_from_dict(raw, self.path, source="override")

    def describe(self) -> str:
        return f"{self.name}: {self.description}" if self.description else self.name

    def to_flat_dict(self) -> dict:
        """All parameters as ``{"dotted.key": value}`` (for hashing and reports), with resolved mass properties."""
        out: dict[str, Any] = {"name": self.name, "payload.mass": self.payload_mass}
        for section in _SECTIONS:
            spec = getattr(self, section if section != "linkage" else "linkage_spec")
            if spec is None:
                continue
            for k, v in dataclasses.asdict(spec).items():
                out[f"{section}.{k}"] = list(v) if isinstance(v, tuple) else v
        for group in _NAMED:
            for name, spec in getattr(self, group).items():
                for k, v in dataclasses.asdict(spec).items():
                    if v is None:
                        continue
                    if isinstance(v, dict):
                        for pk, pv in v.items():
                            out[f"{group}.{name}.{k}.{pk}"] = list(pv)
                    else:
                        out[f"{group}.{name}.{k}"] = list(v) if isinstance(v, tuple) else v
        for bname, b in self.body_properties.items():
            out[f"properties.{bname}.mass"] = b.mass
            out[f"properties.{bname}.com"] = list(b.com)
            out[f"properties.{bname}.inertia_at_com"] = b.inertia_at_com
        return out


def _plain(v):
    """A number as a plain Python value (no ``np.float64(...)`` in messages)."""
    if isinstance(v, np.generic):
        return v.item()
    return v


# --------------------------------------------------------------------------- overrides


def _apply_override(raw: dict, dotted: str, value) -> None:
    if dotted == "payload.mass":
        dotted = "bodies.payload.mass"
        if "payload" not in (raw.get("bodies") or {}):
            raise RigError("override 'payload.mass': this rig has no [bodies.payload] (add one, attached_to the body "
                           "that carries it)")
    parts = dotted.split(".")
    top = parts[0]
    if top in _SECTIONS and len(parts) == 2:
        raw.setdefault(top, {}) if top in _OPTIONAL_SECTIONS else None
        if top not in raw:
            raise RigError(f"override {dotted!r}: the rig has no [{top}] section")
        if not isinstance(raw[top], dict):
            raise RigError(f"override {dotted!r}: [{top}] is not a table")
        raw[top][parts[1]] = value
        return
    if top in _NAMED and len(parts) >= 3:
        group = raw.get(top) or {}
        name = parts[1]
        if name not in group:
            known = ", ".join(sorted(group)) or "none"
            raise RigError(f"override {dotted!r}: no [{top}.{name}] in the rig; [{top}] has: {known}")
        table = group[name]
        if len(parts) == 3:
            table[parts[2]] = value
            return
        if top == "bodies" and parts[2] == "points" and len(parts) in (4, 5):
            pts = table.setdefault("points", {})
            pname = parts[3]
            if len(parts) == 4:
                pts[pname] = value
                return
            if pname not in pts:
                raise RigError(f"override {dotted!r}: body {name!r} has no point {pname!r}")
            axis = {"x": 0, "y": 1}.get(parts[4])
            if axis is None:
                raise RigError(f"override {dotted!r}: a point's coordinate is 'x' or 'y'")
            point = list(pts[pname])
            point[axis] = value
            pts[pname] = point
            return
    allowed = ", ".join(sorted(_SECTIONS)) + "; " + ", ".join(f"{g}.NAME.KEY" for g in _NAMED)
    raise RigError(f"override {dotted!r}: not a parameter; use SECTION.KEY ({allowed}, or payload.mass)")


def field_meta(dotted: str) -> dataclasses.Field | None:
    """The schema field (``.type``, ``.metadata``: doc, unit, min, max) of a rig key, or None if it is not one."""
    parts = dotted.split(".")
    if dotted == "payload.mass":
        parts = ["bodies", "payload", "mass"]
    if parts[0] in _SECTIONS and len(parts) == 2:
        cls = _SECTIONS[parts[0]]
        key = parts[1]
    elif parts[0] in _NAMED and len(parts) == 3:
        cls = _NAMED[parts[0]]
        key = parts[2]
    else:
        return None
    for f in fields(cls):
        if f.name == key:
            return f
    return None


# --------------------------------------------------------------------------- parsing


def _where(src, key):
    return f"{src}: key '{key}'"


def _check_number(value, key, src, meta, allow_none=False):
    if value is None and allow_none:
        return None
    unit = meta.get("unit") or ""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise RigError(f"{_where(src, key)} = {_plain(value)!r}: must be a number{' [' + unit + ']' if unit else ''}")
    value = float(value)
    if not math.isfinite(value):
        raise RigError(f"{_where(src, key)} = {value!r}: must be finite")
    lo = meta.get("min")
    if lo is not None:
        if meta.get("min_inclusive") and value < lo:
            raise RigError(f"{_where(src, key)} = {value!r}: must be >= {lo:g} {unit}".rstrip())
        if not meta.get("min_inclusive") and value <= lo:
            raise RigError(f"{_where(src, key)} = {value!r}: must be > {lo:g} {unit}".rstrip())
    hi = meta.get("max")
    if hi is not None and value > hi:
        raise RigError(f"{_where(src, key)} = {value!r}: must be <= {hi:g} {unit}".rstrip())
    return value


def _is_num(v):
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


def _check_vector(value, key, src, n_min=2, n_max=3, what="a point [x, y] of numbers [m]"):
    if (not isinstance(value, (list, tuple)) or not n_min <= len(value) <= n_max
            or not all(_is_num(v) for v in value)):
        raise RigError(f"{_where(src, key)} = {_plain(value)!r}: must be {what}")
    return tuple(float(v) for v in value)


def _check_table(value, key, src):
    if not isinstance(value, (list, tuple)) or len(value) < 2 or not all(_is_num(v) for v in value):
        raise RigError(f"{_where(src, key)} = {_plain(value)!r}: must be a list of at least 2 numbers")
    return tuple(float(v) for v in value)


def _parse_section(cls, table, src):
    """Validate one table against a spec class: unknown keys, required keys, types, ranges."""
    if not isinstance(table, dict):
        raise RigError(f"{src}: must be a table of keys, got {_plain(table)!r}")
    names = {f.name: f for f in fields(cls)}
    unknown = sorted(set(table) - set(names))
    if unknown:
        close = difflib.get_close_matches(unknown[0], list(names), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise RigError(f"{_where(src, unknown[0])}: unknown key{hint}; allowed keys: {', '.join(names)}")
    kwargs = {}
    for name, f in names.items():
        required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
        if name not in table:
            if required:
                unit = f.metadata.get("unit")
                raise RigError(f"{_where(src, name)}: missing required key ({f.metadata['doc']}"
                               f"{' [' + unit + ']' if unit else ''})")
            continue
        value = table[name]
        ftype = str(f.type)
        choices = f.metadata.get("choices")
        if name == "pole_pairs":
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 1000:
                raise RigError(f"{_where(src, name)} = {_plain(value)!r}: must be an integer from 1 to 1000")
            kwargs[name] = int(value)
        elif choices is not None:
            if value not in choices:
                raise RigError(f"{_where(src, name)} = {_plain(value)!r}: allowed: "
                               f"{', '.join(c for c in choices if c is not None)}")
            kwargs[name] = value
        elif "bool" in ftype:
            if not isinstance(value, bool):
                raise RigError(f"{_where(src, name)} = {_plain(value)!r}: must be true or false")
            kwargs[name] = value
        elif ftype.startswith("str"):
            if value is not None and not isinstance(value, str):
                raise RigError(f"{_where(src, name)} = {_plain(value)!r}: must be a string")
            kwargs[name] = value
        elif name in ("point_a", "point_b", "point"):
            kwargs[name] = value if isinstance(value, str) else _check_vector(value, name, src)
        elif name == "parts":
            if not isinstance(value, (list, tuple)) or not value or not all(isinstance(v, str) for v in value):
                raise RigError(f"{_where(src, name)} = {_plain(value)!r}: must be a non-empty list of part names")
            kwargs[name] = tuple(value)
        elif name == "points_assembly":
            if not isinstance(value, dict):
                raise RigError(f"{_where(src, name)} = {_plain(value)!r}: must be a table {{name = [x, y]}}")
            kwargs[name] = {str(k): _check_vector(v, f"points_assembly.{k}", src) for k, v in value.items()}
        elif name == "points":
            if not isinstance(value, dict):
                raise RigError(f"{_where(src, name)} = {_plain(value)!r}: must be a table {{name = [x, y]}}")
            kwargs[name] = {str(k): _check_vector(v, f"points.{k}", src) for k, v in value.items()}
        elif name == "pose":
            kwargs[name] = _check_vector(value, name, src, 3, 3, "[x (m), y (m), phi (deg)] of numbers")
        elif name in ("axis", "direction"):
            v = _check_vector(value, name, src, 2, 2, "a direction [x, y] of numbers")
            if math.hypot(*v) == 0.0:
                raise RigError(f"{_where(src, name)} = {list(v)}: must not be zero")
            kwargs[name] = v
        elif name in ("force", "position", "master_deg"):
            kwargs[name] = _check_table(value, name, src)
        elif name == "center_of_mass":
            kwargs[name] = _check_vector(value, name, src)
        else:
            kwargs[name] = _check_number(value, name, src, f.metadata, allow_none="None" in ftype)
    return cls(**kwargs)


def _resolve_path(name_or_path) -> Path:
    p = Path(name_or_path)
    if p.suffix.lower() == ".toml" or p.exists() or "/" in str(name_or_path):
        if not p.exists():
            raise RigError(f"rig file {str(p)!r} does not exist")
        return p
    candidate = RIGS_DIR / f"{name_or_path}.toml"
    if not candidate.exists():
        raise RigError(
            f"rig {str(name_or_path)!r}: not a bundled rig and not a file; bundled rigs: {', '.join(bundled_rigs())}"
        )
    return candidate


def load_rig(name_or_path="paper") -> Rig:
    """Load and validate a rig by bundled name or path.

    Parameters
    ----------
    name_or_path : str, Path or Rig
        A bundled rig name (``prototype rig`` lists them) or a path to a TOML file.

    Raises
    ------
    RigError
        With the file, key, value and what is allowed.
    """
    if isinstance(name_or_path, Rig):
        return name_or_path
    path = _resolve_path(name_or_path)
    data = load_toml(path, RigError, "rig file")
    return rig_from_dict(data, path)


def _old_format_hint(data, src):
    if "friction" in data or (isinstance(data.get("linkage"), dict) and "crank_length" in data["linkage"]):
        raise RigError(
            f"{src}: this is the old slider-crank rig format ([friction], [linkage] crank_length/rod_length); rigs are "
            "now generic linkages: bodies with poses and points, [joints.NAME] with their friction (see docs/rigs.md "
            "and the bundled rig 'paper')"
        )


def rig_from_dict(data: dict, path: Path | None = None, source: str | None = None) -> Rig:
    """Build a :class:`Rig` from a parsed TOML document (see :func:`load_rig`)."""
    src = source or (str(path) if path else "<rig>")
    if not isinstance(data, dict):
        raise RigError(f"{src}: a rig must be a table of sections")
    _old_format_hint(data, src)
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        close = difflib.get_close_matches(unknown[0], sorted(_TOP_KEYS), n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise RigError(f"{_where(src, unknown[0])}: unknown section or key{hint}; allowed: {', '.join(sorted(_TOP_KEYS))}")
    sections = {}
    for name, cls in _SECTIONS.items():
        if name not in data:
            if name in _OPTIONAL_SECTIONS:
                sections[name] = None if name in ("output", "cad") else cls()
                continue
            raise RigError(f"{src}: missing required section [{name}]")
        sections[name] = _parse_section(cls, data[name], f"{src} [{name}]")
    named = {}
    for group, cls in _NAMED.items():
        table = data.get(group, {})
        if not isinstance(table, dict):
            raise RigError(f"{src}: [{group}] must be a table of named tables ([{group}.NAME])")
        parsed = {}
        for name, sub in table.items():
            if name == lkmod.GROUND:
                raise RigError(f"{src} [{group}.{name}]: 'ground' is reserved for the fixed frame")
            parsed[name] = _parse_section(cls, sub, f"{src} [{group}.{name}]")
        named[group] = parsed
    if not named["bodies"]:
        raise RigError(f"{src}: no [bodies.NAME] section: a rig needs at least one moving body")
    if not named["joints"]:
        raise RigError(f"{src}: no [joints.NAME] section: a rig needs joints")
    notes = data.get("notes", [])
    if not isinstance(notes, list) or not all(isinstance(n, str) for n in notes):
        raise RigError(f"{_where(src, 'notes')}: must be a list of strings")
    for key in ("name", "description"):
        if key in data and not isinstance(data[key], str):
            raise RigError(f"{_where(src, key)} = {_plain(data[key])!r}: must be a string")
    rig = Rig(
        name=str(data.get("name", path.stem if path else "rig")),
        description=str(data.get("description", "")),
        path=path,
        linkage_spec=sections.pop("linkage"),
        notes=tuple(notes),
        raw=copy.deepcopy(data),
        **named,
        **sections,
    )
    _check_cross(rig, src)
    base_dir = path.parent if path else Path.cwd()
    cad_bodies = _cad_bodies(rig, base_dir, src) if rig.cad is not None else {}
    for b, spec in named["bodies"].items():
        if (spec.part is not None or spec.parts is not None) and rig.cad is None:
            raise RigError(f"{src} [bodies.{b}]: key '{'part' if spec.part is not None else 'parts'}' needs a "
                           "[cad] section with the assembly")
    if cad_bodies:
        named["bodies"] = {b: _with_cad(spec, cad_bodies.get(b), f"{src} [bodies.{b}]")
                           for b, spec in named["bodies"].items()}
        rig = dataclasses.replace(rig, bodies=named["bodies"])
    props = {b: _resolve_body(b, spec, named, base_dir, src, cad_bodies.get(b))
             for b, spec in named["bodies"].items()}
    linkage = _build_linkage(rig, props, src)
    rig = dataclasses.replace(rig, body_properties=props, linkage=linkage)
    rig = _resolve_output_cycle(rig, src)
    _check_reference_cycle(rig)
    return rig


def _resolve_output_cycle(rig: Rig, src: str) -> Rig:
    """Check the [cycle] output keys; with ``coordinates = "output"`` derive the input angles of the rise."""
    from .motion.outputcam import resolve_cycle

    return resolve_cycle(rig, src)


def _check_reference_cycle(rig: Rig) -> None:
    """The rig's own cycle must not pass a dead point (found now, before anything runs)."""
    from .kernel import check_cam
    from .simulation import cam_from_rig

    check_cam(rig, cam_from_rig(rig))


def _check_cross(rig: Rig, src: str) -> None:
    ct = rig.controller
    if not (ct.current_period <= ct.velocity_period <= ct.position_period):
        raise RigError(
            f"{src} [controller]: periods current {ct.current_period:g} s <= velocity {ct.velocity_period:g} s "
            f"<= position {ct.position_period:g} s required"
        )
    for key in ("velocity_period", "position_period"):
        ratio = getattr(ct, key) / ct.current_period
        if abs(ratio - round(ratio)) > 1e-9:
            raise RigError(
                f"{src} [controller]: key '{key}' = {getattr(ct, key)!r}: must be a whole multiple of "
                f"current_period = {ct.current_period!r} s"
            )
    dr = rig.drive
    if dr.chopper_on_voltage <= dr.dc_bus_peak_voltage:
        raise RigError(
            f"{src} [drive]: key 'chopper_on_voltage' = {dr.chopper_on_voltage!r}: must be > dc_bus_peak_voltage = "
            f"{dr.dc_bus_peak_voltage!r} V"
        )


# --------------------------------------------------------------------------- mass properties


@functools.lru_cache(maxsize=256)
def _mesh_unit_properties(path: str, units: str, mtime_ns: int):
    """Mass properties of a mesh at unit density (cached per file version)."""
    from . import cad

    return cad.mass_properties(path, units=units, density=1.0)


def _mesh_properties(path: Path, units: str):
    try:
        mtime = path.stat().st_mtime_ns
    except OSError:
        mtime = -1
    return _mesh_unit_properties(str(path), units, mtime)


def _own_properties(bname, spec: BodySpec, base_dir: Path, src: str):
    """Mass, CoG (body frame) and J_G of one body on its own, with sources."""
    bsrc = f"{src} [bodies.{bname}]"
    if spec.mass is not None and spec.density is not None:
        raise RigError(f"{bsrc}: keys 'mass' and 'density' both given; give one")
    mesh_values: dict = {}
    sources: dict = {}
    maxdist = None
    mesh_path = None
    if spec.mesh is not None:
        mesh_path = Path(spec.mesh)
        if not mesh_path.is_absolute():
            mesh_path = (base_dir / mesh_path).resolve()
        if spec.mass is None and spec.density is None:
            raise RigError(f"{bsrc}: key 'mass' or 'density' required with a mesh")
        try:
            unit = _mesh_properties(mesh_path, spec.units)
        except MeshError as exc:
            raise RigError(f"{bsrc}: key 'mesh': {exc}") from None
        density = spec.density if spec.density is not None else (spec.mass / unit.volume_m3)
        mass = spec.mass if spec.mass is not None else density * unit.volume_m3
        com3 = np.asarray(unit.center_of_mass_m, dtype=float)
        jz = float(unit.inertia_at_com_kg_m2[2, 2]) * density
        maxdist = float(unit.max_distance_from_com_m)
        sources.update(mass="rig file" if spec.mass is not None else "mesh (density)", com="mesh", inertia="mesh")
        mesh_values = {"mass": mass, "com_mesh_frame": tuple(com3[:2]), "inertia_at_com": jz}
    else:
        if spec.mass is None:
            raise RigError(f"{_where(bsrc, 'mass')}: missing required key (no mesh given)")
        if spec.density is not None:
            raise RigError(f"{_where(bsrc, 'density')}: a density needs a mesh (its volume); give 'mass' instead")
        mass = spec.mass
        pts = list((spec.points or {}).values())
        com3 = np.mean(np.array([p[:2] for p in pts]), axis=0) if pts else np.zeros(2)
        jz = None
        sources.update(mass="rig file", com="default: mean of the body's points" if pts else "default: frame origin")
    com = (float(com3[0]), float(com3[1]))
    if spec.center_of_mass is not None:
        com = (spec.center_of_mass[0], spec.center_of_mass[1])
        sources["com"] = "rig file"
    if spec.inertia_at_com is not None and spec.inertia_about_origin is not None:
        raise RigError(f"{bsrc}: keys 'inertia_at_com' and 'inertia_about_origin' both given; give one")
    if spec.inertia_at_com is not None:
        jz = spec.inertia_at_com
        sources["inertia"] = "rig file (about CoG)"
    elif spec.inertia_about_origin is not None:
        jz = spec.inertia_about_origin - mass * (com[0] ** 2 + com[1] ** 2)
        sources["inertia"] = "rig file (about origin)"
        if jz < -1e-15:
            raise RigError(
                f"{_where(bsrc, 'inertia_about_origin')} = {spec.inertia_about_origin!r}: smaller than m d^2 = "
                f"{mass * (com[0] ** 2 + com[1] ** 2):.4g} kg m^2 for the CoG offset; impossible"
            )
        jz = max(jz, 0.0)
    return mass, com, jz, sources, mesh_values, maxdist, mesh_path


def _pose(spec: BodySpec):
    if spec.pose is None:
        return (0.0, 0.0, 0.0)
    return (spec.pose[0], spec.pose[1], math.radians(spec.pose[2]))


def _to_frame(pose_from, pose_to, point):
    """Coordinates in ``pose_to``'s frame of a point given in ``pose_from``'s frame."""
    g = np.array(pose_from[:2]) + lkmod.rot(pose_from[2]) @ np.asarray(point[:2], dtype=float)
    return lkmod.rot(pose_to[2]).T @ (g - np.array(pose_to[:2]))


def _resolve_point(value, body, named, src, key):
    """A point name or coordinates -> coordinates in the body's frame (ground: assembly)."""
    if isinstance(value, str):
        if body == lkmod.GROUND:
            raise RigError(f"{_where(src, key)} = {value!r}: a ground point is given by coordinates [x, y]")
        pts = named["bodies"][body].points or {}
        if value not in pts:
            known = ", ".join(sorted(pts)) or "none"
            raise RigError(f"{_where(src, key)} = {value!r}: body '{body}' has no such point; its points: {known}")
        return tuple(pts[value][:2])
    return tuple(value[:2])


def _resolve_body(bname, spec, named, base_dir, src, cad_body=None) -> BodyProperties:
    if cad_body is not None:
        return _cad_properties(bname, spec, cad_body, src)
    mass, com, jz, sources, mesh_values, maxdist, mesh_path = _own_properties(bname, spec, base_dir, src)
    if jz is None:
        jz = 0.0
        sources["inertia"] = "none given (no mesh): point mass"
    return BodyProperties(name=bname, mass=float(mass), com=(float(com[0]), float(com[1])), inertia_at_com=float(jz),
                          sources=sources, mesh_values=mesh_values, max_distance_from_com=maxdist,
                          mesh_path=str(mesh_path) if mesh_path else None)


# --------------------------------------------------------------------------- CAD assemblies


@functools.lru_cache(maxsize=16)
def _assembly(path: str, mtime_ns: int, units, tolerance_m: float):
    from . import cadasm

    return cadasm.load_assembly(path, units=units, tol_linear_m=tolerance_m)


def _cad_bodies(rig: Rig, base_dir: Path, src: str) -> dict:
    """Mass properties and poses of the bodies that name parts of the rig's assembly (cadasm.BodyProperties)."""
    from . import cadasm

    spec = rig.cad
    path = Path(spec.assembly)
    if not path.is_absolute():
        path = (base_dir / path).resolve()
    try:
        mtime = path.stat().st_mtime_ns
    except OSError:
        raise RigError(f"{src} [cad]: key 'assembly' = {spec.assembly!r}: file {str(path)!r} does not exist") from None
    try:
        asm = _assembly(str(path), mtime, spec.units, spec.tolerance_mm * 1e-3)
    except MeshError as exc:
        raise RigError(f"{src} [cad]: key 'assembly': {exc}") from None
    wanted = {}
    for b, bs in rig.bodies.items():
        if bs.part is not None and bs.parts is not None:
            raise RigError(f"{src} [bodies.{b}]: keys 'part' and 'parts' both given; give one")
        if bs.part is not None or bs.parts is not None:
            if bs.mesh is not None:
                raise RigError(f"{src} [bodies.{b}]: keys 'mesh' and 'part' both given: a body is a mesh or a part "
                               "of the [cad] assembly")
            wanted[b] = (bs.part,) if bs.part is not None else bs.parts
    if not wanted:
        raise RigError(f"{src} [cad]: no body names a part of the assembly (key 'part' in [bodies.NAME]); parts: "
                       f"{', '.join(asm.names)}")
    try:
        cadasm.assign_parts(asm, wanted)
        out = {}
        for b, parts in wanted.items():
            bs = rig.bodies[b]
            if bs.mass is None and bs.density is None:
                raise RigError(f"{src} [bodies.{b}]: key 'mass' or 'density' required with a part")
            if bs.mass is not None and bs.density is not None:
                raise RigError(f"{src} [bodies.{b}]: keys 'mass' and 'density' both given; give one")
            if bs.mass == 0.0:
                out[b] = (asm, None)  # an empty attachment: no mass (as a zero-mass mesh body)
                continue
            out[b] = (asm, asm.body(list(parts), mass=bs.mass, density=bs.density, plane=spec.plane,
                                    accept_open=spec.accept_open))
    except MeshError as exc:
        raise RigError(f"{src}: {exc}") from None
    return out


def _with_cad(spec: BodySpec, cad_body, bsrc: str) -> BodySpec:
    """The body spec with its pose from the assembly and its assembly points turned into body-frame points."""
    if cad_body is None:
        if spec.points_assembly:
            raise RigError(f"{_where(bsrc, 'points_assembly')}: points in assembly coordinates need the body to be "
                           "a part of the [cad] assembly (key 'part')")
        return spec
    asm, body = cad_body
    changes = {}
    if body is not None and spec.pose is None:
        changes["pose"] = (body.pose.x_m, body.pose.y_m, math.degrees(body.pose.phi_rad))
    if spec.points_assembly:
        if body is None:
            raise RigError(f"{_where(bsrc, 'points_assembly')}: a body of zero mass has no frame of its own")
        points = dict(spec.points or {})
        for name, p in spec.points_assembly.items():
            if name in points:
                raise RigError(f"{_where(bsrc, 'points_assembly')}: point {name!r} also in 'points'; give it once")
            p3 = list(p) + [0.0] * (3 - len(p)) if len(p) == 3 else _plane_point(body.plane, p)
            points[name] = tuple(float(v) for v in body.planar_point_m(p3))
        changes["points"] = points
    return dataclasses.replace(spec, **changes) if changes else spec


def _plane_point(plane, p2):
    """Assembly coordinates of a point given in the motion plane's own coordinates (u, v)."""
    return (np.asarray(plane.origin_m) + np.asarray(plane.u) * p2[0] + np.asarray(plane.v) * p2[1]).tolist()


def _cad_properties(bname, spec: BodySpec, cad_body, src) -> BodyProperties:
    asm, body = cad_body
    bsrc = f"{src} [bodies.{bname}]"
    if body is None:
        return BodyProperties(name=bname, mass=0.0, com=(0.0, 0.0), inertia_at_com=0.0,
                              sources={"mass": "rig file", "com": "-", "inertia": "-"}, mesh_values={},
                              max_distance_from_com=None, mesh_path=asm.path)
    com = (float(body.center_of_mass_body_m[0]), float(body.center_of_mass_body_m[1]))
    jz = float(body.inertia_normal_kg_m2)
    mass = float(body.mass_kg) if spec.mass is None else float(spec.mass)
    sources = {"mass": "rig file" if spec.mass is not None else "cad assembly (density)", "com": "cad assembly",
               "inertia": "cad assembly", "parts": list(body.parts),
               "out_of_plane_offset_m": float(body.center_of_mass_offset_m),
               "tilt_deg": float(body.pose.tilt_deg)}
    mesh_values = {"mass": float(body.mass_kg), "com_mesh_frame": com, "inertia_at_com": jz}
    if spec.center_of_mass is not None:
        com = (spec.center_of_mass[0], spec.center_of_mass[1])
        sources["com"] = "rig file"
    if spec.inertia_at_com is not None:
        jz = spec.inertia_at_com
        sources["inertia"] = "rig file (about CoG)"
    elif spec.inertia_about_origin is not None:
        jz = spec.inertia_about_origin - mass * (com[0] ** 2 + com[1] ** 2)
        sources["inertia"] = "rig file (about origin)"
        if jz < -1e-15:
            raise RigError(f"{_where(bsrc, 'inertia_about_origin')} = {spec.inertia_about_origin!r}: smaller than "
                           f"m d^2 = {mass * (com[0] ** 2 + com[1] ** 2):.4g} kg m^2 for the CoG offset; impossible")
        jz = max(jz, 0.0)
    return BodyProperties(name=bname, mass=mass, com=com, inertia_at_com=jz, sources=sources,
                          mesh_values=mesh_values, max_distance_from_com=float(body.body.max_distance_from_com_m),
                          mesh_path=asm.path)


def _combine(parts):
    """Combined (mass, com, J_G) of point/rigid parts given as (m, com, J_G) in one frame."""
    m = sum(p[0] for p in parts)
    if m <= 0:
        return 0.0, (0.0, 0.0), 0.0
    c = sum(p[0] * np.asarray(p[1]) for p in parts) / m
    j = sum(p[2] + p[0] * float(np.sum((np.asarray(p[1]) - c) ** 2)) for p in parts)
    return float(m), (float(c[0]), float(c[1])), float(j)


def _build_linkage(rig: Rig, props: dict, src: str):
    """The mechanism graph: moving bodies (with attached bodies and counterweights merged), joints, ..."""
    named = {"bodies": rig.bodies}
    # rigid attachments: resolve chains to their carrying (moving) body
    carrier = {}
    for b, spec in rig.bodies.items():
        seen = [b]
        cur = spec.attached_to
        while cur is not None:
            if cur == lkmod.GROUND:
                raise RigError(f"{src} [bodies.{seen[-1]}]: attached_to 'ground' is not a moving body: leave the "
                               "part out of the rig (fixed parts do not move)")
            if cur not in rig.bodies:
                raise RigError(f"{src} [bodies.{seen[-1]}]: key 'attached_to' = {cur!r}: no such body; bodies: "
                               f"{', '.join(sorted(rig.bodies))}")
            if cur in seen:
                raise RigError(f"{src} [bodies.{b}]: attached_to forms a loop ({' -> '.join(seen + [cur])})")
            seen.append(cur)
            cur = rig.bodies[cur].attached_to
        carrier[b] = seen[-1]
    moving = [b for b in rig.bodies if carrier[b] == b]
    parts = {b: [] for b in moving}
    for b, spec in rig.bodies.items():
        bp = props[b]
        c = carrier[b]
        if b == c:
            parts[c].append((bp.mass, bp.com, bp.inertia_at_com))
        else:
            com_c = _to_frame(_pose(spec), _pose(rig.bodies[c]), bp.com)
            parts[c].append((bp.mass, tuple(com_c), bp.inertia_at_com))
    for name, cw in rig.counterweights.items():
        csrc = f"{src} [counterweights.{name}]"
        if cw.body not in rig.bodies:
            raise RigError(f"{_where(csrc, 'body')} = {cw.body!r}: no such body; bodies: {', '.join(sorted(rig.bodies))}")
        pt = _resolve_point(cw.point, cw.body, named, csrc, "point")
        c = carrier[cw.body]
        pt_c = _to_frame(_pose(rig.bodies[cw.body]), _pose(rig.bodies[c]), pt)
        parts[c].append((cw.mass, tuple(pt_c), 0.0))
    bodies = []
    for b in moving:
        m, com, j = _combine(parts[b])
        if m <= 0.0:
            raise RigError(f"{src} [bodies.{b}]: a moving body of zero mass (give it a mass, or attach it to another body)")
        bodies.append(lkmod.Body(name=b, mass=m, com=com, inertia_com=j, pose=_pose(rig.bodies[b])))

    def body_point(body, value, jsrc, key):
        if body != lkmod.GROUND and body not in rig.bodies:
            raise RigError(f"{_where(jsrc, key.replace('point', 'body'))} = {body!r}: no such body; bodies: "
                           f"{', '.join(sorted(rig.bodies))}, ground")
        pt = _resolve_point(value, body, named, jsrc, key)
        if body == lkmod.GROUND:
            return body, pt
        c = carrier[body]
        return c, tuple(_to_frame(_pose(rig.bodies[body]), _pose(rig.bodies[c]), pt))

    def pose_of(body):
        return (0.0, 0.0, 0.0) if body == lkmod.GROUND else _pose(rig.bodies[body])

    joints = []
    for name, js in rig.joints.items():
        jsrc = f"{src} [joints.{name}]"
        ba, pa = body_point(js.body_a, js.point_a, jsrc, "point_a")
        bb, pb = body_point(js.body_b, js.point_b, jsrc, "point_b")
        if ba == bb:
            raise RigError(f"{jsrc}: joins '{js.body_a}' to '{js.body_b}', which move together (the same body)")
        if js.type == "prismatic":
            if js.axis is None:
                raise RigError(f"{_where(jsrc, 'axis')}: missing required key for a prismatic joint (direction of "
                               "the guide line in body_a's frame)")
            ax = np.asarray(js.axis, dtype=float)
            if ba != js.body_a:  # attached body: turn the axis into the carrier's frame
                ax = lkmod.rot(_pose(rig.bodies[ba])[2]).T @ lkmod.rot(_pose(rig.bodies[js.body_a])[2]) @ ax
            ax = ax / np.hypot(*ax)
            rel = pose_of(bb)[2] - pose_of(ba)[2]
        else:
            if js.axis is not None:
                raise RigError(f"{_where(jsrc, 'axis')}: only a prismatic joint has an axis")
            ax = np.array([1.0, 0.0])
            rel = 0.0
        zone = js.speed_zone if js.speed_zone is not None else _DEFAULT_ZONE[js.type]
        joints.append(lkmod.Joint(name=name, kind=js.type, body_a=ba, point_a=pa, body_b=bb, point_b=pb,
                                  axis=(float(ax[0]), float(ax[1])), coulomb=js.coulomb, viscous=js.viscous,
                                  speed_zone=zone, relative_angle=rel))
    springs = []
    for name, sp in rig.springs.items():
        ssrc = f"{src} [springs.{name}]"
        ba, pa = body_point(sp.body_a, sp.point_a, ssrc, "point_a")
        bb, pb = body_point(sp.body_b, sp.point_b, ssrc, "point_b")
        springs.append(lkmod.Spring(name, ba, pa, bb, pb, sp.stiffness, sp.free_length))
    forces = []
    for name, fs in rig.forces.items():
        fsrc = f"{src} [forces.{name}]"
        if fs.body == lkmod.GROUND or fs.body not in rig.bodies:
            raise RigError(f"{_where(fsrc, 'body')} = {fs.body!r}: no such moving body; bodies: "
                           f"{', '.join(sorted(rig.bodies))}")
        b, pt = body_point(fs.body, fs.point, fsrc, "point")
        if (fs.position is None) == (fs.master_deg is None):
            raise RigError(f"{fsrc}: give exactly one abscissa of the force table: 'position' [m] or 'master_deg'")
        x = fs.position if fs.position is not None else fs.master_deg
        key = "position" if fs.position is not None else "master_deg"
        if len(x) != len(fs.force):
            raise RigError(f"{fsrc}: keys '{key}' ({len(x)} values) and 'force' ({len(fs.force)} values) must have "
                           "the same length")
        if np.any(np.diff(x) <= 0):
            raise RigError(f"{_where(fsrc, key)} = {list(x)}: must be strictly increasing")
        d = np.asarray(fs.direction, dtype=float)
        d = d / np.hypot(*d)
        forces.append(lkmod.ProcessForce(name=name, body=b, point=pt, direction=(float(d[0]), float(d[1])),
                                         against="position" if fs.position is not None else "master",
                                         abscissa=tuple(x), force=fs.force, acts=fs.acts, speed_zone=fs.speed_zone))
    output = None
    if rig.output is not None:
        osrc = f"{src} [output]"
        os_ = rig.output
        if os_.body == lkmod.GROUND or os_.body not in rig.bodies:
            raise RigError(f"{_where(osrc, 'body')} = {os_.body!r}: no such moving body; bodies: "
                           f"{', '.join(sorted(rig.bodies))}")
        b, pt = body_point(os_.body, os_.point if os_.point is not None else [0.0, 0.0], osrc, "point")
        d = None
        if os_.direction is not None:
            d = np.asarray(os_.direction, dtype=float)
            d = (float(d[0] / np.hypot(*d)), float(d[1] / np.hypot(*d)))
        label = os_.label or (f"travel of {os_.body} along ({d[0]:g}, {d[1]:g})" if d else f"rotation of {os_.body}")
        output = lkmod.Output(body=b, point=pt, direction=d, theta_ref=math.radians(rig.cycle.start_deg), label=label)
    ls = rig.linkage_spec
    lk = lkmod.Linkage(bodies=tuple(bodies), joints=tuple(joints), input_joint=ls.input_joint,
                       input_angle_at_pose=math.radians(ls.input_angle_at_pose_deg), gravity=ls.gravity,
                       springs=tuple(springs), forces=tuple(forces), source=src, output=output)
    lkmod.check_structure(lk)
    # a body whose rotation is not fixed by a guide must have an inertia (a point mass only translates)
    locked = {j.body_b for j in lk.joints if j.kind == "prismatic" and j.body_a == lkmod.GROUND}
    locked |= {j.body_a for j in lk.joints if j.kind == "prismatic" and j.body_b == lkmod.GROUND}
    for b in lk.bodies:
        spec = rig.bodies[b.name]
        if spec.mesh is None and spec.part is None and spec.parts is None and spec.inertia_at_com is None \
                and spec.inertia_about_origin is None and b.name not in locked:
            raise RigError(f"{src} [bodies.{b.name}]: without a mesh, key 'inertia_at_com' or 'inertia_about_origin' "
                           "is required (the body rotates)")
    return lk


# --------------------------------------------------------------------------- report


def consistency_report(rig: Rig) -> list[dict]:
    """Per body: what the model uses against what the mesh gives, with flags.

    Returns a list of dicts with keys ``body``, ``mass_kg``, ``inertia_at_com_kg_m2``
    (used), ``mesh_inertia_at_com_kg_m2``, ``inertia_about_origin_kg_m2``,
    ``sources`` and ``flags`` (list of text). A flag "physically impossible"
    is raised when an inertia exceeds ``mass * max_distance^2`` (the largest
    value any body of that mass and extent can have).
    """
    from . import cad

    rows = []
    for bname, bp in rig.body_properties.items():
        row = {
            "body": bname,
            "mass_kg": bp.mass,
            "com_m": list(bp.com),
            "inertia_at_com_kg_m2": bp.inertia_at_com,
            "inertia_about_origin_kg_m2": bp.inertia_about_origin(),
            "sources": dict(bp.sources),
            "mesh_inertia_at_com_kg_m2": bp.mesh_values.get("inertia_at_com"),
            "flags": [],
        }
        if bp.max_distance_from_com is not None and bp.mass > 0:
            row["flags"] = cad.check_inertia(
                bname, bp.mass, bp.inertia_at_com, bp.max_distance_from_com, bp.mesh_values.get("inertia_at_com")
            )
        off = bp.sources.get("out_of_plane_offset_m")
        if off is not None and abs(off) > 1e-3:
            row["flags"] = row["flags"] + [f"centre of gravity {off * 1e3:.3g} mm out of the motion plane (ignored by "
                                           "the planar model)"]
        tilt = bp.sources.get("tilt_deg")
        if tilt is not None and abs(tilt) > 0.5:
            row["flags"] = row["flags"] + [f"part turned {tilt:.3g} deg out of the motion plane"]
        attached = rig.bodies[bname].attached_to
        if attached:
            row["flags"] = row["flags"] + [f"rigidly attached to '{attached}' (its mass properties join that body's)"]
        rows.append(row)
    return rows


def format_consistency_report(rig: Rig, rows: list[dict] | None = None) -> str:
    rows = consistency_report(rig) if rows is None else rows
    lines = [f"Consistency report for rig '{rig.name}'", ""]
    lines.append(f"{'body':10s} {'mass [kg]':>10s} {'J_G used':>11s} {'J_G mesh':>11s} {'J_O used':>11s}  source of J")
    for r in rows:
        mesh = r["mesh_inertia_at_com_kg_m2"]
        lines.append(
            f"{r['body']:10s} {r['mass_kg']:10.4g} {r['inertia_at_com_kg_m2']:11.4e} "
            f"{(f'{mesh:11.4e}' if mesh is not None else '          -')} {r['inertia_about_origin_kg_m2']:11.4e}  "
            f"{r['sources'].get('inertia', '')}"
        )
    lines.append("(J_G: about the plane normal through the CoG [kg m^2]; J_O: through the body frame's origin)")
    flags = [(r["body"], f) for r in rows for f in r["flags"]]
    lines.append("")
    if flags:
        lines.append("Flags:")
        lines += [f"  {b}: {f}" for b, f in flags]
    else:
        lines.append("No flags.")
    return "\n".join(lines)


# --------------------------------------------------------------------------- a starting rig from a CAD assembly


def template_from_assembly(assembly, out_path, density=7850.0, units=None, plane="x-y") -> str:
    """Text of a starting rig file for a CAD assembly: one body per part, joints and drive to fill in.

    Every part becomes ``[bodies.NAME]`` with ``part = "NAME"`` and the
    default ``density`` [kg/m^3] (to be edited: a mass or the right
    material); its pose comes from the assembly when the rig is loaded.
    The joints, the driven joint and the output are left as commented
    templates; the motor, controller and drive are the reference rig's, as a
    starting point. The file is written by the caller.
    """
    import os

    from . import cadasm

    asm = cadasm.load_assembly(assembly, units=units)
    out = Path(out_path)
    rel = os.path.relpath(Path(assembly).resolve(), out.resolve().parent)
    lines = [
        f"# A starting rig for the CAD assembly {Path(assembly).name} (written by `prototype rig --from-cad`).",
        "# Edit: the bodies' materials or masses, which parts move together (parts = [...] or attached_to),",
        "# the joints and their points, the driven joint, the output, the motor, controller and drive.",
        "# Then check it: prototype rig THIS_FILE, prototype check THIS_FILE.",
        f'name = "{out.stem}"',
        f'description = "from the CAD assembly {Path(assembly).name}"',
        "",
        "[cad]",
        f'assembly = "{Path(rel).as_posix()}"',
        f'plane = "{plane}"',
    ]
    if units is not None:
        lines.append(f'units = "{units}"')
    lines += ["", "[linkage]", 'input_joint = "TODO"            # the driven revolute joint (ground - input body)',
              "input_angle_at_pose_deg = 0.0    # the input angle of the assembly's pose", "gravity = 9.81", ""]
    for part in asm.parts:
        name = "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in part.name) or "part"
        b = asm.body([part.name], density=density, plane=plane)
        lines += [f"[bodies.{name}]", f'part = "{part.name}"',
                  f"density = {density!r}               # [kg/m^3] gives {b.mass_kg:.4g} kg: edit (or give mass)",
                  f"# pose from the assembly: x = {b.pose.x_m:.6g} m, y = {b.pose.y_m:.6g} m, "
                  f"phi = {math.degrees(b.pose.phi_rad):.6g} deg",
                  "# points = { a = [0.0, 0.0] }          # joint points in the part's frame [m], or",
                  "# points_assembly = { a = [0.0, 0.0] } # where the pin axis pierces the motion plane [m]", ""]
    lines += ["# [joints.NAME]                 # one per joint: revolute or prismatic",
              '# type = "revolute"', '# body_a = "ground"', "# point_a = [0.0, 0.0]", '# body_b = "BODY"',
              '# point_b = "a"', "# coulomb = 0.0                 # [N m] friction on the joint's relative coordinate",
              "# viscous = 0.0", "", "# [output]", '# body = "BODY"', '# point = "a"', "# direction = [0.0, -1.0]",
              "", "[transmission]", "ratio = 1.0", ""]
    paper = (RIGS_DIR / "paper.toml").read_text(encoding="utf-8")
    lines.append("# The reference rig's motor, controller, drive, limits and cycle: replace with your machine's.")
    lines.append(paper[paper.index("[motor]"):].rstrip())
    return "\n".join(lines) + "\n"
