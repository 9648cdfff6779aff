"""Flight modes (PX4 numbering), landed states and mission states, shared by the autopilot and its failsafes."""

from __future__ import annotations

from enum import Enum, IntEnum


class Mode(Enum):
    """Flight modes, with their PX4 (main, sub) custom-mode numbers."""

    ALTITUDE = (2, 0)
    POSITION = (3, 0)
    ORBIT = (3, 1)
    """PX4's PX4_CUSTOM_SUB_MODE_POSCTL_ORBIT: the sub mode QGroundControl's mode table decodes as Orbit."""
    TAKEOFF = (4, 2)
    HOLD = (4, 3)
    MISSION = (4, 4)
    RTL = (4, 5)
    LAND = (4, 6)
    FOLLOW = (4, 8)
    """PX4's PX4_CUSTOM_SUB_MODE_AUTO_FOLLOW_TARGET (MAVSDK's ``follow_me``, QGroundControl's Follow Me)."""
    OFFBOARD = (6, 0)

    @property
    def custom_mode(self) -> int:
        """PX4 ``custom_mode`` of the heartbeat: ``(main << 16) | (sub << 24)``."""
        main, sub = self.value
        return (main << 16) | (sub << 24)

    @classmethod
    def from_px4(cls, main: int, sub: int) -> Mode | None:
        """The mode for a DO_SET_MODE / SET_MODE (main, sub) pair.

        The sub mode matters for main mode 4 (AUTO) and for Position's Orbit (3, 1); any other sub mode of
        Position (PX4's "simple" and slow variants) is Position.
        """
        for mode in cls:
            m, s = mode.value
            if m == main and (m not in (3, 4) or s == sub):
                return mode
        return cls.POSITION if main == 3 else None

    @staticmethod
    def split_custom_mode(custom_mode: int) -> tuple[int, int]:
        """PX4's (main, sub) mode of a HEARTBEAT / SET_MODE ``custom_mode``."""
        return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF

    @classmethod
    def from_custom_mode(cls, custom_mode: int) -> Mode | None:
        """The mode of a HEARTBEAT / SET_MODE ``custom_mode`` (PX4 encoding)."""
        return cls.from_px4(*cls.split_custom_mode(custom_mode))


NAV_STATES = {Mode.ALTITUDE: 1, Mode.POSITION: 2, Mode.MISSION: 3, Mode.HOLD: 4, Mode.RTL: 5, Mode.OFFBOARD: 14,
              Mode.TAKEOFF: 17, Mode.LAND: 18, Mode.FOLLOW: 19, Mode.ORBIT: 21}
"""PX4's ``vehicle_status.nav_state`` of each mode (NAVIGATION_STATE_*), as a PX4 flight log records it."""


def nav_state(mode: Mode | None) -> int:
    """The ``nav_state`` a PX4 log records for ``mode`` (0, MANUAL, for none)."""
    return NAV_STATES.get(mode, 0)


def mode_name(custom_mode: int) -> str:
    """The PX4 mode name of a heartbeat's ``custom_mode`` (e.g. ``OFFBOARD``), or ``main/sub`` for one this
    vehicle does not have."""
    mode = Mode.from_custom_mode(custom_mode)
    if mode is not None:
        return mode.name
    main, sub = Mode.split_custom_mode(custom_mode)
    return f"{main}/{sub}"


class LandedState(IntEnum):
    """MAV_LANDED_STATE."""

    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class MissionState(IntEnum):
    """MISSION_STATE of MISSION_CURRENT."""

    NO_MISSION = 1
    NOT_STARTED = 2
    ACTIVE = 3
    PAUSED = 4
    COMPLETE = 5
