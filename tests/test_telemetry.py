"""MAVLink telemetry: a real receiver in another process, MAVProxy, the tlog,
requests, an inbound fuzz, and a peer that is not there."""

import json
import os
import select
import shutil
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mav

from harness.config.scenario import load_scenario
from harness.sim.outputs import read_trace
from harness.sim.session import RunRequest, fly
from harness.telemetry.stream import run_parameters
from harness.telemetry.tlog import read_messages

PEER = Path(__file__).with_name("mavlink_peer.py")
LISTED = (
    "HEARTBEAT",
    "SYS_STATUS",
    "ATTITUDE",
    "GLOBAL_POSITION_INT",
    "VFR_HUD",
    "GPS_RAW_INT",
    "LOCAL_POSITION_NED",
    "SERVO_OUTPUT_RAW",
    "HOME_POSITION",
    "NAMED_VALUE_FLOAT",
    "STATUSTEXT",
    "ADSB_VEHICLE",
)


def message_counts(path) -> dict[str, int]:
    """How many of each message type a tlog holds."""
    return dict(Counter(msg.get_type() for _, msg in read_messages(path)))


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


READY_TIMEOUT_S = 30.0  # a bound, not a wait: each helper returns as soon as its peer is ready


def start_peer(port: int) -> subprocess.Popen:
    """The pymavlink receiver of mavlink_peer.py on ``port``, returned once it has bound the
    port (it says "ready"). ``peer_data`` stops it and reads what it received."""
    peer = subprocess.Popen(
        [sys.executable, str(PEER), str(port), "60"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    ready, _, _ = select.select([peer.stdout], [], [], READY_TIMEOUT_S)
    line = peer.stdout.readline() if ready else ""
    if line.strip() != "ready":
        peer.kill()
        peer.communicate()
        pytest.fail(f"the MAVLink peer did not bind port {port} within {READY_TIMEOUT_S:g} s: {line!r}")
    return peer


def peer_data(peer: subprocess.Popen) -> dict:
    """Closing the peer's input tells it the sender is done (the sender's process has
    exited, so everything it sent is in the peer's socket): it reads that and reports."""
    return json.loads(peer.communicate(input="", timeout=90)[0])


def wait_until_udp_bound(port: int, proc: subprocess.Popen, timeout_s: float = READY_TIMEOUT_S) -> None:
    """Poll the kernel's table of UDP sockets (Linux) until ``proc`` has bound ``port``."""
    tables = [Path(f) for f in ("/proc/net/udp", "/proc/net/udp6") if Path(f).is_file()]
    if not tables:
        pytest.skip("no /proc/net/udp to see a process bind its port")
    wanted = f":{port:04X}"  # the local_address column: IP:PORT in hex
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            pytest.fail(f"the process meant to bind port {port} exited with status {proc.returncode}")
        for t in tables:
            if any(line.split()[1].endswith(wanted) for line in t.read_text().splitlines()[1:]):
                return
        time.sleep(0.05)  # the polling interval
    pytest.fail(f"nothing bound UDP port {port} within {timeout_s:g} s")


def run_paper(harness_cli, plant: str, out, duration_s: float, *extra: str):
    """``harness run paper`` for ``duration_s`` of simulation, without figures."""
    return harness_cli(
        "run",
        "paper",
        "--plant",
        plant,
        "--out",
        str(out),
        "--no-figures",
        "--set",
        f"duration_s={duration_s:g}",
        *extra,
    )


@pytest.fixture(scope="module")
def received(harness_cli, tmp_path_factory):
    """A JSBSim run streamed to a pymavlink receiver in another process."""
    out = tmp_path_factory.mktemp("live")
    port = free_port()
    peer = start_peer(port)
    run = run_paper(
        harness_cli, "jsbsim", out, 30, "--mavlink", f"udpout:127.0.0.1:{port}", "--realtime", "10"
    )
    data = peer_data(peer)
    return run, data, read_trace(out / "trace.csv"), out


@pytest.mark.cli
def test_receiver_sees_heartbeat_first_and_every_listed_message(received):
    run, data, trace, _ = received
    assert run.returncode == 1, run.stderr  # 30 s is a timeout: the run itself is reported
    assert data["first_type"] == "HEARTBEAT"
    # the documented rates (docs/design/conventions.md), on simulation time: one message more or fewer at the ends
    for kind, hz in (("HEARTBEAT", 1), ("ATTITUDE", 15), ("GLOBAL_POSITION_INT", 5), ("VFR_HUD", 4)):
        assert data["counts"][kind] == pytest.approx(trace["t_s"][-1] * hz, abs=1.5), kind
    assert data["heartbeat"] == {
        "type": mav.MAV_TYPE_FIXED_WING,
        "autopilot": mav.MAV_AUTOPILOT_GENERIC,
        "sysid": 1,
        "compid": 1,
    }
    missing = [m for m in LISTED if m not in data["counts"]]
    assert not missing, missing
    assert data["mavlink2"]
    assert any(t.startswith("obstacle static detected") for t in data["statustext"])


@pytest.mark.cli
def test_positions_and_attitude_equal_the_trace(received):
    _, data, trace, _ = received
    t_ms = np.round(trace["t_s"] * 1e3).astype(int)
    index = {t: i for i, t in enumerate(t_ms)}
    for boot_ms, lat, lon, alt in data["global_position"]:
        i = index[boot_ms]
        assert lat == round(trace["lat_deg"][i] * 1e7) and lon == round(trace["lon_deg"][i] * 1e7)
        assert alt == round(trace["alt_msl_m"][i] * 1e3)
    for boot_ms, roll, pitch in data["attitude"]:
        i = index[boot_ms]
        assert np.degrees(roll) == pytest.approx(trace["phi_deg"][i], abs=1e-4)
        assert np.degrees(pitch) == pytest.approx(trace["theta_deg"][i], abs=1e-4)
    assert len(data["global_position"]) > 50


@pytest.mark.cli
def test_live_stream_equals_the_tlog(received):
    _, data, _, out = received
    recorded = message_counts(out / "telemetry.tlog")
    assert recorded == data["counts"]  # loopback UDP: nothing lost at this pace


def _record(tmp_path, name, **kw):
    scenario = load_scenario("paper", ("duration_s=25",), seed=3)
    result = fly(RunRequest(scenario, "jsbsim", "nmpc", tmp_path / name, **kw))
    return result, tmp_path / name / "telemetry.tlog"


@pytest.mark.loop
def test_tlog_round_trip_and_same_seed_same_file(tmp_path):
    from harness.telemetry.stream import TelemetryStream

    sent = {}
    original = TelemetryStream.close

    def spy(self, summary=None):
        original(self, summary)
        sent.update(self.sent)

    TelemetryStream.close = spy
    try:
        result, a = _record(tmp_path, "a", deterministic_tlog=True)
    finally:
        TelemetryStream.close = original
    _, b = _record(tmp_path, "b", deterministic_tlog=True)
    assert a.read_bytes() == b.read_bytes()
    messages = read_messages(a)
    counts = {}
    for _, msg in messages:
        counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
    assert counts == sent
    # time stamps: the fixed epoch plus simulation time
    gpi = [(stamp, m) for stamp, m in messages if m.get_type() == "GLOBAL_POSITION_INT"]
    assert all(abs(stamp - 1_767_225_600 - m.time_boot_ms / 1e3) < 1e-6 for stamp, m in gpi)
    trace = result.trace
    for _, m in gpi:
        i = int(np.argmin(np.abs(trace["t_s"] - m.time_boot_ms / 1e3)))
        assert m.lat == round(trace["lat_deg"][i] * 1e7) and m.lon == round(trace["lon_deg"][i] * 1e7)


@pytest.mark.loop
def test_default_tlog_differs_only_in_the_wall_clock_solve_time(tmp_path):
    _, a = _record(tmp_path, "a")
    _, b = _record(tmp_path, "b")
    ma, mb = read_messages(a), read_messages(b)
    assert len(ma) == len(mb)
    for (ta, x), (tb, y) in zip(ma, mb):
        assert ta == tb and x.get_type() == y.get_type()
        if not (x.get_type() == "NAMED_VALUE_FLOAT" and x.name == "solve_ms"):
            assert x.get_msgbuf() == y.get_msgbuf()


@pytest.mark.loop
def test_mavlogdump_reads_the_tlog(tmp_path):
    _, path = _record(tmp_path, "a")
    script = shutil.which("mavlogdump.py")
    if script is None:
        pytest.skip("pymavlink's mavlogdump.py is not on PATH")
    out = subprocess.run(
        [sys.executable, script, "--types", "GLOBAL_POSITION_INT", str(path)],
        capture_output=True,
        text=True,
        check=True,
        timeout=120,
    ).stdout
    assert out.count("GLOBAL_POSITION_INT") == sum(
        1 for _, m in read_messages(path) if m.get_type() == "GLOBAL_POSITION_INT"
    )


class FuzzPeer(threading.Thread):
    """Binds the port the vehicle sends to and answers with garbage, unexpected
    commands and the requests a ground station makes; keeps what comes back."""

    def __init__(self, port: int, seed: int = 7):
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.2)
        self.rng = np.random.default_rng(seed)
        self.stop = threading.Event()
        self.parser = mav.MAVLink(None)
        self.parser.robust_parsing = True
        self.replies = {}

    def _packets(self):
        gcs = mav.MAVLink(None, srcSystem=255, srcComponent=190)
        msgs = [
            mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0),
            mav.MAVLink_command_long_message(
                1, 1, mav.MAV_CMD_DO_REPOSITION, 0, -1, 0, 0, 0, 37.0, 127.0, 50
            ),
            mav.MAVLink_set_mode_message(1, 1, 0),
            mav.MAVLink_param_set_message(1, 1, b"NMPC_MU_OBS", 1000.0, mav.MAV_PARAM_TYPE_REAL32),
            mav.MAVLink_mission_clear_all_message(1, 1, 0),
            mav.MAVLink_set_position_target_global_int_message(
                0, 1, 1, 6, 0, 0, 0, 10, 0, 0, 0, 0, 0, 0, 0, 0
            ),
            mav.MAVLink_param_request_list_message(1, 1),
            mav.MAVLink_mission_request_list_message(1, 1, 0),
            mav.MAVLink_mission_request_int_message(1, 1, 0, 0),
            mav.MAVLink_param_request_read_message(1, 1, b"NMPC_N", -1),
        ]
        out = [m.pack(gcs) for m in msgs]
        for _ in range(30):  # garbage, and packets cut short or with a bad checksum
            out.append(self.rng.bytes(int(self.rng.integers(1, 300))))
            good = out[int(self.rng.integers(0, len(msgs)))]
            out.append(good[: int(self.rng.integers(1, len(good)))])
            out.append(good[:-1] + bytes([good[-1] ^ 0xFF]))
        return out

    def run(self):
        vehicle = None
        packets = self._packets()
        while not self.stop.is_set():
            try:
                data, addr = self.sock.recvfrom(65535)
            except TimeoutError:
                continue
            vehicle = vehicle or addr
            for msg in self.parser.parse_buffer(data) or []:
                self.replies[msg.get_type()] = self.replies.get(msg.get_type(), []) + [msg]
            if packets:
                self.sock.sendto(packets.pop(0), vehicle)


