"""One run as a MAVLink 2 fixed-wing vehicle: what is sent, when, and why.

Rates are those ground stations are used to (docs/design/conventions.md, "Telemetry rates"), scheduled on
simulation time, so a run sends the same packets however fast it goes.
Every packet goes to the tlog; with a live link, to the peer too.
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import common as mav

from harness.config.scenario import Scenario
from harness.sim.geometry import ned_to_geodetic
from harness.sim.trace_schema import obstacle_position_columns
from harness.telemetry.link import LiveLink
from harness.telemetry.tlog import TlogWriter

PERIOD_S = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 1.0,
    "ATTITUDE": 1 / 15,
    "GLOBAL_POSITION_INT": 0.2,
    "GPS_RAW_INT": 0.2,
    "LOCAL_POSITION_NED": 0.2,
    "VFR_HUD": 0.25,
    "SERVO_OUTPUT_RAW": 1.0,
    "HOME_POSITION": 5.0,
    "NAMED_VALUE_FLOAT": 0.2,
    "ADSB_VEHICLE": 0.5,
}
INBOUND_POLL_S = 0.2  # ground-station requests are answered within this
_SENSORS = (
    mav.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mav.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE
    | mav.MAV_SYS_STATUS_SENSOR_GPS
)
_ADSB_FLAGS = (
    mav.ADSB_FLAGS_VALID_COORDS
    | mav.ADSB_FLAGS_VALID_ALTITUDE
    | mav.ADSB_FLAGS_VALID_HEADING
    | mav.ADSB_FLAGS_VALID_VELOCITY
    | mav.ADSB_FLAGS_VALID_CALLSIGN
)
_STATUSTEXT_LEN = 50


def run_parameters(scenario: Scenario) -> list[tuple[str, float]]:
    """The run's main parameters, served read-only as PARAM_VALUE (ids of 16 characters at most)."""
    nm = scenario.nmpc
    return [
        ("NMPC_N", nm.horizon),
        ("NMPC_DT", nm.dt_s),
        ("NMPC_MU_U", nm.mu_u),
        ("NMPC_MU_LOS", nm.mu_los),
        ("NMPC_MU_OBS", nm.mu_obs),
        ("NMPC_LOS_SAT", nm.los_sat_deg),
        ("NMPC_LOS_TH", nm.los_threshold_deg),
        ("NMPC_Z_TH", nm.depth_threshold_m),
        ("U_GAM_MIN", nm.u_gamma_min_mps2),
        ("U_GAM_MAX", nm.u_gamma_max_mps2),
        ("U_PSI_MAX", nm.u_psi_max_mps2),
        ("UAV_V", scenario.uav.airspeed_mps),
        ("CAM_F_PX", scenario.camera.focal_px),
        ("REQ_VIS_DEG", scenario.requirements.visibility_deg),
        ("WIND_SPD", scenario.wind.speed_mps),
        ("WIND_DIR", scenario.wind.direction_deg),
        ("SEED", scenario.seed),
    ]


def _sim_state(truth, rates):
    """SIM_STATE: the truth, as ArduPilot's SITL sends it beside its estimate."""
    lat, lon, alt, vn, ve, vd, yaw, phi, theta, _ = truth
    cr, sr, cp, sp, cy, sy = (f(a / 2) for a in (phi, theta, yaw) for f in (math.cos, math.sin))
    q = (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )
    return mav.MAVLink_sim_state_message(
        *q,
        phi,
        theta,
        math.remainder(yaw, 2 * math.pi),
        0.0,
        0.0,
        0.0,
        *rates,
        lat,
        lon,
        alt,
        0.0,
        0.0,
        vn,
        ve,
        vd,
        _deg_e7(lat),
        _deg_e7(lon),
    )


def _deg_e7(x: float) -> int:
    return round(x * 1e7)


def _gps_raw_int(t, lat, lon, alt, vn, ve, epv_cm: int, h_acc_mm: int = 0, v_acc_mm: int = 0):
    """A 3-D fix with 12 satellites, HDOP 1.0, the given VDOP and (a receiver's) accuracies."""
    return mav.MAVLink_gps_raw_int_message(
        round(t * 1e6),
        mav.GPS_FIX_TYPE_3D_FIX,
        _deg_e7(lat),
        _deg_e7(lon),
        round(alt * 1e3),
        100,
        epv_cm,
        round(math.hypot(vn, ve) * 100),
        _cdeg(math.atan2(ve, vn)),
        12,
        0,
        h_acc_mm,
        v_acc_mm,
    )


def _cdeg(rad: float) -> int:
    return round(math.degrees(rad) % 360.0 * 100) % 36000


