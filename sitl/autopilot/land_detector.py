"""The landed state and the auto-disarm timers, as PX4's land detector and commander keep them.

:class:`LandDetector` turns the vehicle's ground-contact flag and the estimated altitude into MAVLink's
landed state (on the ground, taking off, in the air, landing: the modes set the two transitional states
themselves) and says when a vehicle that is armed on the ground should disarm itself: ``COM_DISARM_LAND``
after a touchdown, ``COM_DISARM_PRFLT`` after arming without a takeoff. All times are the vehicle's sim
time [s].
"""

from __future__ import annotations

from dataclasses import dataclass

from sitl.contract.modes import LandedState

AIRBORNE_ALTITUDE_M = 0.3
"""Above this altitude (estimated) a vehicle that left the ground counts as in the air."""


@dataclass
class FlightRecord:
    """One flight, from arming to disarming, on the vehicle's clock [s since boot] (PX4's FLIGHT_INFORMATION)."""

    number: int = 0
    """Flights since boot, this one included (PX4's flight UUID counts flights too); 0 before the first."""
    armed_s: float | None = None
    takeoff_s: float | None = None
    landing_s: float | None = None


class LandDetector:
    """The landed state of one vehicle and when it last touched down or armed.

    Parameters
    ----------
    params : AutopilotParams
        Read at every check (a PARAM_SET takes effect at once): ``disarm_land_s`` (COM_DISARM_LAND), the
        time on the ground after a touchdown before the vehicle disarms, and ``disarm_preflight_s``
        (COM_DISARM_PRFLT), the time armed on the ground without a takeoff.
    """

    def __init__(self, params) -> None:
        self.params = params
        self.state = LandedState.ON_GROUND
        self.touchdown_s: float | None = None
        """When the vehicle last touched down, while it has not disarmed or left since."""
        self.armed_at_s: float | None = None
        """When the vehicle armed, while it is armed."""
        self.flight = FlightRecord()
        """The current (or last) flight's arming, takeoff and landing times, as FLIGHT_INFORMATION reports them."""

    def armed(self, t_s: float) -> None:
        self.armed_at_s = t_s
        self.flight = FlightRecord(self.flight.number + 1, t_s)

    def disarmed(self) -> None:
        self.armed_at_s = None
        self.touchdown_s = None

    def update(self, on_ground: bool, altitude_m: float, t_s: float) -> bool:
        """Follow the vehicle's ground contact and estimated ``altitude_m``; True at a touchdown."""
        if on_ground and self.state in (LandedState.IN_AIR, LandedState.LANDING):
            self.state = LandedState.ON_GROUND
            self.touchdown_s = self.flight.landing_s = t_s
            return True
        if not on_ground and self.state in (LandedState.ON_GROUND, LandedState.TAKEOFF) \
                and altitude_m > AIRBORNE_ALTITUDE_M:
            self.state = LandedState.IN_AIR
            self.touchdown_s = None
            if self.flight.takeoff_s is None:
                self.flight.takeoff_s = t_s
        return False

    def quiet(self, on_ground: bool) -> bool:
        """The state changes only with the ground-contact flag (which ends a block of ticks), unless the vehicle
        may be taking off: then the altitude decides, tick by tick."""
        return on_ground or self.state not in (LandedState.ON_GROUND, LandedState.TAKEOFF)

    def disarm_due(self, armed: bool, now_s: float) -> str:
        """Why the vehicle, if ``armed``, disarms itself at ``now_s`` ("landed", "no takeoff"), or "" if it
        does not."""
        if not armed:
            return ""
        if self.touchdown_s is not None and now_s - self.touchdown_s >= self.params.disarm_land_s:
            return "landed"
        if self.state is LandedState.ON_GROUND and self.touchdown_s is None \
                and self.armed_at_s is not None and now_s - self.armed_at_s >= self.params.disarm_preflight_s:
            return "no takeoff"
        return ""