@pytest.mark.loop
def test_inbound_fuzz_changes_nothing_and_requests_are_answered(tmp_path):
    scenario = load_scenario("paper", ("duration_s=25",))
    quiet = fly(RunRequest(scenario, "jsbsim", "nmpc", tmp_path / "quiet"))
    port = free_port()
    peer = FuzzPeer(port)
    peer.start()
    try:
        loud = fly(
            RunRequest(
                scenario,
                "jsbsim",
                "nmpc",
                tmp_path / "loud",
                mavlink=f"udpout:127.0.0.1:{port}",
                realtime=5.0,
            )
        )
    finally:
        peer.stop.set()
        peer.join(2)
    for key in quiet.trace:
        if key != "solve_ms":
            np.testing.assert_array_equal(quiet.trace[key], loud.trace[key], err_msg=key)
    params = peer.replies.get("PARAM_VALUE", [])
    assert len(params) >= len(run_parameters(scenario))
    assert {p.param_id for p in params} == {name for name, _ in run_parameters(scenario)}
    mu_obs = [p.param_value for p in params if p.param_id == "NMPC_MU_OBS"]
    assert mu_obs and all(v == scenario.nmpc.mu_obs for v in mu_obs)  # read-only: the set did nothing
    assert [m.count for m in peer.replies["MISSION_COUNT"]] == [1]
    item = peer.replies["MISSION_ITEM_INT"][0]
    assert item.seq == 0 and item.command == mav.MAV_CMD_NAV_WAYPOINT and item.x != 0


