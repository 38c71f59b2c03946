"""A ground-station stand-in for the telemetry tests: listens with pymavlink
(udpin), prints "ready" once its port is bound, records what arrives, and prints
one JSON document when its standard input closes (the test's sender is done:
what it sent is already in the socket's buffer, and is read to the end first)
or after SECONDS at the most.

    python tests/mavlink_peer.py PORT SECONDS
"""

import json
import os
import sys
import threading
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil


def listen(port: int, seconds: float, done: threading.Event) -> dict:
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="common")  # binds
    print("ready", flush=True)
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
        if done.is_set():  # drain what has arrived, then stop
            msg = conn.recv_match(blocking=False)
            if msg is None:
                break
        else:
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
    return out


def _wait_for_eof(done: threading.Event) -> None:
    sys.stdin.read()
    done.set()


if __name__ == "__main__":
    done = threading.Event()
    threading.Thread(target=_wait_for_eof, args=(done,), daemon=True).start()
    print(json.dumps(listen(int(sys.argv[1]), float(sys.argv[2]), done)))
