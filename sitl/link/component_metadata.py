"""Component metadata: the files through which QGroundControl 4.2+ and MAVSDK learn what a vehicle's parameters
mean, generated from the one parameter declaration (:data:`sitl.contract.parameters.PARAMETERS`).

MAVLink's component information protocol: a client asks for COMPONENT_METADATA (397; older QGC for
COMPONENT_INFORMATION, 395) and gets the ``mftp://`` URI and CRC of a *general* metadata file; it
downloads that over MAVLink FTP (:mod:`sitl.link.ftp`, where the files are under ``/etc``), and the
general file lists the other metadata types, here the parameters', each with its URI and CRC (a client
keeps a file it has by its CRC). The parameter file is the schema QGC's ``FactMetaData`` and PX4's build
write: per parameter its type, default, range, unit, description and group (PX4's group names for PX4's
prefixes, ``Bicopter`` and ``Simulation`` for ours), in the units a client reads and writes it in.

pymavlink's common dialect has neither message (COMPONENT_INFORMATION is deprecated, COMPONENT_METADATA
newer than its XML), so both are defined here from MAVLink's definitions: same fields, wire order and
CRC extra as the C library's (182 and 0).
"""

from __future__ import annotations

import functools
import json
import zlib
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink

from sitl import __version__
from sitl.contract.parameters import PARAMETERS

MSG_ID_COMPONENT_INFORMATION, MSG_ID_COMPONENT_METADATA = 395, 397
COMP_METADATA_TYPE_PARAMETER = 1
GENERAL_FILE, PARAMETER_FILE = "component_general.json", "parameters.json"
URI_PREFIX = "mftp://[;comp=1]/etc/"
GROUPS = {"MIS": "Mission", "MPC": "Multicopter Position Control", "RTL": "Return Mode", "NAV": "Mission",
          "COM": "Commander", "GF": "Geofence", "BAT": "Battery Calibration", "BAT1": "Battery Calibration",
          "CAL": "Sensor Calibration", "RC": "Radio Calibration", "SYS": "System", "MAV": "MAVLink",
          "FLW": "Follow target", "SDLOG": "SD Logging", "BIC": "Bicopter", "SIM": "Simulation", "SENS": "Sensors"}
"""A parameter's group by its prefix (PX4's group names where the prefix is PX4's)."""


class _Message(mavlink.MAVLink_message):
    """A MAVLink 2 message pymavlink's dialect lacks: uint32 fields, then char[100] ones (wire order)."""

    msgname = ""
    crc_extra = 0
    numbers: tuple[str, ...] = ()
    texts: tuple[str, ...] = ()

    def __init__(self, **values) -> None:
        super().__init__(self.id, self.msgname)
        self._fieldnames = [*self.numbers, *self.texts]
        for name in self._fieldnames:
            setattr(self, name, values[name])

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        numbers = b"".join(int(getattr(self, n)).to_bytes(4, "little") for n in self.numbers)
        texts = b"".join(getattr(self, n).encode()[:100].ljust(100, b"\0") for n in self.texts)
        return self._pack(mav, self.crc_extra, numbers + texts, force_mavlink1=force_mavlink1)


class ComponentMetadataMessage(_Message):
    """COMPONENT_METADATA (397): time_boot_ms, file_crc, uri."""

    id, msgname, crc_extra = MSG_ID_COMPONENT_METADATA, "COMPONENT_METADATA", 182
    numbers, texts = ("time_boot_ms", "file_crc"), ("uri",)


class ComponentInformationMessage(_Message):
    """COMPONENT_INFORMATION (395, deprecated; older QGC asks for it)."""

    id, msgname, crc_extra = MSG_ID_COMPONENT_INFORMATION, "COMPONENT_INFORMATION", 0
    numbers = ("time_boot_ms", "general_metadata_file_crc", "peripherals_metadata_file_crc")
    texts = ("general_metadata_uri", "peripherals_metadata_uri")


def group(name: str) -> str:
    prefix = name.split("_", 1)[0]
    return GROUPS.get(prefix, prefix)


def parameter_metadata(defaults: dict[str, float]) -> dict:
    """The parameter metadata file's content; ``defaults`` by name, in the client's units (a parameter
    without one in the declaration: the vehicle file's value, as PREFLIGHT_STORAGE restores it)."""
    out = []
    for p in PARAMETERS:
        entry = {"name": p.name, "type": "Int32" if p.integer else "Float", "shortDesc": p.description,
                 "longDesc": p.description, "group": group(p.name), "category": "Standard",
                 "decimalPlaces": 0 if p.integer else 3}
        default = p.default if p.default is not None else defaults.get(p.name)
        if default is not None:
            entry["default"] = int(default) if p.integer else float(default)
        if p.read_only:
            entry["readOnly"] = True
        else:
            entry["min"], entry["max"] = ((int(p.minimum), int(p.maximum)) if p.integer
                                          else (float(p.minimum), float(p.maximum)))
        if p.unit:
            entry["units"] = p.unit
        out.append(entry)
    return {"version": 1, "scope": "Firmware", "parameters": out}


def general_metadata(parameter_crc: int) -> dict:
    return {"version": 1, "vendorName": "bicopter-sitl", "modelName": "tilt-rotor bicopter (SITL)",
            "firmwareVersion": __version__, "hardwareVersion": "SITL",
            "metadataTypes": [{"type": COMP_METADATA_TYPE_PARAMETER, "uri": URI_PREFIX + PARAMETER_FILE,
                               "fileCrc": parameter_crc}]}


def file_crc(data: bytes) -> int:
    """The CRC a metadata file is announced with (zlib's CRC-32, as PX4's build and QGC's cache use it)."""
    return zlib.crc32(data) & 0xFFFFFFFF


@functools.lru_cache(maxsize=8)
def _files(defaults: tuple[tuple[str, float], ...]) -> tuple[bytes, bytes]:
    """The parameter and the general file's bytes for these defaults (a vehicle made again, as the fuzzers
    and the tests make hundreds, reuses them)."""
    params = json.dumps(parameter_metadata(dict(defaults)), indent=1).encode()
    return params, json.dumps(general_metadata(file_crc(params)), indent=1).encode()


def write_metadata(etc: Path, defaults: dict[str, float]) -> tuple[str, int]:
    """Write the parameter and the general file into ``etc`` (unless they are there already, the same);
    returns the general file's URI and CRC."""
    params, general = _files(tuple(sorted(defaults.items())))
    for name, data in ((PARAMETER_FILE, params), (GENERAL_FILE, general)):
        path = etc / name
        if not path.is_file() or path.read_bytes() != data:
            path.write_bytes(data)
    return URI_PREFIX + GENERAL_FILE, file_crc(general)
