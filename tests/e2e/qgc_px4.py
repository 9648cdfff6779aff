"""What QGroundControl's PX4 plugin sends, message for message, for the tests to send the same.

Read from QGroundControl's ``src/FirmwarePlugin/PX4/PX4FirmwarePlugin.cc`` and ``src/Vehicle``: mode changes
are the SET_MODE message (``MAV_CMD_DO_SET_MODE`` is not used for PX4), keeping the armed bit of
``base_mode``; takeoff is NAV_TAKEOFF with param1 -1, NaN yaw/lat/lon and the AMSL altitude, then ARM;
"go to location" is DO_REPOSITION as COMMAND_INT (frame GLOBAL, speed -1, flag CHANGE_MODE, NaN yaw,
the vehicle's AMSL altitude); "pause" is DO_REPOSITION with every field NaN; "change altitude" is that
pause, then DO_REPOSITION with NaN yaw/lat/lon and the new AMSL altitude; orbit is DO_ORBIT as
COMMAND_INT (frame GLOBAL, NaN velocity and yaw behaviour); the joystick is MANUAL_CONTROL at 20 Hz
or more (x, y, r in [-1000, 1000], z 0..1000 with 500 centred). QGroundControl's own ids: 255/190.
"""

import math
import struct
import time

from mavclient import SYSID, Client
from pymavlink import mavutil

m = mavutil.mavlink
NAN = math.nan
PX4 = {"MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0), "ORBIT": (3, 1), "ACRO": (5, 0), "OFFBOARD": (6, 0),
       "STABILIZED": (7, 0), "TAKEOFF": (4, 2), "LOITER": (4, 3), "MISSION": (4, 4), "RTL": (4, 5), "LAND": (4, 6)}
"""QGroundControl's PX4 mode table (``src/FirmwarePlugin/PX4/PX4FirmwarePlugin.cc``, numbers from its
``px4_custom_mode.h``: PX4_CUSTOM_SUB_MODE_POSCTL_ORBIT is 1)."""


def param_number(msg) -> float:
    """A PARAM_VALUE's value as QGroundControl reads it from PX4: INT32 byte-wise in the float's bytes."""
    if msg.param_type == m.MAV_PARAM_TYPE_INT32:
        return struct.unpack("<i", struct.pack("<f", msg.param_value))[0]
    return msg.param_value


def setup_needed(values: dict[str, float]) -> list[str]:
    """The Vehicle Setup components QGroundControl's PX4 plugin would find incomplete with these parameters
    (a missing parameter is reported, as QGC's "parameters are missing" does), each rule as its
    ``setupComplete()`` states it: ``AirframeComponent.cc`` (SYS_AUTOSTART not 0), ``Sensors/SensorsComponent.cc``
    (CAL_GYRO0_ID and CAL_ACC0_ID not 0; CAL_MAG0_ID not 0 unless SYS_HAS_MAG is 0), ``PX4RadioComponent.cc``
    and ``FlightModesComponent.cc`` (COM_RC_IN_MODE 1, or RC_MAP_ROLL/PITCH/YAW/THROTTLE and a mode switch
    mapped), ``PX4BatteryComponent.cc`` (with BAT1_SOURCE 0 or 2: BAT1_V_CHARGED, BAT1_V_EMPTY, BAT1_N_CELLS
    not 0)."""
    needed = []

    def value(name):
        if name not in values:
            needed.append(f"missing {name}")
            return 0
        return values[name]

    if value("SYS_AUTOSTART") == 0:
        needed.append("Airframe")
    if value("CAL_GYRO0_ID") == 0 or value("CAL_ACC0_ID") == 0 or (
            values.get("SYS_HAS_MAG", 1) and value("CAL_MAG0_ID") == 0):
        needed.append("Sensors")
    if value("COM_RC_IN_MODE") != 1:
        if any(value(f"RC_MAP_{axis}") == 0 for axis in ("ROLL", "PITCH", "YAW", "THROTTLE")):
            needed.append("Radio")
        if value("RC_MAP_MODE_SW") == 0:
            needed.append("Flight Modes")
    if value("BAT1_SOURCE") in (0, 2) and 0 in (value("BAT1_V_CHARGED"), value("BAT1_V_EMPTY"), value("BAT1_N_CELLS")):
        needed.append("Power")
    return needed


def custom_mode(name: str) -> int:
    main, sub = PX4[name]
    return (main << 16) | (sub << 24)


