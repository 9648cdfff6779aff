"""Telemetry on Eclipse Zenoh, for any number of subscribers on this machine or others.

Key space (``<sysid>`` is the MAVLink system id)::

    bicopter/<sysid>/truth       float64 LE [t_s, x(12)]             the simulator's true state (NED)
    bicopter/<sysid>/estimate    float64 LE [t_s, x(12)]             what the control law used
    bicopter/<sysid>/reference   float64 LE [t_s, x(12)]             the reference state being flown
    bicopter/<sysid>/input       float64 LE [t_s, u_cmd(4), u_app(4)] commanded and applied u1..u4 [N]
    bicopter/<sysid>/wind        float64 LE [t_s, w(3)]              the air's velocity NED [m/s] (simulated)
    bicopter/<sysid>/battery     float64 LE [t_s, V, A, mAh, 0..1]   voltage, current, charge drawn, remaining
    bicopter/<sysid>/status      JSON: t_s, mode, armed, landed_state, crashed, mission_seq, mission_state,
                                 achieved_speedup, lateness_p99_ms, lateness_max_ms (pacing of the loop)
    bicopter/<sysid>/state       queryable: JSON of all of the above
    bicopter/<sysid>/params      queryable: JSON {name: value}

States are in the order of :mod:`sitl.model.frames`. Samples are published every ``1 / rate_hz`` of sim time.
Each carries the time its state is for: the truth the instant the vehicle has reached, the estimate, the
reference and the input the start of the control period just run (one period earlier), when the sensors
were read and the law acted.
The default session is a peer that listens on ``tcp/127.0.0.1:7447 + instance`` with multicast scouting
off (no traffic leaves the machine unless a config file says so); ``--zenoh-config FILE`` replaces it
(routers, LANs).
"""

from __future__ import annotations

import json
import logging
import struct
from pathlib import Path

import numpy as np
import zenoh

from sitl.autopilot.commander import Autopilot
from sitl.autopilot.parameter_table import ParameterTable
from sitl.contract.zenoh_keys import BATTERY_FORMAT, INPUT_FORMAT, SERIES, STATE_FORMAT, WIND_FORMAT, vehicle_prefix
from sitl.link.scheduler import ticks_until
from sitl.util.faults import FaultLog

log = logging.getLogger("bicopter-sitl")






def load_config_file(path: Path) -> zenoh.Config:
    """A Zenoh JSON5 configuration file; a clear error if it cannot be read."""
    try:
        return zenoh.Config.from_file(str(path))
    except Exception as exc:  # noqa: BLE001 - zenoh raises its own ZError for every kind of bad file
        raise ValueError(f"zenoh config {path}: {exc}") from None


def decode_state(payload: bytes) -> tuple[float, np.ndarray]:
    """``(t_s, x(12))`` from a truth / estimate / reference sample."""
    values = struct.unpack(STATE_FORMAT, payload)
    return values[0], np.array(values[1:])


