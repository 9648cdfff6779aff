"""The checks an ARM command must pass, as PX4's commander runs them before it arms.

One place for every reason to refuse arming, so that the ARM command, the Takeoff mode (which arms
later, when asked) and SYS_STATUS's pre-arm health bit give the same answer.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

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
    if ap.vehicle.crashed:
        return "vehicle crashed"
    if not ap.vehicle.landed:
        return "not on the ground"
    mode = ap.mode if mode is None else mode
    if mode not in ARMABLE_MODES:
        return f"not in mode {mode.name}"
    return ""
