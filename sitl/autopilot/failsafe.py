"""Failsafes, checked once per control tick on sim time (so they act the same at any speed-up).

- **GCS link loss** (PX4's ``NAV_DLL_ACT`` / ``COM_DL_LOSS_T``): once a ground station (a heartbeat of
  MAV_TYPE_GCS) has been heard, ``COM_DL_LOSS_T`` s without one while flying triggers the action (off by
  default, as in PX4); 1 holds, then lands after ``BIC_DLL_LAND_T`` more seconds; a vehicle already
  returning or landing carries on. A heartbeat coming back is announced and hands control back: the vehicle stays
  where the failsafe put it and takes commands. The timeout is sim time: a client heartbeating at 1 Hz
  of wall time looks lost above a speed-up of ``COM_DL_LOSS_T`` (10x by default).
- **Geofence**: leaving the uploaded fence (:mod:`sitl.autopilot.geofence`: inclusion and exclusion
  polygons and circles) or the cylinder of ``GF_MAX_HOR_DIST`` from home and ``GF_MAX_VER_DIST`` above
  it (0 turns a limit off) triggers ``GF_ACTION`` (default 3, RTL, below the fence's ceiling).
- **RC loss** (``NAV_RCL_ACT`` / ``COM_RC_LOSS_T``): once MANUAL_CONTROL sticks have been seen, sticks
  older than ``COM_RC_LOSS_T`` while flying in Position or Altitude mode trigger the action (default 2,
  RTL; 1 hold, 3 land, 0 off). Other modes do not use the sticks, so their loss does not matter there
  (PX4's ``COM_RCL_EXCEPT`` for Mission, Hold and Offboard). The timeout is sim time.
- **Battery** (PX4's ``BAT_LOW_THR``, ``BAT_CRIT_THR``, ``BAT_EMERGEN_THR``, ``COM_LOW_BAT_ACT``): the
  remaining charge the power module counts (:attr:`~sitl.sim.vehicle.Vehicle.battery_remaining`)
  falling to the low threshold warns; to the critical one acts (0 warns, 2 lands, 3 returns); to the
  emergency one lands (0 warns). Each level is announced once, at the tick it is reached.
- **Sensor and actuator health** (:mod:`sitl.model.failures`): a sensor the monitor judges unhealthy from
  what it delivers (no data, values its innovation gate refuses, values stuck), or an actuator whose
  telemetry reports it failed, is announced, and while flying the vehicle lands (PX4 lands or descends
  when it loses its position, height or attitude estimate). Its recovery is announced too; the vehicle
  keeps landing.
- **Estimator health**: :class:`~sitl.sim.vehicle.Vehicle` replaces a non-finite or absurd estimate by dead
  reckoning from the last good one (no truth used); the vehicle then lands.
- **Crash** (hard or tilted touchdown, divergence, from :mod:`sitl.model.dynamics`): announced, motors off.

Offboard setpoint loss is part of Offboard mode itself (:mod:`sitl.autopilot.flight_modes`). The
failsafes change the flight through :meth:`~sitl.autopilot.commander.Autopilot.request_mode` (a mode and
the reason, announced) and, for a crash, a forced disarm; announcements without an action go out as
they are.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from sitl.contract.failure_units import unit_names
from sitl.contract.layout import PITCH, ROLL, X, Y, Z
from sitl.contract.modes import Mode

if TYPE_CHECKING:
    from sitl.autopilot.commander import Autopilot

DLL_OFF, DLL_HOLD_THEN_LAND, DLL_RTL, DLL_LAND = 0, 1, 2, 3
RCL_OFF, RCL_HOLD, RCL_RTL, RCL_LAND = 0, 1, 2, 3
GF_NONE, GF_HOLD, GF_RTL, GF_TERMINATE, GF_LAND = 0, 2, 3, 4, 5  # 1 (and anything else): warn only
BAT_WARN, BAT_LAND, BAT_RTL = 0, 2, 3  # COM_LOW_BAT_ACT (1: warn)
BATTERY_OK, BATTERY_LOW, BATTERY_CRITICAL, BATTERY_EMERGENCY = range(4)
BATTERY_DRAIN_MARGIN = 3.0
"""How much faster than now the charge may drain within a block of ticks (so that a level is met at its tick)."""
SEVERITY_CRITICAL, SEVERITY_WARNING, SEVERITY_NOTICE = 2, 4, 5
FENCE_CEILING_MARGIN_M = 1.0


class Failsafes:
    """The failsafe monitor of one :class:`~sitl.autopilot.commander.Autopilot` (its ``params`` hold the settings)."""

    def __init__(self, autopilot: Autopilot) -> None:
        self.autopilot = autopilot
        self.gcs_heard_s: float | None = None
        self.link_lost_at_s: float | None = None
        self._link_landing = False
        self._outside_fence = False
        self._estimator_faults_seen = 0
        self._crash_reported = False
        self._sticks_lost = False
        self._unhealthy = 0
        self.battery_level = BATTERY_OK
        """The lowest battery level reached (BATTERY_OK .. BATTERY_EMERGENCY): announced once each."""

    def gcs_heartbeat(self) -> None:
        """A ground station's heartbeat arrived (the MAVLink server calls this)."""
        ap = self.autopilot
        self.gcs_heard_s = ap.t_s
        if self.link_lost_at_s is not None:
            self.link_lost_at_s = None
            self._link_landing = False
            ap.announce("GCS link regained", SEVERITY_NOTICE)

    def sticks_received(self) -> None:
        """A valid MANUAL_CONTROL arrived (the autopilot calls this)."""
        if self._sticks_lost:
            self._sticks_lost = False
            self.autopilot.announce("Manual control regained", SEVERITY_NOTICE)

    def check(self) -> None:
        """Run every failsafe once (after the tick's mode logic)."""
        self._crash()
        self._estimator()
        self._health()
        self._battery()
        self._link()
        self._sticks()
        self._fence()

    def quiet_until(self, t_s: float) -> bool:
        """Would :meth:`check` do nothing at every tick up to one ending at ``t_s``, whatever the vehicle does
        meanwhile? (A crash and an estimator fault end a block of ticks where they happen.) The timeouts are
        monotonic in time, so asking at ``t_s`` answers for every tick before it."""
        return not (self._link_due(t_s) or self._sticks_due(t_s) or self._fence_on() or self._battery_due(t_s))

    def _health(self) -> None:
        ap = self.autopilot
        unhealthy = ap.vehicle.unhealthy_units
        if unhealthy == self._unhealthy:
            return
        failed, recovered = unhealthy & ~self._unhealthy, self._unhealthy & ~unhealthy
        self._unhealthy = unhealthy
        for name in unit_names(recovered):
            ap.announce(f"{name} healthy again", SEVERITY_NOTICE)
        names = unit_names(failed)
        if not names:
            return
        what = ", ".join(names)
        if self._flying() and ap.mode is not Mode.LAND:
            ap.request_mode(Mode.LAND, f"Failsafe: {what} unhealthy, landing", SEVERITY_CRITICAL)
        else:
            ap.announce(f"{what} unhealthy", SEVERITY_CRITICAL)

    def _battery_thresholds(self) -> tuple[float, float, float]:
        p = self.autopilot.params
        return p.battery_low, p.battery_critical, p.battery_emergency

    def battery_level_at(self, remaining: float) -> int:
        """The battery level (BATTERY_OK .. BATTERY_EMERGENCY) at ``remaining`` (0..1) of charge, by BAT_*_THR."""
        low, critical, emergency = self._battery_thresholds()
        return (BATTERY_EMERGENCY if remaining <= emergency else BATTERY_CRITICAL if remaining <= critical
                else BATTERY_LOW if remaining <= low else BATTERY_OK)

    def _battery_due(self, t_s: float) -> bool:
        """Might the charge reach the next level by ``t_s``, draining BATTERY_DRAIN_MARGIN times as fast as now?"""
        v = self.autopilot.vehicle
        if self.battery_level == BATTERY_EMERGENCY or not v.config.battery_flown.enabled:
            return False
        remaining = v.battery_remaining
        if self.battery_level_at(remaining) > self.battery_level:
            return True
        rate = BATTERY_DRAIN_MARGIN * v.battery_current_a / 3.6 / v.config.battery.capacity_mah  # per second
        nxt = self._battery_thresholds()[self.battery_level]  # the threshold of the next level down
        return remaining - rate * max(t_s - self.autopilot.t_s, 0.0) <= nxt

    def _battery(self) -> None:
        ap, p = self.autopilot, self.autopilot.params
        level = self.battery_level_at(ap.vehicle.battery_remaining)
        if level <= self.battery_level:
            return
        self.battery_level = level
        percent = round(100 * ap.vehicle.battery_remaining)
        flying = self._flying()
        if level == BATTERY_LOW:
            ap.announce(f"Low battery level ({percent} %): return advised", SEVERITY_WARNING)
        elif level == BATTERY_CRITICAL and flying and p.low_battery_action == BAT_RTL and ap.mode not in (
                Mode.RTL, Mode.LAND):
            ap.request_mode(Mode.RTL, f"Failsafe: critical battery level ({percent} %), returning", SEVERITY_CRITICAL,
                            ceiling_m=self.ceiling_m())
        elif (level == BATTERY_CRITICAL and flying and p.low_battery_action == BAT_LAND
              or level == BATTERY_EMERGENCY and flying and p.low_battery_action in (BAT_LAND, BAT_RTL)) \
                and ap.mode is not Mode.LAND:
            ap.request_mode(Mode.LAND, f"Failsafe: {'critical' if level == BATTERY_CRITICAL else 'emergency'} "
                            f"battery level ({percent} %), landing", SEVERITY_CRITICAL)
        else:
            ap.announce(f"{'Critical' if level == BATTERY_CRITICAL else 'Emergency'} battery level ({percent} %)",
                        SEVERITY_CRITICAL)

    def _flying(self) -> bool:
        return self.autopilot.flying()

    def _sticks_due(self, now: float) -> bool:
        ap, p = self.autopilot, self.autopilot.params
        return not (self._sticks_lost or not ap.sticks.seen or ap.sticks.live(now) or p.rc_loss_action == RCL_OFF
                    or ap.mode not in (Mode.POSITION, Mode.ALTITUDE) or not self._flying())

    def _sticks(self) -> None:
        ap, p = self.autopilot, self.autopilot.params
        if not self._sticks_due(ap.t_s):
            return
        self._sticks_lost = True
        if p.rc_loss_action == RCL_HOLD:
            ap.request_mode(Mode.HOLD, "Failsafe: manual control lost, holding", SEVERITY_CRITICAL)
        elif p.rc_loss_action == RCL_LAND:
            ap.request_mode(Mode.LAND, "Failsafe: manual control lost, landing", SEVERITY_CRITICAL)
        else:
            ap.request_mode(Mode.RTL, "Failsafe: manual control lost, returning", SEVERITY_CRITICAL,
                            ceiling_m=self.ceiling_m())

    def _crash(self) -> None:
        ap = self.autopilot
        if ap.vehicle.crashed and not self._crash_reported:
            self._crash_reported = True
            altitude = -ap.vehicle.x[Z]
            tilt = math.degrees(max(abs(ap.vehicle.x[ROLL]), abs(ap.vehicle.x[PITCH])))
            ap.announce(f"CRASH detected at {altitude:.1f} m, tilt {tilt:.0f} deg: motors off", SEVERITY_CRITICAL)
            if ap.armed:
                ap.disarm(force=True, reason="crash")

    def _estimator(self) -> None:
        ap = self.autopilot
        faults = ap.vehicle.estimator_faults
        if faults == self._estimator_faults_seen:
            return
        self._estimator_faults_seen = faults
        if self._flying():
            ap.request_mode(Mode.LAND, "Estimator fault: dead reckoning, landing", SEVERITY_CRITICAL)
        else:
            ap.announce("Estimator fault: estimate reset", SEVERITY_WARNING)

    def _link_due(self, now: float) -> bool:
        """Would the link-loss failsafe act (trigger, or land after holding) at ``now``?"""
        p = self.autopilot.params
        if p.gcs_loss_action == DLL_OFF or self.gcs_heard_s is None or not self._flying():
            return False
        if self.link_lost_at_s is None:
            return now - self.gcs_heard_s >= p.gcs_loss_s
        return (p.gcs_loss_action == DLL_HOLD_THEN_LAND and not self._link_landing
                and now - self.link_lost_at_s >= p.gcs_loss_land_s)

    def _link(self) -> None:
        ap, p = self.autopilot, self.autopilot.params
        now = ap.t_s
        if not self._link_due(now):
            return
        if self.link_lost_at_s is None:
            self.link_lost_at_s = now
            if ap.mode in (Mode.RTL, Mode.LAND):  # already doing what a failsafe would end with
                self._link_landing = True
                ap.announce(f"Failsafe: GCS link lost, continuing {ap.mode.name}", SEVERITY_CRITICAL)
            elif p.gcs_loss_action == DLL_RTL:
                ap.request_mode(Mode.RTL, "Failsafe: GCS link lost, returning", SEVERITY_CRITICAL)
            elif p.gcs_loss_action == DLL_LAND:
                ap.request_mode(Mode.LAND, "Failsafe: GCS link lost, landing", SEVERITY_CRITICAL)
            else:
                ap.request_mode(Mode.HOLD, "Failsafe: GCS link lost, holding", SEVERITY_CRITICAL)
        else:
            self._link_landing = True
            ap.request_mode(Mode.LAND, "Failsafe: GCS link still lost, landing", SEVERITY_CRITICAL)

    def _fence_on(self) -> bool:
        ap, p = self.autopilot, self.autopilot.params
        return p.fence_action != GF_NONE and bool(p.fence_max_radius_m > 0 or p.fence_max_altitude_m > 0
                                                  or ap.geofence)

    def _fence(self) -> None:
        ap, p = self.autopilot, self.autopilot.params
        if not self._fence_on():
            return
        north, east, down = ap.vehicle.estimate[X], ap.vehicle.estimate[Y], ap.vehicle.estimate[Z]
        from_home = math.hypot(north - ap.home_ned[0], east - ap.home_ned[1])
        too_far = p.fence_max_radius_m > 0 and from_home > p.fence_max_radius_m
        too_high = p.fence_max_altitude_m > 0 and -down > p.fence_max_altitude_m
        zone = ap.geofence.breach(north, east) if ap.geofence else ""
        outside = (too_far or too_high or bool(zone)) and self._flying()
        if outside and not self._outside_fence:
            what = (f"{from_home:.1f} m from home" if too_far else f"{-down:.1f} m high" if too_high else zone)
            if p.fence_action == GF_RTL and ap.mode is not Mode.RTL:
                ap.request_mode(Mode.RTL, f"Geofence breached ({what}): returning", SEVERITY_CRITICAL,
                                ceiling_m=self.ceiling_m())
            elif p.fence_action in (GF_TERMINATE, GF_LAND) and ap.mode is not Mode.LAND:  # no flight termination here
                ap.request_mode(Mode.LAND, f"Geofence breached ({what}): landing", SEVERITY_CRITICAL)
            elif p.fence_action == GF_HOLD:
                ap.request_mode(Mode.HOLD, f"Geofence breached ({what}): holding", SEVERITY_CRITICAL)
            else:
                ap.announce(f"Geofence breached ({what})", SEVERITY_WARNING)
        self._outside_fence = outside

    def ceiling_m(self) -> float | None:
        """Highest altitude an RTL may climb to inside the fence, or None without a ceiling."""
        p = self.autopilot.params
        return p.fence_max_altitude_m - FENCE_CEILING_MARGIN_M if p.fence_max_altitude_m > 0 else None
