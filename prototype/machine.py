"""A machine: several axes on one master and (by default) one DC bus.

Every axis is a rig (linkage, transmission, motor, controller, inverter) with
its cam and a phase offset ``phi`` [master deg]: the axis's cam runs at master
angle ``master - phi``, i.e. its reference is ``theta*(t - phi / master_rate)``.
On a shared bus the axes' inverter powers add, their DC-link capacitances add
(plus an optional capacitor module) and one rectifier and one brake chopper
serve the bus (docs/physics.md section 12): a braking axis feeds the motoring
ones before anything reaches the chopper. Each axis keeps its own sampled
cascade. The comparison case puts every axis on its own drive's bus.

``load_machine(NAME|FILE)`` reads and checks a machine file (format:
docs/machines.md); ``MachineSimulation(machine, fidelity=...).run(cycles)``
simulates it and returns a :class:`MachineResult`. Both fidelities advance all
axes in lock-step, step by step: ``reduced`` in one compiled loop, ``multibody``
with every linkage in one Exudyn system (:class:`prototype.mechanism.multibody_machine.MachineModel`).
"""
from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numba import njit

from . import guards
from .defaults import FIDELITIES, FIDELITY, STEP_S, SUBSTEPS
from .drivetrain import train as tr
from .drivetrain import transmission as trans
from .errors import PrototypeError, RigError, SimulationError
from .mechanism import tables as tb
from .motion.cam import Cam
from .result import Result, _trailing_mean
from .rig import Rig, load_rig
from .schema import _f, check_keys, parse_section
from .simulation import (DIVERGENCE_TRACKING_ERROR, M_P_F, M_P_PROC, N_MECH, Simulation, _coupling_step,
                         cam_from_rig)
from .tomlfile import load_toml

MACHINES_DIR = Path(__file__).parent / "machines"


class MachineError(PrototypeError):
    """A machine file or a request on a machine is invalid."""


def bundled_machines() -> list[str]:
    """Names of the machines shipped with the package."""
    return sorted(p.stem for p in MACHINES_DIR.glob("*.toml"))


# --------------------------------------------------------------------------- the file


@dataclass(frozen=True)
class MachineSpec:
    """``[machine]``: the master axis."""

    master_speed_rpm: float = _f("master axis speed (every axis's cam runs at it)", "rpm", min=0.0)


@dataclass(frozen=True)
class BusSpec:
    """``[bus]``: the DC bus of the machine (one rectifier, one brake chopper)."""

    shared: bool = _f("all axes on one DC bus (false: every axis on its own drive's bus)", default=True)
    extra_capacitance: float = _f("capacitor module added to the shared bus", "F", min=0.0, min_inclusive=True,
                                  default=0.0)
    dc_bus_peak_voltage: float | None = _f("rectified peak DC voltage v_dc_up (unset: the axes' common value)", "V",
                                           min=0.0, default=None)
    chopper_on_voltage: float | None = _f("brake chopper switch-on voltage v_on_R (unset: the axes' common value)",
                                          "V", min=0.0, default=None)
    grid_frequency: float | None = _f("grid frequency f (unset: the axes' common value)", "Hz", min=0.0,
                                      default=None)
    active_front_end: bool | None = _f("regenerative rectifier (unset: the axes' common value)", default=None)


@dataclass(frozen=True)
class AxisSpec:
    """``[axes.NAME]``: one axis."""

    rig: str = _f("bundled rig name or rig file (relative to the machine file)")
    law: str = _f("'poly5' (the rig's reference cycle) or a law.json file (relative to the machine file)",
                  default="poly5")
    phase_deg: float = _f("phase offset: the cam runs at master angle (master - phase)", "deg", default=0.0)
    phase_window_deg: tuple | None = _f("admissible phases [lo, hi] (unset: the phase is fixed)", "deg",
                                        default=None, kind="range")
    overrides: dict = _f("rig overrides {\"dotted.key\" = value}", default_factory=dict, kind="mapping")


#: the sections of a machine file: name -> section class (``axes``: a table of named tables)
SECTIONS = {"machine": MachineSpec, "bus": BusSpec, "axes": AxisSpec}


@dataclass
class Axis:
    """One axis of a loaded machine."""

    name: str
    rig: Rig
    cam: Cam
    law: str  #: as written in the machine file
    phase_deg: float
    window_deg: tuple | None  #: (lo, hi) or None (fixed)
    overrides: dict


@dataclass
class Bus:
    """The shared bus's parameters (capacitance: the axes' DC links plus the module)."""

    capacitance: float
    dc_bus_peak_voltage: float
    chopper_on_voltage: float
    grid_frequency: float
    active_front_end: bool
    extra_capacitance: float

    def drive(self, like):
        """A drive section with the bus's values (for the checks of :mod:`prototype.guards`)."""
        return dataclasses.replace(like, capacitance=self.capacitance, dc_bus_peak_voltage=self.dc_bus_peak_voltage,
                                   chopper_on_voltage=self.chopper_on_voltage, grid_frequency=self.grid_frequency,
                                   active_front_end=self.active_front_end)


