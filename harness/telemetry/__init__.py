"""MAVLink telemetry of a run, as a fixed-wing vehicle (MAVLink 2):

closed loop tick -> stream.py (messages at ground-station rates, events)
    -> encoder (one MAVLink instance: deterministic sequence numbers)
    -> tlog.py (every packet, time-stamped from a fixed epoch + simulation time)
    -> link.py (live UDP/TCP to QGroundControl or MAVProxy; answers parameter
       and mission requests; never blocks the run)
"""

import os

os.environ.setdefault("MAVLINK20", "1")  # before pymavlink is imported anywhere
