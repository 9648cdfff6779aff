"""The checks an ARM command must pass, as PX4's commander runs them before it arms.

One place for every reason to refuse arming, so that the ARM command, the Takeoff mode (which arms
later, when asked) and SYS_STATUS's pre-arm health bit give the same answer. As PX4's health and arming
checks, they read what the vehicle reports whatever its arming state: the sensors run on the ground too
(:func:`sitl.sim.vehicle.motors_off_step`), so a sensor failed before take-off is unhealthy and refuses
the arming; so do a battery at or below its low threshold (``BAT_LOW_THR``) and a position the geofence
does not allow.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sitl.autopilot.failsafe import BATTERY_OK
from sitl.contract.failure_units import unit_names
from sitl.contract.layout import X, Y
from sitl.contract.modes import Mode

if TYPE_CHECKING:
    from sitl.autopilot.commander import Autopilot

ARMABLE_MODES = (Mode.HOLD, Mode.POSITION, Mode.ALTITUDE, Mode.MISSION, Mode.OFFBOARD, Mode.TAKEOFF)
"""Modes an ARM command is taken in (PX4 arms in Takeoff and Mission, and then flies them)."""


def prearm_failure(ap: Autopilot, mode: Mode | None = None) -> str:
    """Why an ARM command would fail now, or in ``mode`` ("" when it would succeed, as it does when already
    armed)."""
    if ap.armed:
        return ""
    if ap.terminated:
        return "flight terminated (reboot to clear)"
    if ap.vehicle.crashed:
        return "vehicle crashed"
    if not ap.vehicle.landed:
        return "not on the ground"
    if ap.calibration.active:
        return f"{ap.calibration.kind} calibration in progress"
    mode = ap.mode if mode is None else mode
    if mode not in ARMABLE_MODES:
        return f"not in mode {mode.name}"
    v = ap.vehicle
    unhealthy = unit_names(v.unhealthy_units)
    if unhealthy:
        return f"{', '.join(unhealthy)} unhealthy"
    if v.config.battery_flown.enabled and ap.failsafes.battery_level_at(v.battery_remaining) > BATTERY_OK:
        return f"battery low ({round(100 * v.battery_remaining)} %)"
    breach = ap.geofence.breach(float(v.x[X]), float(v.x[Y]))
    if breach:
        return breach
    return ""