@dataclass
class Machine:
    """A loaded, checked machine (see :func:`load_machine`)."""

    name: str
    description: str
    path: Path | None
    master_speed_rpm: float
    shared: bool
    bus: Bus
    axes: list
    notes: tuple = ()
    raw: dict = field(default_factory=dict, repr=False, compare=False)

    def with_overrides(self, overrides: dict) -> "Machine":
        """The machine with changes, checked like the file (:func:`machine_from_dict`).

        Keys: ``machine.master_speed_rpm``, ``bus.KEY`` (a ``[bus]`` key),
        ``axes.NAME.phase_deg`` / ``phase_window_deg`` / ``law`` / ``rig``, and
        ``axes.NAME.SECTION.KEY``: an override of that axis's rig
        (:meth:`prototype.rig.Rig.with_overrides`).
        """
        import copy

        raw = copy.deepcopy(self.raw)
        for key, value in dict(overrides).items():
            parts = str(key).split(".")
            if parts[0] in ("machine", "bus") and len(parts) == 2:
                raw.setdefault(parts[0], {})[parts[1]] = value
            elif parts[0] == "axes" and len(parts) >= 3 and parts[1] in raw.get("axes", {}):
                axis = raw["axes"][parts[1]]
                if len(parts) == 3 and parts[2] in ("phase_deg", "phase_window_deg", "law", "rig"):
                    axis[parts[2]] = value
                else:
                    axis.setdefault("overrides", {})[".".join(parts[2:])] = value
            else:
                raise MachineError(f"machine '{self.name}': override {key!r}: not a machine parameter; use "
                                   "machine.master_speed_rpm, bus.KEY, axes.NAME.phase_deg or axes.NAME.SECTION.KEY "
                                   f"(axes: {', '.join(self.axis_names())})")
        return machine_from_dict(raw, self.path)

    def to_flat_dict(self) -> dict:
        """Every input of the machine (each axis's rig parameters, cam, phase; the bus), JSON-ready."""
        return {
            "name": self.name, "master_speed_rpm": self.master_speed_rpm, "shared": self.shared,
            "bus": dataclasses.asdict(self.bus),
            "axes": {a.name: {"rig": a.rig.to_flat_dict(), "law": a.cam.to_dict(), "phase_deg": a.phase_deg,
                              "window_deg": list(a.window_deg) if a.window_deg else None} for a in self.axes},
        }

    @property
    def cycle_time(self) -> float:
        return self.axes[0].cam.cycle_time

    @property
    def master_period_deg(self) -> float:
        return self.axes[0].cam.master_period_deg

    def axis_names(self) -> list[str]:
        return [a.name for a in self.axes]

    def with_phases(self, phases) -> "Machine":
        """The same machine with other phase offsets [master deg] (each checked against its window)."""
        phases = list(phases)
        if len(phases) != len(self.axes):
            raise MachineError(f"{len(phases)} phases for {len(self.axes)} axes")
        axes = []
        for ax, ph in zip(self.axes, phases):
            _check_phase(ax.name, float(ph), ax.window_deg, f"machine '{self.name}'", fixed_ok=True)
            axes.append(dataclasses.replace(ax, phase_deg=float(ph)))
        return dataclasses.replace(self, axes=axes)

    def with_cams(self, cams) -> "Machine":
        """The same machine with other cams (one per axis; None keeps the axis's)."""
        axes = [ax if c is None else dataclasses.replace(ax, cam=c, law="law.json") for ax, c in zip(self.axes, cams)]
        m = dataclasses.replace(self, axes=axes)
        _check_master(m, f"machine '{self.name}'")
        return m

    def with_bus(self, shared: bool) -> "Machine":
        return dataclasses.replace(self, shared=bool(shared))


def _check_phase(name, phase, window, src, fixed_ok=False):
    if not math.isfinite(phase):
        raise MachineError(f"{src} [axes.{name}]: key 'phase_deg' = {phase!r}: must be a finite number [deg]")
    if window is None:
        return
    lo, hi = window
    if not lo - 1e-9 <= phase <= hi + 1e-9:
        raise MachineError(f"{src} [axes.{name}]: key 'phase_deg' = {phase:g} lies outside its phase_window_deg "
                           f"[{lo:g}, {hi:g}]: the window must contain the phase")


def _check_master(m: Machine, src: str) -> None:
    """Every axis's cam on the machine's master: its speed, its period, periodic."""
    for ax in m.axes:
        cam = ax.cam
        if not cam.periodic:
            raise MachineError(f"{src} [axes.{ax.name}]: law {ax.law!r} is an open cam; a machine's axes repeat "
                               "every cycle (periodic cams only)")
        if abs(cam.master_speed_rpm - m.master_speed_rpm) > 1e-9 * m.master_speed_rpm:
            raise MachineError(f"{src} [axes.{ax.name}]: its cam ({ax.law!r}) runs at {cam.master_speed_rpm:g} rpm, "
                               f"the machine's master at {m.master_speed_rpm:g} rpm ([machine] master_speed_rpm): "
                               "every axis runs on the one master")
    first = m.axes[0].cam
    for ax in m.axes[1:]:
        if abs(ax.cam.master_period_deg - first.master_period_deg) > 1e-9 * first.master_period_deg:
            raise MachineError(f"{src} [axes.{ax.name}]: its cam's cycle is {ax.cam.master_period_deg:g} master "
                               f"deg, axis '{m.axes[0].name}''s {first.master_period_deg:g}: the axes of a machine "
                               "share one cycle")


def _relative(base: Path | None, value: str) -> str:
    p = Path(value)
    if base is not None and not p.is_absolute() and (p.suffix or "/" in value):
        return str(base.parent / p)
    return value


