"""Zenoh telemetry: a subscriber on loopback (explicit endpoint, no multicast) follows the vehicle."""

import json
import threading
import time

import zenoh
from mavclient import INSTANCE, SYSID
from pymavlink import mavutil

from sitl.contract.zenoh_keys import DEFAULT_PORT, client_config
from sitl.link.zenoh_telemetry import decode_state

m = mavutil.mavlink
ENDPOINT = f"tcp/127.0.0.1:{DEFAULT_PORT + INSTANCE}"


def test_subscriber_receives_every_key_and_queries_answer(client):
    received: dict[str, list] = {}
    lock = threading.Lock()

    def on_sample(sample):
        with lock:
            received.setdefault(str(sample.key_expr).rsplit("/", 1)[-1], []).append(bytes(sample.payload.to_bytes()))

    session = zenoh.open(client_config(ENDPOINT))
    try:
        subscriber = session.declare_subscriber(f"bicopter/{SYSID}/**", on_sample)
        client.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        client.ack(m.MAV_CMD_COMPONENT_ARM_DISARM)
        client.command(m.MAV_CMD_NAV_TAKEOFF, *[float("nan")] * 7)
        client.ack(m.MAV_CMD_NAV_TAKEOFF)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            with lock:
                truth = received.get("truth", [])
                if truth and decode_state(truth[-1])[1][4] < -2.3:
                    break
            time.sleep(0.1)
        with lock:
            assert {"truth", "estimate", "reference", "input", "status"} <= set(received)
            t_last, x = decode_state(received["truth"][-1])
            status = json.loads(received["status"][-1])
        assert x[4] < -2.3 and t_last > 0
        assert status["armed"] and status["mode"] in ("TAKEOFF", "HOLD")
        times = [decode_state(p)[0] for p in received["truth"]]
        assert times == sorted(times)
        state = [json.loads(bytes(r.ok.payload.to_bytes())) for r in session.get(f"bicopter/{SYSID}/state")]
        params = [json.loads(bytes(r.ok.payload.to_bytes())) for r in session.get(f"bicopter/{SYSID}/params")]
        assert state and len(state[0]["truth"]) == 12
        assert params and params[0]["MIS_TAKEOFF_ALT"] == 2.5
        subscriber.undeclare()
    finally:
        session.close()