@pytest.mark.cli
@pytest.mark.parametrize("url", ["udpout:127.0.0.1:{port}", "tcp:127.0.0.1:{port}"])
def test_absent_receiver_never_fails_the_run(harness_cli, tmp_path, url):
    port = free_port()  # nobody listens there
    run = run_paper(harness_cli, "pointmass", tmp_path, 10, "--mavlink", url.format(port=port))
    assert run.returncode == 1, run.stderr  # a 10 s timeout, as without telemetry
    assert json.loads((tmp_path / "summary.json").read_text())["sim_time_s"] == pytest.approx(10.0)
    assert run.stderr.count("warning") <= 1 and "Traceback" not in run.stderr
    assert (tmp_path / "telemetry.tlog").stat().st_size > 0


@pytest.mark.cli
def test_replay_streams_the_recording(harness_cli, tmp_path):
    _, path = _record(tmp_path, "a")
    port = free_port()
    peer = start_peer(port)
    run = harness_cli("replay", str(path), "--mavlink", f"udpout:127.0.0.1:{port}", "--realtime", "20")
    data = peer_data(peer)
    assert run.returncode == 0, run.stderr
    recorded = message_counts(path)
    assert data["counts"] == recorded


@pytest.mark.cli
def test_mavproxy_detects_the_vehicle_and_its_position(harness_cli, tmp_path):
    mavproxy = shutil.which("mavproxy.py")
    if mavproxy is None:
        pytest.skip("MAVProxy is not installed (pip install --no-deps mavproxy pyserial)")
    master, forward = free_port(), free_port()
    proxy = subprocess.Popen(
        [
            sys.executable,
            mavproxy,
            f"--master=udpin:127.0.0.1:{master}",
            f"--out=udpout:127.0.0.1:{forward}",
            "--non-interactive",
        ],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    wait_until_udp_bound(master, proxy)
    peer = start_peer(forward)
    run = run_paper(
        harness_cli,
        "pointmass",
        tmp_path / "run",
        20,
        "--mavlink",
        f"udpout:127.0.0.1:{master}",
        "--realtime",
        "10",
    )
    forwarded = peer_data(peer)
    proxy.terminate()
    log = proxy.communicate(timeout=30)[0]
    assert run.returncode == 1, run.stderr
    assert "Detected vehicle 1:1" in log and "GPS lock" in log
    assert forwarded["counts"].get("GLOBAL_POSITION_INT", 0) > 10