def _parse_axis(name, table, src, path):
    where = f"{src} [axes.{name}]"
    if not isinstance(table, dict):
        raise MachineError(f"{where}: must be a table of keys")
    spec = parse_section(AxisSpec, table, where, MachineError)
    window, overrides = spec.phase_window_deg, spec.overrides
    try:
        rig = load_rig(_relative(path, spec.rig))
        if overrides:
            rig = rig.with_overrides(dict(overrides))
    except RigError as exc:
        raise MachineError(f"{where}: rig = {spec.rig!r}: {exc}") from None
    try:
        cam = cam_from_rig(rig) if spec.law == "poly5" else Cam.load(_relative(path, spec.law))
    except PrototypeError as exc:
        raise MachineError(f"{where}: law = {spec.law!r}: {exc}") from None
    return Axis(name=name, rig=rig, cam=cam, law=spec.law, phase_deg=spec.phase_deg, window_deg=window,
                overrides=dict(overrides))


def _common(axes, key, src, bus_key):
    values = {a.name: getattr(a.rig.drive, key) for a in axes}
    distinct = set(values.values())
    if len(distinct) > 1:
        raise MachineError(f"{src} [bus]: the axes' drives disagree on {key} "
                           f"({', '.join(f'{n} {v}' for n, v in values.items())}); set [bus] {bus_key} for the "
                           "shared bus")
    return distinct.pop()


def machine_from_dict(data: dict, path: Path | None = None) -> Machine:
    """Build and check a :class:`Machine` from a parsed machine file."""
    src = str(path) if path else "<machine>"
    if not isinstance(data, dict):
        raise MachineError(f"{src}: a machine file must be a table of sections")
    allowed = {"name", "description", "notes", "machine", "bus", "axes"}
    check_keys(data, sorted(allowed), src, MachineError, what="section or key")
    if "machine" not in data:
        raise MachineError(f"{src}: missing required section [machine] (master_speed_rpm)")
    spec = parse_section(MachineSpec, data["machine"], f"{src} [machine]", MachineError)
    bus_spec = parse_section(BusSpec, data.get("bus", {}), f"{src} [bus]", MachineError)
    axes_t = data.get("axes")
    if not isinstance(axes_t, dict) or not axes_t:
        raise MachineError(f"{src}: no [axes.NAME] section: a machine needs at least one axis")
    axes = [_parse_axis(str(n), t, src, path) for n, t in axes_t.items()]
    for key in ("name", "description"):
        if key in data and not isinstance(data[key], str):
            raise MachineError(f"{src}: key '{key}' = {data[key]!r}: must be a string")
    notes = data.get("notes", [])
    if not isinstance(notes, list) or not all(isinstance(n, str) for n in notes):
        raise MachineError(f"{src}: key 'notes': must be a list of strings")
    bus = Bus(
        capacitance=sum(a.rig.drive.capacitance for a in axes) + bus_spec.extra_capacitance,
        dc_bus_peak_voltage=bus_spec.dc_bus_peak_voltage or _common(axes, "dc_bus_peak_voltage", src,
                                                                    "dc_bus_peak_voltage"),
        chopper_on_voltage=bus_spec.chopper_on_voltage or _common(axes, "chopper_on_voltage", src,
                                                                  "chopper_on_voltage"),
        grid_frequency=bus_spec.grid_frequency or _common(axes, "grid_frequency", src, "grid_frequency"),
        active_front_end=(bus_spec.active_front_end if bus_spec.active_front_end is not None
                          else _common(axes, "active_front_end", src, "active_front_end")),
        extra_capacitance=bus_spec.extra_capacitance,
    )
    if not bus.chopper_on_voltage > bus.dc_bus_peak_voltage:
        raise MachineError(f"{src} [bus]: chopper_on_voltage {bus.chopper_on_voltage:g} V must exceed "
                           f"dc_bus_peak_voltage {bus.dc_bus_peak_voltage:g} V (otherwise the chopper burns the "
                           "rectifier's energy)")
    m = Machine(name=str(data.get("name", path.stem if path else "machine")), description=str(data.get("description", "")),
                path=path, master_speed_rpm=spec.master_speed_rpm, shared=bus_spec.shared, bus=bus, axes=axes,
                notes=tuple(notes), raw=data)
    _check_master(m, src)
    for ax in axes:
        _check_phase(ax.name, ax.phase_deg, ax.window_deg, src)
        try:
            guards.check_drive(bus.drive(ax.rig.drive) if m.shared else ax.rig.drive)
        except SimulationError as exc:
            raise MachineError(f"{src} [axes.{ax.name}]: {exc}") from None
    return m


def load_machine(name_or_path="two-axis") -> Machine:
    """Load and check a machine by bundled name or path (errors: :class:`MachineError`, one line)."""
    if isinstance(name_or_path, Machine):
        return name_or_path
    p = Path(name_or_path)
    if not (p.suffix.lower() == ".toml" or p.exists() or "/" in str(name_or_path)):
        p = MACHINES_DIR / f"{name_or_path}.toml"
        if not p.exists():
            raise MachineError(f"machine {str(name_or_path)!r}: not a bundled machine and not a file; bundled "
                               f"machines: {', '.join(bundled_machines())}")
    data = load_toml(p, MachineError, "machine file")
    return machine_from_dict(data, p)


# --------------------------------------------------------------------------- compiled loop (reduced)


