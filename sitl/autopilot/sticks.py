"""MANUAL_CONTROL sticks as the manual modes read them (PX4's conventions for its joystick input).

MAVLink's MANUAL_CONTROL carries ``x`` (pitch stick, forward positive), ``y`` (roll stick, right
positive) and ``r`` (yaw stick) in [-1000, 1000] and ``z`` (throttle) in [0, 1000], centred at 500 in
the modes that hold altitude; QGroundControl's joystick and virtual joystick and MAVSDK's
``manual_control`` send exactly that. A stick within ``MPC_HOLD_DZ`` of its centre counts as centred;
outside it the deflection is rescaled to start from zero, so that there is no step at the dead zone.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from sitl.autopilot.commander import AutopilotParams

STICK_FULL = 1000.0


def _dead_zone(value: float, zone: float) -> float:
    if abs(value) <= zone:
        return 0.0
    return math.copysign((abs(value) - zone) / (1.0 - zone), value)


class StickInput:
    """The latest sticks, normalised to [-1, 1] (throttle to [0, 1]), and when they arrived (sim time)."""

    def __init__(self, params: AutopilotParams) -> None:
        self.params = params
        self.pitch = self.roll = self.yaw = 0.0
        self.throttle = 0.5
        self.received_s: float | None = None

    def take(self, x: float, y: float, z: float, r: float, now_s: float) -> str:
        """A MANUAL_CONTROL's axes; returns why it is refused ("" when taken). Non-finite or out of range
        axes are refused whole (a stick never jumps to a value the pilot did not give)."""
        values = (x, y, z, r)
        if not all(math.isfinite(v) for v in values):
            return "manual control axis not finite"
        if max(abs(x), abs(y), abs(r)) > STICK_FULL or not -STICK_FULL <= z <= STICK_FULL:
            return "manual control axis out of range"
        self.pitch, self.roll, self.yaw = x / STICK_FULL, y / STICK_FULL, r / STICK_FULL
        self.throttle = min(max(z / STICK_FULL, 0.0), 1.0)
        self.received_s = now_s
        return ""

    @property
    def seen(self) -> bool:
        return self.received_s is not None

    def live(self, now_s: float) -> bool:
        """Sticks arrived less than ``COM_RC_LOSS_T`` ago."""
        return self.received_s is not None and now_s - self.received_s < self.params.rc_loss_s

    def horizontal(self, p: AutopilotParams) -> tuple[float, float]:
        """Forward and right speed [m/s] the pitch and roll sticks ask for (Position mode)."""
        return (_dead_zone(self.pitch, p.stick_dead_zone) * p.manual_speed_m_s,
                _dead_zone(self.roll, p.stick_dead_zone) * p.manual_speed_m_s)

    def tilt(self, p: AutopilotParams) -> tuple[float, float]:
        """Pitch and roll angles [rad] the sticks ask for (Altitude mode): forward stick is nose down."""
        return (-_dead_zone(self.pitch, p.stick_dead_zone) * p.manual_tilt_max_rad,
                _dead_zone(self.roll, p.stick_dead_zone) * p.manual_tilt_max_rad)

    def climb_rate_m_s(self, p: AutopilotParams) -> float:
        """Climb rate [m/s, up positive] of the throttle stick about its centre."""
        stick = _dead_zone(2.0 * self.throttle - 1.0, p.stick_dead_zone)
        return stick * (p.climb_speed_m_s if stick > 0 else p.descent_speed_m_s)

    def yaw_rate_rad_s(self, p: AutopilotParams) -> float:
        return _dead_zone(self.yaw, p.stick_dead_zone) * p.manual_yaw_rate_rad_s