class TelemetryStream:
    """Built per run; ``on_tick`` every control step, ``close`` at the end.

    ``wall_clock=False`` leaves out the one value that is not a function of the
    simulation (the NMPC's solve time), so that the same seed gives a
    byte-identical tlog.
    """

    def __init__(
        self,
        scenario: Scenario,
        tlog_path: Path,
        url: str | None = None,
        system_id: int = 1,
        wall_clock: bool = True,
        warn=None,
    ):
        self.scenario, self.system_id, self.wall_clock = scenario, system_id, wall_clock
        self.encoder = mav.MAVLink(None, srcSystem=system_id, srcComponent=1)
        self.tlog = TlogWriter(tlog_path)
        self.link = LiveLink(url, system_id, self._respond, warn) if url else None
        self.params = run_parameters(scenario)
        self.sent = Counter()
        self._period = dict(PERIOD_S)
        self._navigation = scenario.navigation.model == "filter"
        if self._navigation:  # the receiver's own rate, and the truth beside the estimate
            self._period["GPS_RAW_INT"] = 1.0 / scenario.navigation.gps_rate_hz
            self._period["SIM_STATE"] = 0.2
        self._due = dict.fromkeys(self._period, 0.0)
        self._next_poll = 0.0
        self._time = 0.0
        self._seen: set[str] = set()
        self._avoiding = False
        self._dest_visible = True
        self._previous = None
        home = scenario.home
        self._home = (home.lat_deg, home.lon_deg, home.alt_msl_m)

    # -- encoding -------------------------------------------------------------------
    def _send(self, msg) -> None:
        packet = msg.pack(self.encoder)
        self.encoder.seq = (self.encoder.seq + 1) % 256
        self.tlog.write(self._time, packet)
        if self.link is not None:
            self.link.send(packet)
        self.sent[msg.get_type()] += 1

    def _due_now(self, name: str) -> bool:
        if self._time + 1e-9 < self._due[name]:
            return False
        while self._due[name] <= self._time + 1e-9:
            self._due[name] += self._period[name]
        return True

    def statustext(self, text: str, severity=mav.MAV_SEVERITY_INFO) -> None:
        data = text.encode("utf-8", "replace")
        chunks = [data[i : i + _STATUSTEXT_LEN] for i in range(0, len(data), _STATUSTEXT_LEN)] or [b""]
        ident = 0 if len(chunks) == 1 else (self.sent["STATUSTEXT"] % 65535) + 1
        for k, chunk in enumerate(chunks):
            self._send(mav.MAVLink_statustext_message(severity, chunk, ident, k))

    # -- the stream -----------------------------------------------------------------
    def on_tick(self, state, result, row: dict, scene) -> None:
        self._time = t = state.time_s
        boot_ms = round(t * 1e3)
        lat, lon, alt = (
            (row["lat_deg"], row["lon_deg"], row["alt_msl_m"])
            if "lat_deg" in row
            else ned_to_geodetic(state.position_ned_m, *self._home)
        )
        vn, ve, vd = (float(v) for v in state.velocity_ned_mps)
        yaw = math.radians(
            row.get("psi_body_deg", math.degrees(state.heading_rad))
        )  # the nose, not the track
        rates = self._rates(state, row)
        truth = (lat, lon, alt, vn, ve, vd, yaw, state.phi_rad, state.theta_rad, state.airspeed_mps)
        if self._navigation:  # what the aircraft believes: the filter's estimate
            lat, lon, alt = ned_to_geodetic(
                np.array([row["nav_x_m"], row["nav_y_m"], row["nav_z_m"]]), *self._home
            )
            vn, ve, vd = row["nav_vn_mps"], row["nav_ve_mps"], row["nav_vd_mps"]
            yaw = math.radians(row["nav_yaw_deg"])
            phi, theta, airspeed = (
                math.radians(row["nav_phi_deg"]),
                math.radians(row["nav_theta_deg"]),
                row["nav_airspeed_mps"],
            )
        else:
            phi, theta, airspeed = state.phi_rad, state.theta_rad, state.airspeed_mps

        if self._due_now("HEARTBEAT"):
            self._send(
                mav.MAVLink_heartbeat_message(
                    mav.MAV_TYPE_FIXED_WING,
                    mav.MAV_AUTOPILOT_GENERIC,
                    mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                    | mav.MAV_MODE_FLAG_GUIDED_ENABLED
                    | mav.MAV_MODE_FLAG_SAFETY_ARMED,
                    0,
                    mav.MAV_STATE_ACTIVE,
                    3,
                )
            )
        if self._due_now("HOME_POSITION"):
            h = self._home
            self._send(
                mav.MAVLink_home_position_message(
                    _deg_e7(h[0]), _deg_e7(h[1]), round(h[2] * 1e3), 0, 0, 0, [1, 0, 0, 0], 0, 0, 0
                )
            )
        if self._due_now("SYS_STATUS"):
            self._send(
                mav.MAVLink_sys_status_message(
                    _SENSORS, _SENSORS, _SENSORS, 0, 7400, -1, -1, 0, 0, 0, 0, 0, 0
                )
            )
        if self._due_now("ATTITUDE"):
            self._send(
                mav.MAVLink_attitude_message(boot_ms, phi, theta, math.remainder(yaw, 2 * math.pi), *rates)
            )
        if self._due_now("GLOBAL_POSITION_INT"):
            self._send(
                mav.MAVLink_global_position_int_message(
                    boot_ms,
                    _deg_e7(lat),
                    _deg_e7(lon),
                    round(alt * 1e3),
                    round((alt - self._home[2]) * 1e3),
                    round(vn * 100),
                    round(ve * 100),
                    round(vd * 100),
                    _cdeg(yaw),
                )
            )
        if self._due_now("GPS_RAW_INT"):  # the simulated receiver's, or (truth) the position itself
            self._send(
                self._receiver(t, row) if self._navigation else _gps_raw_int(t, lat, lon, alt, vn, ve, 100)
            )
        if self._navigation and self._due_now("SIM_STATE"):
            self._send(_sim_state(truth, rates))
        if self._due_now("LOCAL_POSITION_NED"):
            here = (
                (row["nav_x_m"], row["nav_y_m"], row["nav_z_m"]) if self._navigation else state.position_ned_m
            )
            x, y, z = (float(p) for p in here)
            self._send(mav.MAVLink_local_position_ned_message(boot_ms, x, y, z, vn, ve, vd))
        if self._due_now("VFR_HUD"):
            throttle = round(100 * row.get("throttle_pos", 0.0))
            self._send(
                mav.MAVLink_vfr_hud_message(
                    airspeed,
                    math.hypot(vn, ve),
                    round(math.degrees(yaw) % 360) % 360,
                    throttle,
                    alt,
                    -vd,
                )
            )
        if "elevator_cmd" in row and self._due_now("SERVO_OUTPUT_RAW"):
            pwm = [round(1500 + 500 * row[k]) for k in ("aileron_cmd", "elevator_cmd", "rudder_cmd")]
            self._send(
                mav.MAVLink_servo_output_raw_message(
                    round(t * 1e6) & 0xFFFFFFFF,
                    0,
                    pwm[0],
                    pwm[1],
                    round(1000 + 1000 * row["throttle_cmd"]),
                    pwm[2],
                    0,
                    0,
                    0,
                    0,
                )
            )
        if self._due_now("NAMED_VALUE_FLOAT"):
            values = [
                ("dest_lat", row["dest_lat_deg"]),
                ("dest_lon", row["dest_lon_deg"]),
                ("cost", result.cost),
                ("threat", result.threat),
            ]
            if self.wall_clock:
                values.append(("solve_ms", result.solve_time_s * 1e3))
            for name, value in values:
                self._send(mav.MAVLink_named_value_float_message(boot_ms, name.encode(), float(value)))
        if self._due_now("ADSB_VEHICLE"):
            self._obstacles(row)
        self._events(result, row, scene)
        if self.link is not None and t + 1e-9 >= self._next_poll:
            self._next_poll = t + INBOUND_POLL_S
            for reply in self.link.poll():
                self._send(reply)

    def _receiver(self, t: float, row):
        """GPS_RAW_INT from the simulated receiver's last fix (no fix: before the first, in a dropout)."""
        fix = np.array([row["nav_gps_x_m"], row["nav_gps_y_m"], row["nav_gps_z_m"]], float)
        nav = self.scenario.navigation
        acc_mm = round(1e3 * math.hypot(nav.gps_noise_m, nav.gps_bias_m))
        if not np.all(np.isfinite(fix)):
            return mav.MAVLink_gps_raw_int_message(
                round(t * 1e6), mav.GPS_FIX_TYPE_NO_FIX, 0, 0, 0, 65535, 65535, 65535, 65535, 0
            )
        lat, lon, alt = ned_to_geodetic(fix, *self._home)
        vn, ve = row["nav_vn_mps"], row["nav_ve_mps"]
        return _gps_raw_int(t, lat, lon, alt, vn, ve, 150, acc_mm, round(1.5 * acc_mm))

    def _rates(self, state, row) -> tuple[float, float, float]:
        if "p_deg_s" in row:
            return tuple(math.radians(row[k]) for k in ("p_deg_s", "q_deg_s", "r_deg_s"))
        prev, self._previous = self._previous, state
        if prev is None or state.time_s <= prev.time_s:
            return (0.0, 0.0, 0.0)
        dt = state.time_s - prev.time_s
        return (
            0.0,
            (state.theta_rad - prev.theta_rad) / dt,
            math.remainder(state.psi_rad - prev.psi_rad, 2 * math.pi) / dt,
        )

    def _obstacles(self, row) -> None:
        for i, o in enumerate(self.scenario.obstacles):
            ned = [row[c] for c in obstacle_position_columns(o.name)]
            lat, lon, alt = ned_to_geodetic(ned, *self._home)
            vn, ve, vd = o.velocity_mps
            self._send(
                mav.MAVLink_adsb_vehicle_message(
                    0x100 + i,
                    _deg_e7(lat),
                    _deg_e7(lon),
                    mav.ADSB_ALTITUDE_TYPE_GEOMETRIC,
                    round(alt * 1e3),
                    _cdeg(math.atan2(ve, vn)),
                    round(math.hypot(vn, ve) * 100),
                    round(-vd * 100),
                    o.name[:8].encode(),
                    mav.ADSB_EMITTER_TYPE_UAV,
                    0,
                    _ADSB_FLAGS,
                    0,
                )
            )

    def _events(self, result, row, scene) -> None:
        for obs in scene.obstacles:
            if obs.name not in self._seen:
                self._seen.add(obs.name)
                self.statustext(
                    f"obstacle {obs.name} detected at {obs.depth_m:.0f} m", mav.MAV_SEVERITY_NOTICE
                )
        avoiding = result.threat > 0.0
        if avoiding != self._avoiding:
            self._avoiding = avoiding
            self.statustext("avoidance started" if avoiding else "avoidance ended", mav.MAV_SEVERITY_NOTICE)
        visible = bool(row["dest_visible"])
        if visible != self._dest_visible:
            self._dest_visible = visible
            self.statustext(
                "destination back in view" if visible else "destination lost from view",
                mav.MAV_SEVERITY_INFO if visible else mav.MAV_SEVERITY_WARNING,
            )

    # -- requests -------------------------------------------------------------------
    def _param(self, index: int):
        name, value = self.params[index]
        return mav.MAVLink_param_value_message(
            name.encode(), float(value), mav.MAV_PARAM_TYPE_REAL32, len(self.params), index
        )

    def _respond(self, msg) -> list:
        """Replies to what a ground station asks; anything else is ignored."""
        kind = msg.get_type()
        target = getattr(msg, "target_system", 0)
        if target not in (0, self.system_id):
            return []
        src, comp = msg.get_srcSystem(), msg.get_srcComponent()
        if kind == "PARAM_REQUEST_LIST":
            return [self._param(i) for i in range(len(self.params))]
        if kind in ("PARAM_REQUEST_READ", "PARAM_SET"):  # read-only: a set is answered with the value
            wanted = msg.param_id.rstrip("\x00") if isinstance(msg.param_id, str) else ""
            names = [n for n, _ in self.params]
            index = names.index(wanted) if wanted in names else getattr(msg, "param_index", -1)
            return [self._param(index)] if 0 <= index < len(self.params) else []
        if kind == "MISSION_REQUEST_LIST" and getattr(msg, "mission_type", 0) == 0:
            return [mav.MAVLink_mission_count_message(src, comp, 1, 0)]
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and msg.seq == 0:
            lat, lon, alt = ned_to_geodetic(self.scenario.destination.position_m, *self._home)
            return [
                mav.MAVLink_mission_item_int_message(
                    src,
                    comp,
                    0,
                    mav.MAV_FRAME_GLOBAL_INT,
                    mav.MAV_CMD_NAV_WAYPOINT,
                    1,
                    1,
                    0,
                    self.scenario.destination.arrival_radius_m,
                    0,
                    float("nan"),
                    _deg_e7(lat),
                    _deg_e7(lon),
                    float(alt),
                    0,
                )
            ]
        return []

    def close(self, summary=None) -> None:
        """Send the outcome (from a RunSummary) and close the record and the link."""
        if summary is not None:
            self.statustext(
                f"outcome: {summary.outcome}: {summary.reason}",
                mav.MAV_SEVERITY_INFO if summary.passed else mav.MAV_SEVERITY_CRITICAL,
            )
        self.tlog.close()
        if self.link is not None:
            self.link.close()

    def discard(self) -> None:
        self.tlog.discard()
        if self.link is not None:
            self.link.close()