@njit(cache=True)
def _run_reduced(S, M, Q, qbus, bus, shared, tabs, tps, t_shift, thetas, omegas, ref_theta, ref_omega, n_steps,
                 n_sub, logs, bus_log, mechs, imax_div):
    """All axes in lock-step, reduced models (RK4), their drive trains on one bus (``shared``) or each on its own.

    Returns ``-1``, or ``j * n_axes + a`` for the first step ``j`` where axis
    ``a`` diverged.
    """
    n_ax = S.shape[0]
    h = n_sub * qbus[tr.Q_DT]
    w_prev = omegas.copy()
    th_m = np.empty(n_ax)
    w_m = np.empty(n_ax)
    w_emf = np.empty(n_ax)
    taus = np.empty(n_ax)
    for j in range(n_steps):
        t = j * h
        for a in range(n_ax):
            ratio = tps[a].ratio
            mechs[a, j, 0] = thetas[a]
            mechs[a, j, 1] = omegas[a]
            w_emf[a] = ratio * (1.5 * omegas[a] - 0.5 * w_prev[a])
            th_m[a] = ratio * thetas[a]
            w_m[a] = ratio * omegas[a]
        if shared:
            tr.advance_machine(S, M, Q, qbus, bus, th_m, w_m, w_emf, ref_theta, ref_omega, n_sub, logs, bus_log, j,
                               taus)
        else:
            for a in range(n_ax):
                taus[a] = tr.advance(S[a], M[a], Q[a], th_m[a], w_m[a], w_emf[a], ref_theta[a], ref_omega[a], n_sub,
                                     logs[a], j)
        for a in range(n_ax):
            tau, p_mesh, p_drag = trans.input_torque(taus[a], w_emf[a], tps[a])
            w_prev[a] = omegas[a]
            th, w, p_f, p_proc = tb.rk4_step(thetas[a], omegas[a], tau, t - t_shift[a], h, tabs[a])
            thetas[a] = th
            omegas[a] = w
            mechs[a, j, 2] = p_f
            mechs[a, j, 3] = p_proc
            mechs[a, j, 4] = p_mesh + p_drag
            mechs[a, j, 5] = tau
        for a in range(n_ax):
            k_end = int(S[a, tr.S_K])
            err = abs(ref_theta[a, k_end] / tps[a].ratio - thetas[a])
            if not (err < 1.0) or not (abs(S[a, tr.S_IQM]) < imax_div[a]):
                for b in range(n_ax):
                    mechs[b, j + 1, 0] = thetas[b]
                    mechs[b, j + 1, 1] = omegas[b]
                return j * n_ax + a
    for a in range(n_ax):
        mechs[a, n_steps, 0] = thetas[a]
        mechs[a, n_steps, 1] = omegas[a]
    return -1


@njit(cache=True)
def _forces_at_end(cf, fpar, ftab, fscal, theta, omega, w_prev, t, out):
    """Process force magnitudes [N] at the predicted end of a multibody step (as the single-rig coupling)."""
    h = fscal[8]
    th_end = theta + h * (1.5 * omega - 0.5 * w_prev)
    w_end = 2.0 * omega - w_prev
    i, u = tb._locate(th_end, fscal[0], fscal[1], int(fscal[2]), fscal[3] > 0.5)
    n_forces = int(fscal[5])
    for k in range(n_forces):
        out[k] = tb._force(cf, fpar, ftab, int(fscal[4]), n_forces, fscal[6], fscal[7], k, i, u, w_end, t + h)[0]


@njit(cache=True)
def _machine_coupling(S, M, Q, qbus, bus, shared, tpas, thetas, omegas, w_prev, ref_theta, ref_omega, n_sub, logs,
                      bus_log, j, mechs, taus_end):
    """One multibody step of every axis's drive train (shared bus or own buses); end-of-step input torques out."""
    n_ax = S.shape[0]
    if shared:
        th_m = np.empty(n_ax)
        w_m = np.empty(n_ax)
        w_emf = np.empty(n_ax)
        taus = np.empty(n_ax)
        for a in range(n_ax):
            ratio = tpas[a, 0]
            th_m[a] = ratio * thetas[a]
            w_m[a] = ratio * omegas[a]
            w_emf[a] = ratio * (1.5 * omegas[a] - 0.5 * w_prev[a])
        tr.advance_machine(S, M, Q, qbus, bus, th_m, w_m, w_emf, ref_theta, ref_omega, n_sub, logs, bus_log, j,
                           taus)
        for a in range(n_ax):
            tp = trans.TransmissionParams(tpas[a, 0], tpas[a, 1], tpas[a, 2], tpas[a, 3], tpas[a, 4], tpas[a, 5])
            ratio = tp.ratio
            taus_end[a], _, _ = trans.input_torque(S[a, tr.S_TAU_END], ratio * (2.0 * omegas[a] - w_prev[a]), tp)
            _, p_mesh, p_drag = trans.input_torque(logs[a, j, tr.L_TAU], w_emf[a], tp)
            mechs[a, j, 0] = thetas[a]
            mechs[a, j, 1] = omegas[a]
            mechs[a, j, 4] = p_mesh + p_drag
            mechs[a, j, 5] = taus_end[a]
    else:
        for a in range(n_ax):
            taus_end[a] = _coupling_step(S[a], M[a], Q[a], tpas[a], thetas[a], omegas[a], w_prev[a], ref_theta[a],
                                         ref_omega[a], n_sub, logs[a], j, mechs[a])


# --------------------------------------------------------------------------- simulation


