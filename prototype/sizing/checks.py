"""The checks of a duty cycle against a motor and a drive (:func:`size`), each with value, allowed value,
unit and margin, and the verdict (:class:`SizingReport`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..drivetrain import thermal as th
from .duty import DutyCycle, duty_metrics
from .envelope import envelope, voltage_limited_torque
from .ratings import RPM, DriveRatings, MotorModel, MotorRatings
from .thermal import thermal_state


@dataclass(frozen=True)
class Check:
    """One check: ``ok`` is True, False, or None (not checked: a rating is missing).

    ``margin = (allowed - value) / allowed`` (positive: inside).
    """

    name: str
    value: float
    allowed: float | None
    unit: str
    ok: bool | None
    note: str = ""

    @property
    def margin(self):
        if self.allowed is None or not math.isfinite(self.value) or self.allowed == 0:
            return None
        return (self.allowed - self.value) / abs(self.allowed)

    def to_dict(self):
        return {"name": self.name, "value": self.value, "allowed": self.allowed, "unit": self.unit, "ok": self.ok,
                "margin": self.margin, "note": self.note}


def _check(name, value, allowed, unit, note="", missing=""):
    if allowed is None:
        return Check(name, float(value), None, unit, None, missing or "not checked: rating unknown")
    return Check(name, float(value), float(allowed), unit, bool(value <= allowed), note)


@dataclass(frozen=True)
class SizingReport:
    """What :func:`size` found: metrics, thermal state, checks and verdict."""

    metrics: dict
    thermal: dict
    checks: list
    envelope_curves: dict = field(repr=False)
    points: dict = field(repr=False)

    @property
    def failed(self):
        return [c for c in self.checks if c.ok is False]

    @property
    def unchecked(self):
        return [c for c in self.checks if c.ok is None]

    @property
    def verdict(self):
        """``"ok"``; else the failed checks (name, value, allowed, unit); ``"incomplete"`` when nothing failed
        but some checks lacked a rating."""
        if self.failed:
            return [{"name": c.name, "value": c.value, "allowed": c.allowed, "unit": c.unit} for c in self.failed]
        return "incomplete" if self.unchecked else "ok"

    def plot(self, path=None, title=""):
        """The torque-speed envelope with the cycle's operating points (:func:`prototype.plots.envelope_figure`).

        Returns a :class:`matplotlib.figure.Figure`; ``path``: also written there.
        """
        from .. import plots

        return plots.envelope_figure(self.envelope_curves, self.points, path, title=title)

    def to_dict(self):
        return {"verdict": self.verdict, **self.metrics, "thermal": dict(self.thermal),
                "checks": [c.to_dict() for c in self.checks],
                "unchecked": [c.name for c in self.unchecked]}


def size(duty: DutyCycle, motor: MotorModel, ratings: MotorRatings, drive: DriveRatings, *, ambient_c=40.0,
         j_red_max=None, gear_ratio=1.0, tracking_limit_deg=None, simulated_at_c=th.REFERENCE_TEMPERATURE_C,
         envelope_samples=200) -> SizingReport:
    """Check a duty cycle against a motor and drive.

    Parameters
    ----------
    duty : DutyCycle
        The settled cycle, motor side (:func:`duty_from_result`).
    motor : MotorModel
        The simulated motor's dq constants (voltage-limit envelope).
    ratings, drive : MotorRatings, DriveRatings
    ambient_c : float
        Ambient temperature of the thermal steady state [degC].
    j_red_max : float, optional
        Largest load inertia at the motor shaft, rotor excluded [kg m^2] (for the inertia ratio
        ``J_red,max / (i_g^2 J_motor)``, reported, not checked).
    tracking_limit_deg : float, optional
        Largest allowed tracking error [deg] (the rig's ``[limits]``); a check when given.
    simulated_at_c : float
        Winding temperature the simulation's R and K_t stand for [degC].
    """
    m = duty_metrics(duty)
    checks = []
    # continuous torque: the S1 line at the RMS speed
    s1 = ratings.s1_torque(m["rms_speed_rpm"] * RPM)
    checks.append(_check("rms_torque", m["rms_torque_Nm"], None if s1 is None else float(s1), "N m",
                         note="S1 torque at the RMS speed"))
    checks.append(_check("peak_torque", m["peak_torque_Nm"], ratings.peak_torque, "N m"))
    # every operating point inside min(M_max, voltage limit), in its quadrant, at its own v_dc
    w, tau = duty.speed, duty.torque
    motoring = tau * w >= 0.0
    allowed = np.where(motoring, envelope(w, duty.v_dc, motor, ratings, True),
                       envelope(w, duty.v_dc, motor, ratings, False))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(allowed > 0, np.abs(tau) / allowed, np.where(np.abs(tau) > 0, np.inf, 0.0))
    worst = int(np.argmax(ratio))
    outside = int(np.sum(ratio > 1.0))
    checks.append(Check("envelope", float(ratio[worst]), 1.0, "-", bool(ratio[worst] <= 1.0),
                        f"largest |tau|/allowed at {abs(w[worst]) / RPM:.0f} rpm, {abs(tau[worst]):.2f} N m; "
                        f"{outside} of {ratio.size} points outside"
                        + ("" if ratings.peak_torque is not None else "; voltage limit only (M_max unknown)")))
    checks.append(_check("speed", m["peak_speed_rpm"], None if ratings.max_speed is None else ratings.max_speed / RPM,
                         "rpm"))
    checks.append(_check("motor_peak_current", m["peak_current_A"], ratings.peak_current, "A",
                         note="RMS value of the largest phase-current amplitude"))
    checks.append(_check("drive_rms_current", m["rms_current_A"], drive.rated_current, "A"))
    checks.append(_check("drive_peak_current", m["peak_current_A"], drive.peak_current, "A"))
    checks.append(_check("brake_resistor_power", m["brake_average_power_W"], drive.brake_resistor_power, "W",
                         note=f"{m['brake_energy_per_cycle_J']:.3g} J per cycle"))
    if drive.brake_resistor_peak_power is not None:
        checks.append(_check("brake_resistor_peak_power", m["brake_peak_power_W"], drive.brake_resistor_peak_power,
                             "W"))
    # thermal steady state
    thermal = thermal_state(m["mean_copper_loss_W"], m["mean_iron_loss_W"], ratings, ambient_c, simulated_at_c)
    checks.append(_check("winding_temperature", thermal.get("winding_temperature_C", math.nan),
                         thermal.get("max_winding_temperature_C"), "degC",
                         missing="not checked: " + thermal.get("network", "thermal data unknown")))
    if tracking_limit_deg is not None:
        checks.append(_check("tracking_error", duty.max_tracking_error_deg, tracking_limit_deg, "deg"))
    checks.append(Check("controller_limits", float(duty.voltage_limited_samples + duty.current_limited_samples), 0.0,
                        "samples", duty.voltage_limited_samples + duty.current_limited_samples == 0,
                        f"{duty.voltage_limited_samples} voltage-limited, {duty.current_limited_samples} "
                        "current-limited controller samples in the run"))
    # inertia ratio (reported)
    jm = ratings.rotor_inertia
    m["rotor_inertia_kg_m2"] = jm
    m["j_red_max_kg_m2"] = j_red_max
    m["inertia_ratio"] = (j_red_max / (gear_ratio**2 * jm)) if (j_red_max is not None and jm) else None
    # curves for the figure: from standstill to beyond the cycle's top speed and the no-load speed
    v_min = m["min_dc_bus_voltage_V"]
    no_load = v_min / math.sqrt(3.0) / (motor.pole_pairs * motor.flux_linkage)  # back-EMF = available voltage
    top = 1.05 * max(m["peak_speed_rpm"] * RPM, no_load)
    ws = np.linspace(0.0, top, envelope_samples)
    curves = {"speed_rpm": ws / RPM, "voltage_limit_motoring_Nm": voltage_limited_torque(ws, v_min, motor, True),
              "voltage_limit_braking_Nm": voltage_limited_torque(ws, v_min, motor, False), "v_dc_V": v_min}
    if ratings.peak_torque is not None:
        curves["peak_torque_Nm"] = np.full_like(ws, ratings.peak_torque)
    s1c = ratings.s1_torque(ws)
    if s1c is not None:
        curves["s1_Nm"] = s1c
    points = {"speed_rpm": np.abs(w) / RPM, "torque_Nm": np.abs(tau), "motoring": motoring,
              "rms_speed_rpm": m["rms_speed_rpm"], "rms_torque_Nm": m["rms_torque_Nm"]}
    return SizingReport(m, thermal, checks, curves, points)
