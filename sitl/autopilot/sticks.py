"""The sticks as the manual modes read them, from a joystick or an RC transmitter (PX4's conventions).

MAVLink's MANUAL_CONTROL (the joystick) carries ``x`` (pitch stick, forward positive), ``y`` (roll stick,
right positive) and ``r`` (yaw stick) in [-1000, 1000] and ``z`` (throttle) in [0, 1000], centred at 500 in
the modes that hold altitude; QGroundControl's joystick and virtual joystick and MAVSDK's
``manual_control`` send exactly that. A stick within ``MPC_HOLD_DZ`` of its centre counts as centred;
outside it the deflection is rescaled to start from zero, so that there is no step at the dead zone.

RC_CHANNELS_OVERRIDE (MAVProxy's ``rc``, DroneKit's ``channels.overrides``) is the RC transmitter: the
channels ``RC_MAP_ROLL``, ``_PITCH``, ``_YAW`` and ``_THROTTLE`` name are read as pulse widths of a
calibrated transmitter, 1000-2000 µs with the centre at 1500 (throttle 1000 at the bottom), a higher pulse
being the stick forward, right or up, and become the same axes. ``COM_RC_IN_MODE`` chooses the sources
as PX4 does: 0 RC only, 1 joystick only (PX4 SITL's default), 2 and 3 both (the latest input wins), 4
neither. Either source's silence for ``COM_RC_LOSS_T`` is the manual-control loss (``NAV_RCL_ACT``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from sitl.autopilot.commander import AutopilotParams

STICK_FULL = 1000.0
JOYSTICK, RC = "joystick", "RC"
SOURCES = {0: (RC,), 1: (JOYSTICK,), 2: (RC, JOYSTICK), 3: (RC, JOYSTICK), 4: ()}
"""The stick sources each ``COM_RC_IN_MODE`` takes."""
RC_CHANNELS_MAX = 18
PULSE_MIN_US, PULSE_CENTRE_US, PULSE_MAX_US = 1000.0, 1500.0, 2000.0
UINT16_MAX = 65535


def source_refused(source: str, rc_in_mode: int) -> str:
    """Why sticks from ``source`` (JOYSTICK or RC) are not taken under ``COM_RC_IN_MODE`` ("" when they are)."""
    if source in SOURCES.get(rc_in_mode, ()):
        return ""
    return f"COM_RC_IN_MODE {rc_in_mode} takes no {source} input"


def override_channels(msg) -> list[int]:
    """The pulse widths an RC_CHANNELS_OVERRIDE sets, by channel (index 0 is channel 1); 0 where the message
    leaves a channel as it was (MAVLink: UINT16_MAX for channels 1-8, 0 or UINT16_MAX for 9-18; a
    release, 0 for 1-8 or UINT16_MAX - 1 for 9-18, also leaves it: there is no radio to give it back to)."""
    values = [getattr(msg, f"chan{i}_raw", 0) for i in range(1, RC_CHANNELS_MAX + 1)]
    return [0 if v in (0, UINT16_MAX, UINT16_MAX - 1) else int(v) for v in values]


def rc_axes(pulses: list[int], p: AutopilotParams) -> tuple[tuple[float, float, float, float] | None, str]:
    """MANUAL_CONTROL's (x, y, z, r) from the transmitter's channel pulses [µs] by ``RC_MAP_*``, or None and
    why not (a stick not mapped, or its channel never set)."""
    mapping = {"pitch": p.rc_map_pitch, "roll": p.rc_map_roll, "throttle": p.rc_map_throttle, "yaw": p.rc_map_yaw}
    values = {}
    for stick, channel in mapping.items():
        if not 1 <= channel <= RC_CHANNELS_MAX:
            return None, f"RC_MAP_{stick.upper()} not set"
        pulse = pulses[channel - 1]
        if pulse == 0:
            return None, f"RC channel {channel} ({stick}) not received"
        values[stick] = min(max(float(pulse), PULSE_MIN_US), PULSE_MAX_US)
    half = (PULSE_MAX_US - PULSE_MIN_US) / 2.0
    x, y, r = ((values[k] - PULSE_CENTRE_US) / half * STICK_FULL for k in ("pitch", "roll", "yaw"))
    z = (values["throttle"] - PULSE_MIN_US) / (PULSE_MAX_US - PULSE_MIN_US) * STICK_FULL
    return (x, y, z, r), ""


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
        self.rc_pulses = [0] * RC_CHANNELS_MAX
        """The transmitter's channels as RC_CHANNELS_OVERRIDE last set them [µs] (0: never set)."""
        self.rc_received_s: float | None = None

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

    def take_rc(self, msg, now_s: float) -> tuple[float, float, float, float] | None | str:
        """An RC_CHANNELS_OVERRIDE: its channels are kept (RC_CHANNELS reports them) and, when every mapped
        stick has a pulse, the MANUAL_CONTROL axes they make are returned; otherwise why not."""
        for i, pulse in enumerate(override_channels(msg)):
            if pulse:
                self.rc_pulses[i] = pulse
        self.rc_received_s = now_s
        axes, why = rc_axes(self.rc_pulses, self.params)
        return axes if axes is not None else why

    def rc_live(self, now_s: float) -> bool:
        """RC channels arrived less than ``COM_RC_LOSS_T`` ago."""
        return self.rc_received_s is not None and now_s - self.rc_received_s < self.params.rc_loss_s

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