class QgcClient(Client):
    """A pymavlink program speaking as QGroundControl's PX4 plugin does."""

    def __init__(self):
        super().__init__(source_system=255)
        self.conn.mav.srcComponent = 190
        self.armed_bit = 0

    def heartbeat(self, timeout=5.0):
        return self.wait("HEARTBEAT", lambda h: h.get_srcSystem() == SYSID, timeout)

    def set_flight_mode(self, name: str) -> None:
        """Vehicle::setFlightMode: base mode CUSTOM_MODE_ENABLED plus the armed bit it last saw."""
        hb = self.heartbeat()
        base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (hb.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED)
        self.conn.mav.set_mode_send(SYSID, base, custom_mode(name))

    def wait_mode(self, name: str, timeout=5.0):
        return self.wait("HEARTBEAT", lambda h: h.get_srcSystem() == SYSID and h.custom_mode == custom_mode(name),
                         timeout)

    def command_int(self, command, frame, p1, p2, p3, p4, x, y, z):
        self.conn.mav.command_int_send(SYSID, 1, frame, command, 0, 0, p1, p2, p3, p4, x, y, z)

    def guided_takeoff(self, altitude_relative_m: float, home_amsl_m: float) -> None:
        """guidedModeTakeoff: NAV_TAKEOFF, then ARM once it is ACCEPTED (_mavCommandResult)."""
        self.command(m.MAV_CMD_NAV_TAKEOFF, -1, 0, 0, NAN, NAN, NAN, home_amsl_m + altitude_relative_m)
        ack = self.ack(m.MAV_CMD_NAV_TAKEOFF)
        assert ack.result == m.MAV_RESULT_ACCEPTED, ack
        self.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        assert self.ack(m.MAV_CMD_COMPONENT_ARM_DISARM).result == m.MAV_RESULT_ACCEPTED

    def goto(self, lat_deg: float, lon_deg: float, altitude_amsl_m: float):
        """guidedModeGotoLocation with the COMMAND_INT capability."""
        self.command_int(m.MAV_CMD_DO_REPOSITION, m.MAV_FRAME_GLOBAL, -1.0, 1, 0.0, NAN, round(lat_deg * 1e7),
                         round(lon_deg * 1e7), altitude_amsl_m)
        return self.ack(m.MAV_CMD_DO_REPOSITION)

    def pause(self):
        """pauseVehicle."""
        self.command(m.MAV_CMD_DO_REPOSITION, -1.0, 1, 0.0, NAN, NAN, NAN, NAN)
        return self.ack(m.MAV_CMD_DO_REPOSITION)

    def change_altitude(self, new_amsl_m: float):
        """guidedModeChangeAltitude with pauseVehicle: the pause, then the altitude alone."""
        assert self.pause().result == m.MAV_RESULT_ACCEPTED
        self.command(m.MAV_CMD_DO_REPOSITION, -1.0, 1, 0.0, NAN, NAN, NAN, new_amsl_m)
        return self.ack(m.MAV_CMD_DO_REPOSITION)

    def orbit(self, lat_deg: float, lon_deg: float, radius_m: float, amsl_m: float):
        """Vehicle::guidedModeOrbit with the COMMAND_INT capability."""
        self.command_int(m.MAV_CMD_DO_ORBIT, m.MAV_FRAME_GLOBAL, radius_m, NAN, NAN, NAN, round(lat_deg * 1e7),
                         round(lon_deg * 1e7), amsl_m)
        return self.ack(m.MAV_CMD_DO_ORBIT)

    def sticks(self, x: float, y: float, z: float, r: float, seconds: float, rate_hz: float = 25.0) -> None:
        """The virtual joystick: MANUAL_CONTROL at ``rate_hz`` for ``seconds``, heartbeats beside it."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.conn.mav.manual_control_send(SYSID, round(x), round(y), round(z), round(r), 0)
            self.hello()
            self.conn.recv_match(blocking=True, timeout=1.0 / rate_hz)


def component_metadata_replies(client) -> tuple[dict, dict]:
    """COMPONENT_METADATA and COMPONENT_INFORMATION as QGC's ComponentInformationManager requests them, decoded
    from their frames (pymavlink's common dialect has neither: it hands them over as UNKNOWN_397/395)."""
    out = []
    for message_id, numbers, texts in ((397, ("time_boot_ms", "file_crc"), ("uri",)),
                                       (395, ("time_boot_ms", "general_metadata_file_crc",
                                              "peripherals_metadata_file_crc"),
                                        ("general_metadata_uri", "peripherals_metadata_uri"))):
        client.command(m.MAV_CMD_REQUEST_MESSAGE, message_id)
        frame = bytes(client.wait(f"UNKNOWN_{message_id}", timeout=3.0).data)
        payload = frame[10:10 + frame[1]].ljust(4 * len(numbers) + 100 * len(texts), b"\0")
        fields = {name: int.from_bytes(payload[4 * i:4 * i + 4], "little") for i, name in enumerate(numbers)}
        start = 4 * len(numbers)
        for i, name in enumerate(texts):
            fields[name] = payload[start + 100 * i:start + 100 * (i + 1)].split(b"\0", 1)[0].decode()
        out.append(fields)
    return out[0], out[1]