class MachineSimulation:
    """The coupled virtual prototype of a machine.

    Parameters
    ----------
    machine : Machine, str or Path
        A loaded machine, a bundled machine name or a machine file.
    fidelity : {'multibody', 'reduced'}
    step, substeps : as :class:`prototype.simulation.Simulation` (one grid for all axes).
    check_stability : bool
        Refuse an axis whose sampled cascade is unstable (before each run).
    """

    def __init__(self, machine="two-axis", *, fidelity=FIDELITY, step=STEP_S, substeps=SUBSTEPS, check_stability=True):
        self.machine = load_machine(machine)
        if fidelity not in FIDELITIES:
            raise SimulationError(f"fidelity {fidelity!r} unknown; allowed: {', '.join(FIDELITIES)}")
        self.fidelity = fidelity
        self.step = float(step)
        self.substeps = int(substeps)
        self.substep = self.step / self.substeps
        self.check_stability = check_stability
        # one single-rig simulation per axis: its packed rig, its checks (reduced: no Exudyn model of its own)
        self._axes = {ax.name: Simulation(ax.rig, ax.cam, fidelity="reduced", step=step, substeps=substeps,
                                          check_stability=check_stability) for ax in self.machine.axes}
        self._model = None
        self._model_key = None
        self.last_timing: dict = {}

    def close(self):
        if self._model is not None:
            self._model.close()
            self._model = None
            self._model_key = None

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 - best effort at interpreter shutdown
            pass

    def _buffers(self, n_ax, n_steps):
        """The run's logs, zeroed; kept from run to run (the results copy what they keep): fresh arrays of this
        size come from the operating system page by page, which cost as much as the time loop."""
        key = (n_ax, n_steps)
        buf = getattr(self, "_buf", None)
        if buf is None or buf[0] != key:
            buf = (key, np.zeros((n_ax, n_steps, tr.N_L)), np.zeros((n_steps, tr.N_BL)),
                   np.zeros((n_ax, n_steps + 1, N_MECH)))
            self._buf = buf
        else:
            for a in buf[1:]:
                a.fill(0.0)
        return buf[1], buf[2], buf[3]

    def _model_for(self, builds):
        key = tuple((b.rig.linkage, b.rig.reflected_inertia()) for b in builds)
        if self._model is None or self._model_key != key:
            self.close()
            from .mechanism.multibody_machine import MachineModel

            self._model = MachineModel([(b.rig.linkage, b.configurations, b.rig.reflected_inertia()) for b in builds])
            self._model_key = key
        return self._model

    def run(self, cycles: int = 2, machine: Machine | None = None, shared: bool | None = None) -> "MachineResult":
        """Simulate ``cycles`` cycles of the machine from rest (every axis at its reference's start angle).

        ``machine``: the same axes with other phases or cams (:meth:`Machine.with_phases`,
        :meth:`Machine.with_cams`); ``shared``: override the file's bus (False: every axis
        on its own drive's bus). The machine's figures are those of the last cycle.
        """
        mach = machine or self.machine
        if [a.name for a in mach.axes] != list(self._axes):
            raise MachineError("a run's machine must have the simulation's axes")
        shared = mach.shared if shared is None else bool(shared)
        t0 = time.perf_counter()
        n_ax = len(mach.axes)
        builds, grids = [], []
        for ax in mach.axes:
            sim = self._axes[ax.name]
            grids.append(guards.check_run(ax.cam, cycles, self.step, self.substeps))
            builds.append(sim._build_for(ax.cam, None))
        n_steps = grids[0]["steps"] * cycles
        n_sub = self.substeps
        n_sub_total = n_steps * n_sub
        n_k = n_sub_total + max(int(b.drive[tr.Q_NP]) for b in builds) + 1
        dt_e = self.substep
        rate = mach.axes[0].cam.master_speed_deg_per_s
        shifts = np.array([ax.phase_deg / rate for ax in mach.axes])
        ref_theta = np.empty((n_ax, n_k))
        ref_omega = np.empty((n_ax, n_k))
        starts, step_refs = [], []
        bus = mach.bus
        for a, (ax, b) in enumerate(zip(mach.axes, builds)):
            ratio = b.transmission.ratio
            r = ax.cam.sample(np.arange(n_k) * dt_e - shifts[a])
            ref_theta[a] = np.asarray(r[0], dtype=float) * ratio
            ref_omega[a] = np.asarray(r[1], dtype=float) * ratio
            starts.append((float(r[0][0]), float(r[1][0])))
            step_refs.append(tuple(np.asarray(x[:n_sub_total:n_sub], dtype=float) for x in r))
            guards.check_motor(b.motor, dt_e, float(np.max(np.abs(ref_omega[a]))), f"axis '{ax.name}': ")
            if self.check_stability:
                self._axes[ax.name]._assert_stable(ax.cam, b)
        Q = np.array([b.drive for b in builds])
        qbus = Q[0].copy()
        if shared:
            qbus[tr.Q_CAP] = bus.capacitance
            qbus[tr.Q_VUP] = bus.dc_bus_peak_voltage
            qbus[tr.Q_VON] = bus.chopper_on_voltage
            qbus[tr.Q_FREQ] = bus.grid_frequency
            qbus[tr.Q_AFE] = 1.0 if bus.active_front_end else 0.0
            qbus[tr.Q_RDECAY] = math.exp(-dt_e * 6.0 * bus.grid_frequency)
            Q[:, tr.Q_CAP] = bus.capacitance
            S = np.array([tr.default_state(bus.capacitance, bus.dc_bus_peak_voltage) for _ in builds])
        else:
            S = np.array([tr.default_state(q[tr.Q_CAP], q[tr.Q_VUP]) for q in Q])
        M = np.array([b.motor for b in builds])
        bus_state = np.zeros(tr.N_B)
        bus_state[tr.B_EC] = 0.5 * qbus[tr.Q_CAP] * qbus[tr.Q_VUP] ** 2
        logs, bus_log, mechs = self._buffers(n_ax, n_steps)
        imax_div = np.array([20.0 * max(q[tr.Q_IMAX], 1.0) for q in Q])
        thetas = np.array([s[0] for s in starts])
        omegas = np.array([s[1] for s in starts])
        t_setup = time.perf_counter() - t0
        if self.fidelity == "reduced":
            tabs = tuple(b.tables for b in builds)
            tps = tuple(b.transmission for b in builds)
            code = _run_reduced(S, M, Q, qbus, bus_state, shared, tabs, tps, shifts, thetas.copy(), omegas.copy(),
                                ref_theta, ref_omega, n_steps, n_sub, logs, bus_log, mechs, imax_div)
        else:
            code = self._run_multibody(S, M, Q, qbus, bus_state, shared, builds, shifts, thetas, omegas, ref_theta,
                                       ref_omega, n_steps, logs, bus_log, mechs, imax_div)
        t_run = time.perf_counter() - t0 - t_setup
        if code >= 0:
            j, a = divmod(code, n_ax)
            ax = mach.axes[a]
            raise SimulationError(f"machine '{mach.name}': axis '{ax.name}' diverged at t = {(j + 1) * self.step:.5f} s "
                                  f"(i_q = {S[a, tr.S_IQM]:.3g} A): its controller cannot follow the motion on rig "
                                  f"'{ax.rig.name}'")
        if not (np.all(np.isfinite(logs)) and np.all(np.isfinite(mechs)) and np.all(np.isfinite(bus_log))):
            raise SimulationError(f"machine '{mach.name}': the simulation produced non-finite values")
        results = {}
        for a, (ax, b) in enumerate(zip(mach.axes, builds)):
            results[ax.name] = Result.from_run(
                build=b, cam=ax.cam, fidelity=self.fidelity, cycles=cycles, step=self.step, substeps=n_sub,
                log=logs[a], mech=mechs[a], state=S[a], reference=step_refs[a], shared_bus=shared,
                time_shift=shifts[a])
        out = MachineResult(mach, shared, results, bus_log, bus_state, qbus, cycles, self.step, self.fidelity)
        self.last_timing = {"setup_s": t_setup, "run_s": t_run, "post_s": time.perf_counter() - t0 - t_setup - t_run}
        return out

    def _run_multibody(self, S, M, Q, qbus, bus_state, shared, builds, shifts, thetas, omegas, ref_theta, ref_omega,
                       n_steps, logs, bus_log, mechs, imax_div):
        model = self._model_for(builds)
        model.reset(thetas, omegas)
        n_ax = len(builds)
        n_sub = self.substeps
        h = self.step
        tpas = np.array([np.array(b.transmission, dtype=float) for b in builds])
        ratios = tpas[:, 0].copy()
        w_prev = omegas.copy()
        taus_end = np.zeros(n_ax)
        forces = []  # per axis with process forces: (axis, tables' arrays, fscal, directions, magnitudes)
        for a, b in enumerate(builds):
            tab = b.tables
            fs = b.rig.linkage.forces
            if fs:
                fscal = np.array([tab.theta0, tab.inv_dtheta, tab.n, 1.0 if tab.periodic else 0.0, 2 + tab.n_joints,
                                  tab.n_forces, tab.master_rate, tab.master_period, h])
                forces.append((a, tab.cf, tab.fpar, tab.ftab, fscal, [(f.direction[0], f.direction[1]) for f in fs],
                               np.zeros(len(fs))))
        state = model.input_states
        set_torque = model.set_torque
        set_force = model.set_force
        coupling = _machine_coupling
        counter = [0, -1]

        def prestep(t):
            j = counter[0]
            if j >= n_steps:
                return
            th, w = state()
            if counter[1] >= 0:  # diverged: hold the rest at zero torque
                for a in range(n_ax):
                    mechs[a, j, 0] = th[a]
                    mechs[a, j, 1] = w[a]
                    set_torque(a, 0.0)
                counter[0] = j + 1
                return
            coupling(S, M, Q, qbus, bus_state, shared, tpas, th, w, w_prev, ref_theta, ref_omega, n_sub, logs,
                     bus_log, j, mechs, taus_end)
            for a, cf, fpar, ftab, fscal, dirs, mags in forces:
                _forces_at_end(cf, fpar, ftab, fscal, th[a], w[a], w_prev[a], t - shifts[a], mags)
                for k in range(len(dirs)):
                    set_force(a, k, mags[k] * dirs[k][0], mags[k] * dirs[k][1])
            w_prev[:] = w
            for a in range(n_ax):
                tau = taus_end[a]
                if not (abs(ref_theta[a, j * n_sub] / ratios[a] - th[a]) < DIVERGENCE_TRACKING_ERROR) or \
                        not (abs(S[a, tr.S_IQM]) < imax_div[a]):
                    counter[1] = max(j - 1, 0) * n_ax + a
                    tau = 0.0
                set_torque(a, tau)
            counter[0] = j + 1

        try:
            model.run(n_steps * h, h, prestep)
        except SimulationError:
            raise
        except Exception as exc:  # Exudyn solver failure
            raise SimulationError(f"multibody solver failed: {exc}") from None
        th, w = state()
        mechs[:, n_steps, 0] = th
        mechs[:, n_steps, 1] = w
        if counter[0] < n_steps:
            raise SimulationError(f"multibody solver stopped after {counter[0]} of {n_steps} steps")
        t_b = np.arange(n_steps + 1) * h
        for a, b in enumerate(builds):
            pf, pp = tb.power_series(mechs[a, :, 0].copy(), mechs[a, :, 1].copy(), t_b - shifts[a], b.tables)
            mechs[a, :n_steps, M_P_F] = 0.5 * (pf[:-1] + pf[1:])
            mechs[a, :n_steps, M_P_PROC] = 0.5 * (pp[:-1] + pp[1:])
        return counter[1]


