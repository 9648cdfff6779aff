"""Print the vehicle's truth and status as it publishes them on Zenoh, for a few seconds.

    python docs/examples/zenoh_subscriber.py [tcp/127.0.0.1:7447] [SECONDS]
"""

import json
import struct
import sys
import time

import zenoh

endpoint = sys.argv[1] if len(sys.argv) > 1 else "tcp/127.0.0.1:7447"  # the vehicle's session (instance 0)
seconds = float(sys.argv[2]) if len(sys.argv) > 2 else 5.0

config = zenoh.Config()
config.insert_json5("mode", '"peer"')
config.insert_json5("connect/endpoints", json.dumps([endpoint]))
config.insert_json5("listen/endpoints", "[]")
config.insert_json5("scouting/multicast/enabled", "false")  # nothing leaves this machine


def on_sample(sample):
    key, payload = str(sample.key_expr), sample.payload.to_bytes()
    if key.endswith("/truth"):
        t_s, x, y, z = struct.unpack_from("<4d", payload)  # [t_s, x(12)]: position first, NED
        print(f"{key}: t {t_s:7.2f} s  north {x:+.3f}  east {y:+.3f}  down {z:+.3f} m")
    elif key.endswith("/status"):
        status = json.loads(payload)
        print(f"{key}: {status['mode']}, armed {status['armed']}")


with zenoh.open(config) as session:
    session.declare_subscriber("bicopter/*/truth", on_sample)
    session.declare_subscriber("bicopter/*/status", on_sample)
    time.sleep(seconds)
