"""The ground station's side of client-paced lockstep (the vehicle's side and the protocol:
:mod:`sitl.link.pacing`).

A :class:`Pacer` grants the vehicle one period of sim time at a time and learns, from the vehicle's
TIMESYNC answer, when that period has been run and everything it produced has been sent. Decisions are
taken only then, on a complete picture of the vehicle's time so far, and everything they send reaches
the vehicle before the next grant: so the flight is the same whatever the machine's load. The session
(:class:`gcs_tools.client.session.VehicleSession`) drives it.
"""

from __future__ import annotations

from pymavlink.dialects.v20 import common as mavlink

from gcs_tools.client.link import GcsLink

NO_CONTROLS = [0.0] * 16


class Pacer:
    """Grants and their answers on one link.

    Parameters
    ----------
    link : GcsLink
    period_s : float
        Sim time granted at a time (the setpoint period of a flight).
    """

    def __init__(self, link: GcsLink, period_s: float) -> None:
        if not period_s > 0:
            raise ValueError(f"the pacing period must be > 0 s, got {period_s!r}")
        self.link = link
        self.period_s = period_s
        self.granted_s = 0.0
        self.vehicle_s: float | None = None
        """The vehicle's clock when it last answered (None until the first answer)."""
        self.at_grant = False
        """The vehicle has run up to the latest grant and waits for the next one."""
        self.fresh = False
        """Nothing but grants has been sent since the latest answer: what is known of the vehicle is all it
        produced up to its clock, and a decision taken on it is the same on every run."""

    def _send(self, until_s: float, flags: int) -> bool:
        return self.link.send(mavlink.MAVLink_hil_actuator_controls_message(round(until_s * 1e6), NO_CONTROLS, 0,
                                                                            flags))

    def probe(self) -> bool:
        """A grant of 0: attaches us as the pacer of a paced vehicle, which answers with its clock."""
        self.granted_s = 0.0
        return self._send(0.0, mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP)

    def grant_next(self) -> None:
        """Allow one more period after the vehicle's clock."""
        self.granted_s = self.vehicle_s + self.period_s
        self.at_grant = self.fresh = False
        self._send(self.granted_s, mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP)

    def release(self) -> None:
        """Let the vehicle go (it waits for its next pacer if disarmed, runs free otherwise)."""
        self._send(self.vehicle_s or 0.0, 0)

    def acted(self) -> None:
        """Something other than a grant went to the vehicle: the picture is no longer complete."""
        self.fresh = False

    def answer(self, msg) -> bool:
        """Take a TIMESYNC from the vehicle: True if it answers our latest grant."""
        if msg.ts1 != round(self.granted_s * 1e9):
            return False
        self.vehicle_s = msg.tc1 / 1e9
        self.at_grant = self.fresh = True
        return True