# --------------------------------------------------------------------------- result

BUS_SERIES = {
    "t": ("s", "time at the start of the step"),
    "cycle": ("-", "cycle index (0 = first)"),
    "master_angle": ("deg", "master axis angle within the cycle"),
    "p_el": ("W", "power from the grid (all rectifiers)"),
    "p_el_window": ("W", "grid power averaged over the trailing controller base period T_p (peak-power metric)"),
    "p_d": ("W", "drain (brake) resistor power (all choppers)"),
    "p_c": ("W", "power into the DC-bus capacitors"),
    "p_inv": ("W", "the inverters' summed power"),
    "v_dc": ("V", "DC-bus voltage (separate buses: the highest of the axes' buses)"),
}


class MachineResult:
    """Every axis's :class:`prototype.result.Result` and the bus's series and ledger of one machine run.

    ``axes``: name -> Result (on a shared bus its figures start from the energy
    the axis draws from the bus, ``bus_energy_J``); ``bus``: the series of
    :data:`BUS_SERIES`; ``per_cycle``: the machine's figures of every cycle;
    ``summary()``: the last (settled) cycle's at the top level.
    """

    def __init__(self, machine, shared, axes, bus_log, bus_state, qbus, cycles, step, fidelity):
        self.machine = machine
        self.shared = bool(shared)
        self.axes = axes
        self.cycles = int(cycles)
        self.step = float(step)
        self.fidelity = fidelity
        res = list(axes.values())
        n = len(res[0]["t"])
        t = np.arange(n) * step
        if self.shared:
            b = {"p_el": bus_log[:, tr.BL_P_EL].copy(), "p_d": bus_log[:, tr.BL_P_D].copy(),
                 "p_c": bus_log[:, tr.BL_P_C].copy(), "p_inv": bus_log[:, tr.BL_P_INV].copy(),
                 "v_dc": bus_log[:, tr.BL_VDC].copy()}
            self._e_c = np.append(bus_log[:, tr.BL_E_C], bus_state[tr.B_EC])
        else:
            b = {k: np.sum([r[k] for r in res], axis=0) for k in ("p_el", "p_d", "p_c", "p_inv")}
            b["v_dc"] = np.max([r["v_dc"] for r in res], axis=0)
            # the capacitors' energy change since the start at every step boundary (n + 1 values)
            self._e_c = np.concatenate(([0.0], np.cumsum(b["p_c"]) * step))
        window = max(int(round(ax.rig.controller.position_period / step)) for ax in machine.axes)
        b["p_el_window"] = _trailing_mean(b["p_el"], window)
        rows = n // self.cycles
        self.bus = {"t": t, "cycle": np.repeat(np.arange(self.cycles), rows).astype(float),
                    "master_angle": np.mod(t * machine.axes[0].cam.master_speed_deg_per_s, machine.master_period_deg),
                    **b}
        self.rows_per_cycle = rows
        self.per_cycle = [self._cycle(slice(c * rows, (c + 1) * rows)) for c in range(self.cycles)]

    def _cycle(self, sl) -> dict:
        b, h = self.bus, self.step
        grid = float(np.sum(b["p_el"][sl]) * h)
        drain = float(np.sum(b["p_d"][sl]) * h)
        inv = float(np.sum(b["p_inv"][sl]) * h)
        d_c = float(self._e_c[sl.stop] - self._e_c[sl.start])
        bus_res = grid - inv - d_c - drain
        c = sl.start // self.rows_per_cycle
        axes = {name: r.per_cycle[c] for name, r in self.axes.items()}
        key = "bus_energy_J" if self.shared else "grid_energy_J"
        # the whole chain: grid = capacitor change + drain + every axis's stored energy, losses and process work
        ax_terms = 0.0
        for a in axes.values():
            L = a["ledger_J"]
            ax_terms += L["inductance_change"] + L["mechanism_change"] + L["losses_total"] + L["process_work"]
            if not self.shared:  # the drain resistors are the bus's terms (drain), not the axes' losses
                ax_terms -= a["losses_J"]["drain_resistor"]
        chain = grid - d_c - drain - ax_terms
        denom = max(abs(grid), 1e-12)
        return {
            "grid_energy_J": grid,
            "peak_grid_power_W": float(np.max(b["p_el_window"][sl])),
            "drain_resistor_J": drain,
            "inverters_energy_J": inv,
            "capacitor_change_J": d_c,
            "process_work_J": float(sum(a["process_work_J"] for a in axes.values())),
            "max_dc_bus_voltage_V": float(np.max(b["v_dc"][sl])),
            "min_dc_bus_voltage_V": float(np.min(b["v_dc"][sl])),
            "ledger_residual_rel": float(abs(chain) / denom),
            "bus_ledger_residual_rel": float(abs(bus_res) / denom),
            "axes_ledger_residual_rel": max(a["ledger_residual_rel"] for a in axes.values()),
            "axis_energy_J": {name: a[key] for name, a in axes.items()},
        }

    def summary(self) -> dict:
        """JSON-ready: the last cycle's machine figures at the top, every cycle, every axis's summary."""
        out = dict(self.per_cycle[-1])
        m = self.machine
        out.update({
            "machine": m.name,
            "fidelity": self.fidelity,
            "shared_bus": self.shared,
            "cycles": self.cycles,
            "reported_cycle": self.cycles - 1,
            "cycle_time_s": m.cycle_time,
            "master_speed_rpm": m.master_speed_rpm,
            "step_s": self.step,
            "bus": {"capacitance_F": m.bus.capacitance if self.shared else None,
                    "dc_bus_peak_voltage_V": m.bus.dc_bus_peak_voltage, "chopper_on_voltage_V": m.bus.chopper_on_voltage,
                    "grid_frequency_Hz": m.bus.grid_frequency, "active_front_end": m.bus.active_front_end},
            "phases_deg": {ax.name: ax.phase_deg for ax in m.axes},
            "per_cycle": [dict(c, cycle=i) for i, c in enumerate(self.per_cycle)],
        })
        axes = {}
        for ax in m.axes:
            s = self.axes[ax.name].summary()
            s["reported"] = dict(self.axes[ax.name].per_cycle[-1], cycle=self.cycles - 1)
            s.update({"phase_deg": ax.phase_deg, "law": ax.law, "rig": ax.rig.name})
            axes[ax.name] = s
        out["axes"] = axes
        return out

    def write_csv(self, out_dir) -> list:
        """``bus.csv`` and ``timeseries_<axis>.csv`` into ``out_dir``; returns the paths."""
        out = Path(out_dir)
        names = list(self.bus)
        cols = [self.bus[k] for k in names]
        header = [f"{k} [{BUS_SERIES[k][0]}]" for k in names]
        for name, r in self.axes.items():
            cols.append(r["p_inv"])
            header.append(f"p_inv_{name} [W]")
        path = out / "bus.csv"
        np.savetxt(path, np.column_stack(cols), delimiter=",", header=",".join(header), comments="", fmt="%.9g")
        paths = [path]
        for name, r in self.axes.items():
            p = out / f"timeseries_{name}.csv"
            r.write_csv(p)
            paths.append(p)
        return paths

    def __repr__(self):
        c = self.per_cycle[-1]
        return (f"<MachineResult {self.machine.name!r}, {self.fidelity}, {'shared bus' if self.shared else 'own buses'}, "
                f"{self.cycles} cycle(s); last cycle: grid energy {c['grid_energy_J']:.4g} J, peak grid power "
                f"{c['peak_grid_power_W']:.4g} W, drain {c['drain_resistor_J']:.4g} J, ledger residual "
                f"{c['ledger_residual_rel']:.1e}>")