class ZenohTelemetry:
    """Publishes one vehicle's state and serves queries for it and its parameters."""

    def __init__(self, autopilot: Autopilot, params: ParameterTable, sysid: int, config: zenoh.Config,
                 rate_hz: float = 20.0, clock=None) -> None:
        if not rate_hz > 0:
            raise ValueError(f"zenoh rate must be > 0, got {rate_hz!r}")
        self.autopilot = autopilot
        self.params = params
        self.clock = clock
        self.prefix = vehicle_prefix(sysid)
        self.period_s = 1.0 / rate_hz
        self._next_s = 0.0
        try:
            self.session = zenoh.open(config)
        except Exception as exc:  # noqa: BLE001 - e.g. the listen port is busy
            raise OSError(f"zenoh: cannot open the session: {exc}") from None
        self._publishers = {name: self.session.declare_publisher(f"{self.prefix}/{name}")
                            for name in SERIES}
        self._snapshot = "{}"
        self.faults = FaultLog(log, "answering the zenoh query")
        """Queries whose handler raised, by queryable (answered with an error reply; see :meth:`_guarded`)."""
        self._queryables = [
            self.session.declare_queryable(f"{self.prefix}/state", self._guarded("state", self._answer_state)),
            self.session.declare_queryable(f"{self.prefix}/params", self._guarded("params", self._answer_params))]

    def rebind(self, autopilot: Autopilot, params: ParameterTable) -> None:
        """Publish another autopilot's state from now on (after an in-process reboot); the key prefix stays."""
        self.autopilot, self.params = autopilot, params
        self._next_s = 0.0

    def describe(self) -> str:
        return f"zenoh: key space {self.prefix}/** ({', '.join(self._publishers)}; state, params)"

    def _status(self) -> dict:
        ap, v = self.autopilot, self.autopilot.vehicle
        status = {"t_s": ap.t_s, "mode": ap.mode.name, "armed": ap.armed, "landed_state": ap.landed_state.name,
                  "crashed": v.crashed, "mission_seq": ap.missions.seq, "mission_state": ap.missions.state.name}
        if self.clock is not None:
            r = self.clock.report()
            status.update(achieved_speedup=r.achieved_speedup, lateness_p99_ms=r.lateness_p99_ms,
                          lateness_max_ms=r.lateness_max_ms)
        return status

    def ticks_until_due(self, limit: int) -> int:
        """Ticks to run until the first after which samples are due; at most ``limit``."""
        v = self.autopilot.vehicle
        return ticks_until(self._next_s, v.ticks, v.dt_s, limit)

    def publish(self) -> None:
        """Publish if a period of sim time has passed since the last samples."""
        ap = self.autopilot
        t = ap.t_s
        if t + 1e-9 < self._next_s:
            return
        self._next_s = max(self._next_s + self.period_s, t)
        v = ap.vehicle
        pubs = self._publishers
        pubs["truth"].put(struct.pack(STATE_FORMAT, t, *v.x))
        # What the control law used and gave is for the start of the last tick (:attr:`Vehicle.estimate_t_s`).
        t_law = v.estimate_t_s
        pubs["estimate"].put(struct.pack(STATE_FORMAT, t_law, *v.estimate))
        pubs["reference"].put(struct.pack(STATE_FORMAT, t_law, *v.reference))
        pubs["input"].put(struct.pack(INPUT_FORMAT, t_law, *v.u_commanded, *v.u_applied))
        air = v.air_velocity_ned.tolist()
        pubs["wind"].put(struct.pack(WIND_FORMAT, t, *air))
        battery = [v.battery_voltage_v, v.battery_current_a, v.battery_used_mah, v.battery_remaining]
        pubs["battery"].put(struct.pack(BATTERY_FORMAT, t, *battery))
        status = self._status()
        pubs["status"].put(json.dumps(status))
        self._snapshot = json.dumps({**status, "truth": list(v.x), "estimate": list(v.estimate),
                                     "reference": list(v.reference), "u_commanded": list(v.u_commanded),
                                     "u_applied": list(v.u_applied), "wind": air, "battery": battery})

    def _guarded(self, name: str, handler):
        """``handler`` with the same isolation as a MAVLink message (:meth:`VehicleServer.dispatch`):
        a fault is counted, logged the first time, and answered with an error reply, never raised into
        Zenoh's thread."""
        def answer(query) -> None:
            try:
                handler(query)
            except Exception as exc:  # noqa: BLE001 - the isolation boundary of a query
                self.faults.record(name, exc, query.selector)
                try:
                    query.reply_err(json.dumps({"error": f"{type(exc).__name__}: {exc}"}))
                    query.drop()  # the reply is final now, not when the traceback (which holds it) is freed
                except Exception:  # noqa: BLE001 - the querier may be gone
                    log.debug("could not send the error reply", exc_info=True)
        return answer

    def _answer_state(self, query) -> None:
        query.reply(f"{self.prefix}/state", self._snapshot)

    def _answer_params(self, query) -> None:
        query.reply(f"{self.prefix}/params", json.dumps({p.name: p.get() for p in self.params.entries}))

    def close(self) -> None:
        for item in [*self._queryables, *self._publishers.values()]:
            item.undeclare()
        self.session.close()
