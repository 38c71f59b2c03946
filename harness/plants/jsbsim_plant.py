"""JSBSim 6-DOF truth: a fresh FGFDMExec per run, trimmed at the scenario's
airspeed and flight path, flown by the autopilot at the JSBSim rate; the
controller's u is held over each control tick.

The camera is fixed to the body: its optical axis is the body x axis turned
down by the trim angle of attack (``camera.boresight = "trim"``, so in trimmed
flight it looks along the velocity like the design model) or the body x axis
itself (``"body"``), then by the mount's misalignment; with
``camera.stabilised_roll`` a gimbal removes the bank. Bank, angle of attack
and sideslip show in the image: that is model mismatch the harness measures.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numba import njit

from controllers.design_model import GRAVITY_MPS2
from harness.config.scenario import Scenario
from harness.plants.base import EnvelopeExit, PlantState, wind_ned_mps
from harness.plants.jsbsim_model import (
    FT,
    SLUG,
    AirframeError,
    Perturbation,
    Trim,
    apply_properties,
    model_path,
    new_fdm,
    set_initial_conditions,
    steady_accelerations,
    trim,
    variant_dir,
)
from harness.sim.autopilot import Autopilot, Surfaces, autopilot_law
from harness.sim.autopilot import Trim as AutopilotTrim
from harness.sim.geometry import DEG_TO_RAD, camera_axes_of, camera_mount, earth_radii, ned_to_geodetic
from harness.sim.random_streams import stream_seed

_TURBULENCE_TYPE = {"none": 0, "milspec": 3, "tustin": 4}
# autopilot_law's measurements, in its order (airspeed in ft/s), and the surfaces it commands
_AUTOPILOT_SENSORS = (
    "velocities/vt-fps",
    "flight-path/gamma-rad",
    "attitude/phi-rad",
    "velocities/p-rad_sec",
    "velocities/q-rad_sec",
    "velocities/r-rad_sec",
    "aero/beta-rad",
)
# where the aircraft is, read at every JSBSim step for the path the verdict judges
_PATH_SENSORS = (
    "simulation/sim-time-sec",
    "position/lat-geod-deg",
    "position/long-gc-deg",
    "position/h-sl-ft",
)
# what the state reads every tick, in the order state() unpacks them, bound as nodes: a node
# skips the property tree's path lookup (0.06 us a read against 0.10 us by name, measured alone)
_STATE_PROPERTIES = (
    "velocities/v-north-fps",
    "velocities/v-east-fps",
    "velocities/v-down-fps",
    "aero/alpha-rad",
    "aero/beta-rad",
    "position/lat-geod-deg",
    "position/long-gc-deg",
    "position/h-sl-ft",
    "attitude/phi-rad",
    "attitude/theta-rad",
    "attitude/psi-rad",
    "fcs/elevator-pos-rad",
    "fcs/aileron-pos-rad",
    "fcs/rudder-pos-rad",
    "fcs/throttle-pos-norm",
    "propulsion/thrust-n",
    "velocities/p-rad_sec",
    "velocities/q-rad_sec",
    "velocities/r-rad_sec",
    "simulation/sim-time-sec",
    "velocities/vt-fps",
)
_SURFACE_COMMANDS = (
    "fcs/elevator-cmd-norm",
    "fcs/aileron-cmd-norm",
    "fcs/rudder-cmd-norm",
    "fcs/throttle-cmd-norm",
)


def perturbation_of(scenario: Scenario) -> Perturbation:
    a = scenario.aircraft
    return Perturbation(
        a.mass_scale,
        a.inertia_scale,
        a.cg_shift_m,
        a.lift_slope_scale,
        a.pitch_stiffness_scale,
        a.pitch_damping_scale,
        a.control_scale,
        a.servo_rate_scale,
        a.servo_lag_scale,
    )


_NO_VECTOR = np.zeros(0)
# assemble_state's scalars, in its order
_SCALARS = (
    "gamma", "track", "u_gamma_ach", "u_psi_ach", "alpha_deg", "beta_deg", "elevator_deg",
    "aileron_deg", "rudder_deg", "alt_msl_m", "p_deg_s", "q_deg_s", "r_deg_s", "psi_body_deg",
    "airspeed_mps",
)  # fmt: skip


@lru_cache(maxsize=256)
def _trim_and_thrust(
    model: str, model_stamp, perturbation: Perturbation, alt_msl_m, airspeed_mps, flight_path_rad, mass_kg
) -> tuple[Trim, tuple[float, float, float]]:
    """The trim and the thrust changes about it (``thrust_changes``): a function of the airframe
    (its file, by ``model_stamp``, and its perturbation) and the flight condition, computed once
    a process for each (a campaign's runs over wind, sensors or timing share one airframe; the
    trim's 25 fresh JSBSim instances cost 40 ms a run). It writes its own copy of a perturbed
    airframe, as the run's is not part of the key."""
    folder, tmp = variant_dir(model, perturbation)
    try:
        tr = trim(
            model, folder, perturbation, alt_msl_m=alt_msl_m, airspeed_mps=airspeed_mps,
            flight_path_rad=flight_path_rad,
        )  # fmt: skip
        return tr, thrust_changes(model, folder, perturbation, tr, alt_msl_m, mass_kg)
    finally:
        if tmp is not None:
            tmp.cleanup()


def thrust_changes(model, folder, perturbation, tr: Trim, alt_msl_m, mass_kg) -> tuple[float, float, float]:
    """Thrust change from the trim (N) at throttle 0 and 1, and its slope at the trim,
    from the axial acceleration (the thrust line is the body x axis: du/dt changes by dT/m)."""

    def udot(throttle):
        return steady_accelerations(
            model,
            folder,
            perturbation,
            alt_msl_m=alt_msl_m,
            airspeed_mps=tr.airspeed_mps,
            flight_path_rad=tr.flight_path_rad,
            alpha_rad=tr.alpha_rad,
            elevator_norm=tr.elevator_norm,
            throttle_norm=throttle,
        )[0]

    h = 0.02
    at_trim = udot(tr.throttle_norm)
    slope = (udot(tr.throttle_norm + h) - udot(tr.throttle_norm - h)) / (2 * h)
    return (
        float(mass_kg * (udot(0.0) - at_trim)),
        float(mass_kg * (udot(1.0) - at_trim)),
        float(mass_kg * slope),
    )


@njit(cache=True)
def assemble_state(values, previous_velocity, interval_s, cam_phi, mount, home, path):
    """The plant state's numbers from one tick's property values (``values``, in
    _STATE_PROPERTIES' order) in one compiled call: the NED position (``geodetic_to_ned``'s
    scalar operations; ``home`` = lat0, lon0, alt0, the meridian and prime-vertical radii,
    cos(lat0)), the velocity, the camera's axes (``camera_axes_from_frd`` of ``body_to_ned``,
    written out), the _SCALARS, and the path (``path``: the step's ``_now`` samples, flat, as
    ``geodetic_path_to_ned`` converts them). ``previous_velocity`` empty: no accelerations.
    A tick's dozen small numpy calls cost more than their arithmetic."""
    vn, ve, vd = values[0] * FT, values[1] * FT, values[2] * FT
    lat, lon, alt = values[5], values[6], values[7] * FT
    theta, psi = values[9], values[10]
    position = np.empty(3)
    position[0] = math.radians(lat - home[0]) * home[3]
    position[1] = math.radians(lon - home[1]) * home[4] * home[5]
    position[2] = home[2] - alt
    velocity = np.empty(3)
    velocity[0], velocity[1], velocity[2] = vn, ve, vd
    an = ae = ad = 0.0
    if previous_velocity.shape[0] == 3:
        an = (vn - previous_velocity[0]) / interval_s
        ae = (ve - previous_velocity[1]) / interval_s
        ad = (vd - previous_velocity[2]) / interval_s
    ground_speed = math.sqrt(vn * vn + ve * ve + vd * vd)
    gamma = math.asin(max(-1.0, min(1.0, -vd / ground_speed))) if ground_speed > 0 else 0.0
    track = math.atan2(ve, vn)
    camera = camera_axes_of(cam_phi, theta, psi, mount)
    # achieved accelerations of the point-mass model: V gamma' + g cos(gamma), V cos(gamma) psi'
    sg, cg, s_t, c_t = math.sin(gamma), math.cos(gamma), math.sin(track), math.cos(track)
    scalars = np.empty(len(_SCALARS))
    scalars[0], scalars[1] = gamma, track
    scalars[2] = -sg * c_t * an - sg * s_t * ae - cg * ad + GRAVITY_MPS2 * cg
    scalars[3] = -s_t * an + c_t * ae
    scalars[4], scalars[5] = math.degrees(values[3]), math.degrees(values[4])
    for k in range(3):  # elevator, aileron, rudder
        scalars[6 + k] = math.degrees(values[11 + k])
    scalars[9] = alt
    for k in range(3):  # p, q, r
        scalars[10 + k] = math.degrees(values[16 + k])
    scalars[13], scalars[14] = math.degrees(psi), values[20] * FT
    m = path.shape[0] // 4
    times, ned = np.empty(m), np.empty((m, 3))
    for i in range(m):
        times[i] = path[4 * i]
        ned[i, 0] = (path[4 * i + 1] - home[0]) * DEG_TO_RAD * home[3]
        ned[i, 1] = (path[4 * i + 2] - home[1]) * DEG_TO_RAD * home[4] * home[5]
        ned[i, 2] = home[2] - path[4 * i + 3] * FT
    return position, velocity, camera, scalars, times, ned


class JsbsimPlant:
    name = "jsbsim"

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        self.dt_s = 1.0 / scenario.jsbsim.rate_hz
        self.perturbation = perturbation_of(scenario)
        self._tmp = None
        self.fdm = None

    # -- set-up ---------------------------------------------------------------------
    def reset(self) -> PlantState:
        sc = self.scenario
        model = sc.aircraft.model
        folder, self._tmp = variant_dir(model, self.perturbation)
        home = sc.home
        lat, lon, alt = ned_to_geodetic(sc.uav.position_m, home.lat_deg, home.lon_deg, home.alt_msl_m)
        gamma0 = math.radians(sc.uav.flight_path_deg)
        fdm = new_fdm(model, folder, self.dt_s)
        self.mass_kg = fdm["inertia/mass-slugs"] * SLUG
        stamp = model_path(model).stat()  # an edited airframe file is trimmed anew
        self.trim, (idle, full, slope) = _trim_and_thrust(
            model, (stamp.st_mtime_ns, stamp.st_size), self.perturbation, alt, sc.uav.airspeed_mps, gamma0,
            self.mass_kg,
        )  # fmt: skip
        apply_properties(fdm, self.perturbation)
        set_initial_conditions(
            fdm,
            alt_msl_m=alt,
            airspeed_mps=sc.uav.airspeed_mps,
            flight_path_rad=gamma0,
            heading_rad=math.radians(sc.uav.heading_deg),
            alpha_rad=self.trim.alpha_rad,
            lat_deg=lat,
            lon_deg=lon,
            wind_ned_mps=wind_ned_mps(sc),
        )
        fdm["fcs/elevator-cmd-norm"] = self.trim.elevator_norm
        fdm["fcs/throttle-cmd-norm"] = self.trim.throttle_norm
        fdm["fcs/aileron-cmd-norm"] = fdm["fcs/rudder-cmd-norm"] = 0.0
        if not fdm.run_ic():
            raise AirframeError(f"JSBSim rejected the initial conditions of {model!r}")
        # after run_ic(): JSBSim's Tustin filters turn to NaN when initialised with dt = 0
        fdm["atmosphere/turb-type"] = _TURBULENCE_TYPE[sc.wind.turbulence]
        if sc.wind.turbulence != "none":
            fdm["simulation/randomseed"] = stream_seed(sc.seed, "turbulence")
            fdm["atmosphere/turbulence/milspec/severity"] = sc.wind.turbulence_severity
            fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_AGL-fps"] = max(sc.wind.speed_mps, 1.0) / FT
        self.fdm = fdm
        self._bind(fdm)
        self.autopilot = Autopilot(
            sc.autopilot,
            AutopilotTrim(
                self.trim.elevator_norm, self.trim.throttle_norm, gamma0, slope, self.mass_kg, idle, full
            ),
            sc.uav.airspeed_mps,
        )
        self.ap_state = self.autopilot.initial_state(gamma0)
        self._surfaces = None
        boresight_pitch = -self.trim.alpha_rad if sc.camera.boresight == "trim" else 0.0
        cam = sc.camera
        self._mount = camera_mount(
            boresight_pitch + math.radians(cam.mount_pitch_deg),
            math.radians(cam.mount_yaw_deg),
            math.radians(cam.mount_roll_deg),
        )
        home = sc.home
        m_radius, n_radius = earth_radii(home.lat_deg)
        self._home = np.array(
            [
                home.lat_deg,
                home.lon_deg,
                home.alt_msl_m,
                m_radius,
                n_radius,
                math.cos(math.radians(home.lat_deg)),
            ]
        )
        return self.state()

    # -- running --------------------------------------------------------------------
    def _bind(self, fdm) -> None:
        """The autopilot's sensors and the surfaces' commands as property nodes, looked up once:
        a node reads in half the time of a read by name and writes in a sixth (measured)."""
        pm = fdm.get_property_manager()
        self._sensors = tuple(pm.get_node(name).get_double_value for name in _AUTOPILOT_SENSORS)
        self._where = tuple(pm.get_node(name).get_double_value for name in _PATH_SENSORS)
        self._commands = tuple(pm.get_node(name).set_double_value for name in _SURFACE_COMMANDS)
        self._read = tuple(pm.get_node(name).get_double_value for name in _STATE_PROPERTIES)
        self._agl_ft = pm.get_node("position/h-agl-ft").get_double_value

    def step(self, u, dt: float) -> PlantState:
        f, gains, law = self.fdm, self.autopilot.gains, autopilot_law
        airspeed_fps, gamma, phi, p, q, r, beta = self._sensors
        set_elevator, set_aileron, set_rudder, set_throttle = self._commands
        n = max(1, round(dt / self.dt_s))
        v0 = self._velocity
        u_gamma, u_psi, ap, step_dt = float(u[0]), float(u[1]), self.ap_state, self.dt_s
        path = [*self._now()]
        for _ in range(n):
            elevator, aileron, rudder, throttle, bank_cmd, gamma_dot_cmd, ap = law(
                gains, u_gamma, u_psi, airspeed_fps() * FT, gamma(), phi(), p(), q(), r(), beta(), ap, step_dt
            )
            set_elevator(elevator)
            set_aileron(aileron)
            set_rudder(rudder)
            set_throttle(throttle)
            f.run()
            path += self._now()
        self.ap_state = ap
        self._surfaces = Surfaces(elevator, aileron, rudder, throttle, bank_cmd, gamma_dot_cmd)
        state = self.state(v0, n * self.dt_s, path)
        self._check_envelope(state)
        return state

    def _now(self) -> tuple[float, float, float, float]:
        """(time, lat, lon, altitude in ft) as JSBSim has them: converted once a tick (``state``)."""
        time_s, lat, lon, alt_ft = self._where
        return time_s(), lat(), lon(), alt_ft()

    def _check_envelope(self, st: PlantState) -> None:
        a, alpha = self.scenario.aircraft, st.extras["alpha_deg"]
        if not st.finite:
            raise EnvelopeExit(f"the JSBSim state became non-finite at t = {st.time_s:.2f} s")
        if self._agl_ft() * FT <= 0.0:
            raise EnvelopeExit(f"hit the ground at t = {st.time_s:.2f} s")
        if alpha > a.stall_alpha_deg or st.airspeed_mps < a.min_airspeed_mps:
            raise EnvelopeExit(
                f"stalled at t = {st.time_s:.2f} s (angle of attack {alpha:.1f} deg, "
                f"airspeed {st.airspeed_mps:.2f} m/s)"
            )
        if abs(math.degrees(st.phi_rad)) > a.max_bank_deg:
            raise EnvelopeExit(f"upset at t = {st.time_s:.2f} s (bank {math.degrees(st.phi_rad):.0f} deg)")

    def state(self, previous_velocity_ned=None, interval_s: float = 1.0, path=None) -> PlantState:
        """The state now; the achieved accelerations from the velocity ``interval_s`` ago (zero
        without one); ``path``: the ``_now`` samples of the last step, flat. Each property is
        read once, in _STATE_PROPERTIES' order; the numbers come from one compiled call."""
        values = [read() for read in self._read]
        phi, theta, psi = values[8:11]
        pos, vel, camera, scalars, path_time_s, path_ned_m = assemble_state(
            np.array(values),
            _NO_VECTOR if previous_velocity_ned is None else previous_velocity_ned,
            interval_s,
            0.0 if self.scenario.camera.stabilised_roll else phi,
            self._mount,
            self._home,
            np.array(path if path else (), float),
        )
        self._velocity = vel
        (
            gamma, track, u_gamma_ach, u_psi_ach, alpha_deg, beta_deg, elevator_deg, aileron_deg,
            rudder_deg, alt_msl_m, p_deg_s, q_deg_s, r_deg_s, psi_body_deg, airspeed_mps,
        ) = scalars.tolist()  # fmt: skip
        s = self._surfaces
        extras = {
            "u_gamma_ach": u_gamma_ach,
            "u_psi_ach": u_psi_ach,
            "alpha_deg": alpha_deg,
            "beta_deg": beta_deg,
            "bank_cmd_deg": math.degrees(s.bank_cmd_rad) if s else 0.0,
            "elevator_cmd": s.elevator_norm if s else self.trim.elevator_norm,
            "aileron_cmd": s.aileron_norm if s else 0.0,
            "rudder_cmd": s.rudder_norm if s else 0.0,
            "throttle_cmd": s.throttle_norm if s else self.trim.throttle_norm,
            "elevator_deg": elevator_deg,
            "aileron_deg": aileron_deg,
            "rudder_deg": rudder_deg,
            "throttle_pos": values[14],
            "thrust_n": values[15],
            "lat_deg": values[5],
            "lon_deg": values[6],
            "alt_msl_m": alt_msl_m,
            "p_deg_s": p_deg_s,
            "q_deg_s": q_deg_s,
            "r_deg_s": r_deg_s,
            "psi_body_deg": psi_body_deg,
        }
        return PlantState(
            time_s=values[19],
            position_ned_m=pos,
            velocity_ned_mps=vel,
            airspeed_mps=airspeed_mps,
            gamma_rad=gamma,
            psi_rad=track,
            phi_rad=phi,
            theta_rad=theta,
            heading_rad=psi,
            camera_axes_ned=camera,
            extras=extras,
            path_time_s=path_time_s if path else None,
            path_ned_m=path_ned_m if path else None,
        )

    def close(self) -> None:
        self.fdm = self._sensors = self._commands = self._where = self._read = None  # this FDM's nodes
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None