# --------------------------------------------------------------------------- limits


def limit_violations(result: MachineResult) -> list:
    """Every axis's limits (:func:`prototype.limitcheck.limit_violations`) on a machine run, each entry with ``axis``.

    On a shared bus the bus-voltage check uses the bus's chopper level.
    """
    from types import SimpleNamespace

    from .limitcheck import limit_violations as axis_violations

    out = []
    for ax in result.machine.axes:
        rig = ax.rig
        if result.shared:
            rig = SimpleNamespace(limits=rig.limits, drive=result.machine.bus.drive(rig.drive))
        for v in axis_violations(result.axes[ax.name], rig):
            out.append({"axis": ax.name, **v})
    return out


def machine_toml(machine: Machine, laws: dict | None = None) -> str:
    """The text of a machine file for ``machine`` (``laws``: axis -> law file name written beside it).

    Rig and law files are referred to by absolute path (bundled rigs by name),
    so the file loads from wherever it is written.
    """
    def q(s):
        return '"' + str(s).replace("\\", "\\\\").replace('"', '\\"') + '"'

    lines = [f"# written by prototype {machine.name!r}", f"name = {q(machine.name)}"]
    if machine.description:
        lines.append(f"description = {q(machine.description)}")
    lines += ["", "[machine]", f"master_speed_rpm = {machine.master_speed_rpm!r}", "", "[bus]",
              f"shared = {'true' if machine.shared else 'false'}",
              f"extra_capacitance = {machine.bus.extra_capacitance!r}",
              f"dc_bus_peak_voltage = {machine.bus.dc_bus_peak_voltage!r}",
              f"chopper_on_voltage = {machine.bus.chopper_on_voltage!r}",
              f"grid_frequency = {machine.bus.grid_frequency!r}",
              f"active_front_end = {'true' if machine.bus.active_front_end else 'false'}"]
    for ax in machine.axes:
        rig = ax.rig.path
        bundled = rig is not None and Path(rig).parent.resolve() == (Path(__file__).parent / "rigs").resolve()
        rig_ref = ax.rig.name if bundled or rig is None else str(Path(rig).resolve())
        law = (laws or {}).get(ax.name)
        if law is None:
            law = ax.law if ax.law == "poly5" or machine.path is None else str(
                (Path(machine.path).parent / ax.law).resolve())
        lines += ["", f"[axes.{ax.name}]", f"rig = {q(rig_ref)}", f"law = {q(law)}", f"phase_deg = {ax.phase_deg!r}"]
        if ax.window_deg is not None:
            lines.append(f"phase_window_deg = [{ax.window_deg[0]!r}, {ax.window_deg[1]!r}]")
        if ax.overrides:
            lines.append("overrides = { " + ", ".join(f"{q(k)} = {_toml_value(v, q)}" for k, v in ax.overrides.items())
                         + " }")
    return "\n".join(lines) + "\n"


def _toml_value(v, q):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return q(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x, q) for x in v) + "]"
    return repr(float(v)) if isinstance(v, float) else repr(v)
