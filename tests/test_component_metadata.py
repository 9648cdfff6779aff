"""Component metadata from the one parameter declaration, and the two messages pymavlink lacks packed as
MAVLink's definitions say (QGC and MAVSDK end to end: tests/e2e/test_sitl_qgc.py, test_sitl_logs.py)."""

import json
import zlib

import pytest
from autopilot_helpers import new_autopilot
from pymavlink.dialects.v20 import common as mavlink
from pymavlink.generator.mavcrc import x25crc

from sitl.autopilot.parameter_table import ParameterTable
from sitl.contract.parameters import PARAMETERS
from sitl.link.component_metadata import (
    GENERAL_FILE,
    PARAMETER_FILE,
    ComponentInformationMessage,
    ComponentMetadataMessage,
    write_metadata,
)


def crc_extra(message) -> int:
    """What pymavlink's generator computes from a message's definition: name, then each field's type and name
    (and array length) in wire order."""
    crc = x25crc(f"{message.msgname} ".encode())
    for name in message.numbers:
        crc.accumulate_str("uint32_t ")
        crc.accumulate_str(f"{name} ")
    for name in message.texts:
        crc.accumulate_str("char ")
        crc.accumulate_str(f"{name} ")
        crc.accumulate(bytes([100]))
    return (crc.crc & 0xFF) ^ (crc.crc >> 8)


@pytest.mark.parametrize("cls", [ComponentMetadataMessage, ComponentInformationMessage])
def test_the_messages_carry_mavlinks_crc_extra_and_decode_with_it(cls, monkeypatch):
    assert cls.crc_extra == crc_extra(cls)
    values = {n: 1000 + i for i, n in enumerate(cls.numbers)} | {n: f"mftp://[;comp=1]/etc/{n}" for n in cls.texts}
    frame = cls(**values).pack(mavlink.MAVLink(None, srcSystem=1, srcComponent=1))
    payload = frame[10:-2]
    assert int.from_bytes(payload[:4], "little") == values[cls.numbers[0]]
    # The frame's checksum is MAVLink's over header, payload and the CRC extra.
    crc = x25crc(frame[1:-2])
    crc.accumulate(bytes([cls.crc_extra]))
    assert int.from_bytes(frame[-2:], "little") == crc.crc


def test_every_parameter_is_documented_with_its_type_range_unit_and_default(tmp_path):
    table = ParameterTable(new_autopilot(1), 1)
    uri, general_crc = write_metadata(tmp_path, table.defaults)
    general_bytes = (tmp_path / GENERAL_FILE).read_bytes()
    assert uri == f"mftp://[;comp=1]/etc/{GENERAL_FILE}" and general_crc == zlib.crc32(general_bytes)
    (entry,) = json.loads(general_bytes)["metadataTypes"]
    parameter_bytes = (tmp_path / PARAMETER_FILE).read_bytes()
    assert entry["type"] == 1 and entry["fileCrc"] == zlib.crc32(parameter_bytes)
    documented = {p["name"]: p for p in json.loads(parameter_bytes)["parameters"]}
    assert list(documented) == [p.name for p in PARAMETERS]
    for spec in PARAMETERS:
        doc = documented[spec.name]
        assert doc["type"] == ("Int32" if spec.integer else "Float") and doc["shortDesc"] == spec.description
        assert doc.get("units", "") == spec.unit
        if spec.read_only:
            assert doc["readOnly"] and "min" not in doc
        else:
            assert (doc["min"], doc["max"]) == (spec.minimum, spec.maximum)
        if spec.name in table.defaults:
            assert doc["default"] == pytest.approx(table.defaults[spec.name])
    assert documented["MPC_XY_CRUISE"]["group"] == "Multicopter Position Control"
    assert documented["BIC_LQG"]["group"] == "Bicopter"
