"""A ground-station stand-in for the telemetry tests: listens with pymavlink
(udpin), records what arrives, and prints one JSON document when the vehicle
reports its outcome or the time is up.

    python tests/mavlink_peer.py PORT SECONDS
"""

import json
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil


def listen(port: int, seconds: float) -> dict:
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="common")
    start = time.monotonic()
    out = {
        "counts": {},
        "first_s": None,
        "first_heartbeat_s": None,
        "first_type": None,
        "heartbeat": None,
        "global_position": [],
        "attitude": [],
        "statustext": [],
        "mavlink2": True,
    }
    while time.monotonic() - start < seconds:
        msg = conn.recv_match(blocking=True, timeout=0.2)
        if msg is None or msg.get_type() == "BAD_DATA":
            continue
        now = time.monotonic() - start
        kind = msg.get_type()
        out["counts"][kind] = out["counts"].get(kind, 0) + 1
        if out["first_s"] is None:
            out["first_s"], out["first_type"] = now, kind
        out["mavlink2"] &= msg.get_msgbuf()[0] == 0xFD  # the MAVLink 2 start byte
        if kind == "HEARTBEAT" and out["heartbeat"] is None:
            out["first_heartbeat_s"] = now
            out["heartbeat"] = {
                "type": msg.type,
                "autopilot": msg.autopilot,
                "sysid": msg.get_srcSystem(),
                "compid": msg.get_srcComponent(),
            }
        elif kind == "GLOBAL_POSITION_INT":
            out["global_position"].append([msg.time_boot_ms, msg.lat, msg.lon, msg.alt])
        elif kind == "ATTITUDE":
            out["attitude"].append([msg.time_boot_ms, msg.roll, msg.pitch])
        elif kind == "STATUSTEXT":
            out["statustext"].append(msg.text)
            if msg.text.startswith("outcome"):  # the rest of the text may follow in more chunks
                seconds = min(seconds, now + 1.0)
    return out


if __name__ == "__main__":
    print(json.dumps(listen(int(sys.argv[1]), float(sys.argv[2]))))
