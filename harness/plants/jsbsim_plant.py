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

import numpy as np

from controllers.design_model import GRAVITY_MPS2
from harness.config.scenario import Scenario
from harness.plants.base import EnvelopeExit, PlantState, wind_ned_mps
from harness.plants.jsbsim_model import (
    FT,
    SLUG,
    AirframeError,
    Perturbation,
    apply_properties,
    new_fdm,
    set_initial_conditions,
    steady_accelerations,
    trim,
    variant_dir,
)
from harness.sim.autopilot import Autopilot, Surfaces, autopilot_law
from harness.sim.autopilot import Trim as AutopilotTrim
from harness.sim.geometry import (
    body_to_ned,
    camera_axes_from_frd,
    camera_mount,
    geodetic_path_to_ned,
    geodetic_to_ned,
    ned_to_geodetic,
)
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
# what the state, the velocity and the envelope check read every tick, bound as nodes: a node
# skips the property tree's path lookup (0.06 us a read against 0.10 us by name, measured alone)
_STATE_PROPERTIES = (
    "velocities/v-north-fps",
    "velocities/v-east-fps",
    "velocities/v-down-fps",
    "aero/alpha-rad",
    "aero/beta-rad",
    "position/h-agl-ft",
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
        self.trim = trim(
            model,
            folder,
            self.perturbation,
            alt_msl_m=alt,
            airspeed_mps=sc.uav.airspeed_mps,
            flight_path_rad=gamma0,
        )

        fdm = new_fdm(model, folder, self.dt_s)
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
        self.mass_kg = fdm["inertia/mass-slugs"] * SLUG
        idle, full, slope = self._thrust_changes(folder, alt, self.mass_kg)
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
        return self.state()

    def _thrust_changes(self, folder, alt, mass_kg) -> tuple[float, float, float]:
        """Thrust change from the trim (N) at throttle 0 and 1, and its slope at the trim,
        from the axial acceleration (the thrust line is the body x axis: du/dt changes by dT/m)."""
        tr = self.trim

        def udot(throttle):
            return steady_accelerations(
                self.scenario.aircraft.model,
                folder,
                self.perturbation,
                alt_msl_m=alt,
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

    # -- running --------------------------------------------------------------------
    def _bind(self, fdm) -> None:
        """The autopilot's sensors and the surfaces' commands as property nodes, looked up once:
        a node reads in half the time of a read by name and writes in a sixth (measured)."""
        pm = fdm.get_property_manager()
        self._sensors = tuple(pm.get_node(name).get_double_value for name in _AUTOPILOT_SENSORS)
        self._where = tuple(pm.get_node(name).get_double_value for name in _PATH_SENSORS)
        self._commands = tuple(pm.get_node(name).set_double_value for name in _SURFACE_COMMANDS)
        self._read = {name: pm.get_node(name).get_double_value for name in _STATE_PROPERTIES}

    def step(self, u, dt: float) -> PlantState:
        f, gains, law = self.fdm, self.autopilot.gains, autopilot_law
        airspeed_fps, gamma, phi, p, q, r, beta = self._sensors
        set_elevator, set_aileron, set_rudder, set_throttle = self._commands
        n = max(1, round(dt / self.dt_s))
        v0 = self._velocity
        u_gamma, u_psi, ap, step_dt = float(u[0]), float(u[1]), self.ap_state, self.dt_s
        path = [self._now()]
        for _ in range(n):
            elevator, aileron, rudder, throttle, bank_cmd, gamma_dot_cmd, ap = law(
                gains, u_gamma, u_psi, airspeed_fps() * FT, gamma(), phi(), p(), q(), r(), beta(), ap, step_dt
            )
            set_elevator(elevator)
            set_aileron(aileron)
            set_rudder(rudder)
            set_throttle(throttle)
            f.run()
            path.append(self._now())
        self.ap_state = ap
        self._surfaces = Surfaces(elevator, aileron, rudder, throttle, bank_cmd, gamma_dot_cmd)
        state = self.state(v0, n * self.dt_s, path)
        self._check_envelope(state)
        return state

    def _now(self) -> tuple[float, float, float, float]:
        """(time, lat, lon, altitude in ft) as JSBSim has them: converted once a tick (``_path``)."""
        time_s, lat, lon, alt_ft = self._where
        return time_s(), lat(), lon(), alt_ft()

    def _path(self, samples) -> tuple[np.ndarray, np.ndarray]:
        """(times, NED positions) of ``_now`` samples."""
        home = self.scenario.home
        return geodetic_path_to_ned(samples, home.lat_deg, home.lon_deg, home.alt_msl_m, FT)

    def _velocity_ned(self) -> np.ndarray:
        r = self._read
        return (
            np.array(
                [r["velocities/v-north-fps"](), r["velocities/v-east-fps"](), r["velocities/v-down-fps"]()]
            )
            * FT
        )

    def _check_envelope(self, st: PlantState) -> None:
        a, r = self.scenario.aircraft, self._read
        alpha = math.degrees(r["aero/alpha-rad"]())
        if not st.finite:
            raise EnvelopeExit(f"the JSBSim state became non-finite at t = {st.time_s:.2f} s")
        if r["position/h-agl-ft"]() * FT <= 0.0:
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
        without one); ``path``: the ``_now`` samples of the last step."""
        r, sc = self._read, self.scenario
        pos = geodetic_to_ned(
            r["position/lat-geod-deg"](),
            r["position/long-gc-deg"](),
            r["position/h-sl-ft"]() * FT,
            sc.home.lat_deg,
            sc.home.lon_deg,
            sc.home.alt_msl_m,
        )
        vel = self._velocity = self._velocity_ned()
        vn, ve, vd = vel.tolist()  # on floats from here: numpy's per-call cost outweighs 3-vectors
        an, ae, ad = (
            (0.0, 0.0, 0.0)
            if previous_velocity_ned is None
            else ((v - p) / interval_s for v, p in zip((vn, ve, vd), previous_velocity_ned.tolist()))
        )
        phi, theta, psi = r["attitude/phi-rad"](), r["attitude/theta-rad"](), r["attitude/psi-rad"]()
        ground_speed = math.sqrt(vn * vn + ve * ve + vd * vd)
        gamma = math.asin(max(-1.0, min(1.0, -vd / ground_speed))) if ground_speed > 0 else 0.0
        track = math.atan2(ve, vn)
        cam_phi = 0.0 if sc.camera.stabilised_roll else phi
        camera = camera_axes_from_frd(body_to_ned(cam_phi, theta, psi), self._mount)
        # achieved accelerations of the point-mass model: V gamma' + g cos(gamma), V cos(gamma) psi'
        sg, cg, st, ct = math.sin(gamma), math.cos(gamma), math.sin(track), math.cos(track)
        a_gamma = -sg * ct * an - sg * st * ae - cg * ad  # along the flight path's normal
        a_psi = -st * an + ct * ae
        s = self._surfaces
        path_time_s, path_ned_m = self._path(path) if path else (None, None)
        extras = {
            "u_gamma_ach": a_gamma + GRAVITY_MPS2 * cg,
            "u_psi_ach": a_psi,
            "alpha_deg": math.degrees(r["aero/alpha-rad"]()),
            "beta_deg": math.degrees(r["aero/beta-rad"]()),
            "bank_cmd_deg": math.degrees(s.bank_cmd_rad) if s else 0.0,
            "elevator_cmd": s.elevator_norm if s else self.trim.elevator_norm,
            "aileron_cmd": s.aileron_norm if s else 0.0,
            "rudder_cmd": s.rudder_norm if s else 0.0,
            "throttle_cmd": s.throttle_norm if s else self.trim.throttle_norm,
            "elevator_deg": math.degrees(r["fcs/elevator-pos-rad"]()),
            "aileron_deg": math.degrees(r["fcs/aileron-pos-rad"]()),
            "rudder_deg": math.degrees(r["fcs/rudder-pos-rad"]()),
            "throttle_pos": r["fcs/throttle-pos-norm"](),
            "thrust_n": r["propulsion/thrust-n"](),
            "lat_deg": r["position/lat-geod-deg"](),
            "lon_deg": r["position/long-gc-deg"](),
            "alt_msl_m": r["position/h-sl-ft"]() * FT,
            "p_deg_s": math.degrees(r["velocities/p-rad_sec"]()),
            "q_deg_s": math.degrees(r["velocities/q-rad_sec"]()),
            "r_deg_s": math.degrees(r["velocities/r-rad_sec"]()),
            "psi_body_deg": math.degrees(psi),
        }
        return PlantState(
            time_s=r["simulation/sim-time-sec"](),
            position_ned_m=pos,
            velocity_ned_mps=vel,
            airspeed_mps=r["velocities/vt-fps"]() * FT,
            gamma_rad=gamma,
            psi_rad=track,
            phi_rad=phi,
            theta_rad=theta,
            heading_rad=psi,
            camera_axes_ned=camera,
            extras=extras,
            path_time_s=path_time_s,
            path_ned_m=path_ned_m,
        )

    def close(self) -> None:
        self.fdm = self._sensors = self._commands = self._where = self._read = None  # this FDM's nodes
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None
