"""Scenario files (docs/concepts/scenarios.md; every key in docs/reference/scenario-keys.md):
TOML, every key defaulted to the paper's scenario, unknown keys rejected, frozen once loaded.

A file gives only what it changes. ``[[obstacles]]`` in a file replaces the
default list (``obstacles = []`` means none). ``--set a.b=VALUE`` overrides any
key by its dotted path after the file; VALUE is read as a TOML value (a bare
word that is not TOML is taken as a string); list items are addressed by
index (``obstacles.0.radius_m``).
"""

from __future__ import annotations

import math
import re
import tomllib
from typing import Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_serializer,
    model_validator,
)

from controllers.config_types import POSITION_LIMIT_M, SPEED_LIMIT_MPS, Position3, Vec3, Velocity3
from controllers.nmpc import NmpcConfig
from controllers.pid import PidConfig
from harness.config import loading
from harness.config.loading import ScenarioError, clip, describe_error, error_key, validate
from harness.navigation.presets import PRESETS
from harness.sim.autopilot import AutopilotConfig

__all__ = ["ScenarioError", "Scenario", "builtin_names", "describe_error", "error_key", "load_scenario"]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)


class Home(_Section):
    """Where the local NED frame's origin is on the Earth (telemetry's and JSBSim's geodetic positions)."""

    lat_deg: float = Field(
        37.4599,
        ge=-85.0,
        le=85.0,
        description="away from the poles, where the local tangent plane's east axis degenerates",
    )
    lon_deg: float = Field(126.9519, ge=-180.0, le=180.0, description="east of Greenwich")
    alt_msl_m: float = Field(
        300.0,
        ge=-POSITION_LIMIT_M,
        le=POSITION_LIMIT_M,
        description="the NED origin's altitude above mean sea level",
    )


class Uav(_Section):
    """The UAV's initial state (NED, from home)."""

    position_m: Position3 = Field((-600.0, -40.0, 70.0), description="NED; z down, so 70 is 70 m above home")
    airspeed_mps: float = Field(5.0, gt=0.0, le=SPEED_LIMIT_MPS, description="V, held by the autopilot")
    heading_deg: float = Field(0.0, ge=-360.0, le=360.0, description="psi, from north clockwise")
    flight_path_deg: float = Field(0.0, gt=-90.0, lt=90.0, description="gamma, up")


class Destination(_Section):
    """The point to reach (NED, from home)."""

    position_m: Position3 = Field((0.0, 0.0, 100.0), description="NED; z down")
    arrival_radius_m: float = Field(10.0, gt=0.0, description="reached: within this distance")
    terminal_range_m: float = Field(
        50.0, ge=0.0, description="visibility and inputs are judged only farther than this from it"
    )


class Encounter(_Section):
    """A straight-line intruder placed by its closest approach to the nominal path (the straight
    line from the UAV's start to the destination, flown at ``uav.airspeed_mps``), as encounter
    models for collision-avoidance validation parametrise it: when, how far off and from where.
    Its ``position_m`` (at t = 0) and ``velocity_mps`` follow (``encounter_motion``)."""

    time_s: float = Field(gt=0.0, le=36000.0, description="closest approach, after the start")
    miss_right_m: float = Field(
        0.0, ge=-POSITION_LIMIT_M, le=POSITION_LIMIT_M, description="horizontal, right of the track"
    )
    miss_down_m: float = Field(0.0, ge=-POSITION_LIMIT_M, le=POSITION_LIMIT_M, description="NED down")
    approach_deg: float = Field(
        ge=-360.0, le=360.0, description="its course from the track's, clockwise: 90 crosses from the left"
    )
    speed_mps: float = Field(ge=0.0, le=SPEED_LIMIT_MPS, description="horizontal; it keeps its altitude")


def encounter_motion(uav: Uav, destination: Destination, encounter: Encounter):
    """(position_m at t = 0, velocity_mps) of an encounter's intruder, NED."""
    start, goal = uav.position_m, destination.position_m
    d = [g - s for g, s in zip(goal, start)]
    horizontal = math.hypot(d[0], d[1])
    if horizontal == 0.0:
        raise ValueError("an encounter needs a nominal track: the destination is above the UAV's start")
    north, east = d[0] / horizontal, d[1] / horizontal
    along = min(uav.airspeed_mps * encounter.time_s / math.hypot(*d), 1.0)  # it stops at the goal
    a = math.radians(encounter.approach_deg)
    course = (north * math.cos(a) - east * math.sin(a), east * math.cos(a) + north * math.sin(a))
    velocity = (encounter.speed_mps * course[0], encounter.speed_mps * course[1], 0.0)
    at_closest = (
        start[0] + along * d[0] - encounter.miss_right_m * east,
        start[1] + along * d[1] + encounter.miss_right_m * north,
        start[2] + along * d[2] + encounter.miss_down_m,
    )
    position = tuple(p - v * encounter.time_s for p, v in zip(at_closest, velocity))
    return position, velocity


def _check_placement(index: int, position_m) -> None:
    """An encounter's derived position is named by the encounter the user wrote, not by the
    position_m it never wrote."""
    if max(abs(c) for c in position_m) > POSITION_LIMIT_M:
        where = ", ".join(f"{c:.0f}" for c in position_m)
        raise ValueError(
            f"obstacles.{index}.encounter: places the obstacle at ({where}) m, beyond "
            f"{POSITION_LIMIT_M:g} m from home: expected an earlier time_s, a lower speed_mps or smaller misses"
        )


class Obstacle(_Section):
    """A sphere, static or on a straight course (``[[obstacles]]``, a list)."""

    name: str = Field(description="letters, digits, '_' or '-'; unique in the scenario")
    position_m: Position3 = Field(description="NED at t = 0")
    velocity_mps: Velocity3 = Field((0.0, 0.0, 0.0), description="NED, constant")
    radius_m: float = Field(5.0, gt=0.0, description="a collision: the UAV within this of its centre")
    albedo: float = Field(
        0.2,
        ge=0.0,
        le=1.0,
        description="rendered: the share of light it reflects (0.05 a dark bird, 0.8 bright)",
    )
    encounter: Encounter | None = Field(
        None, description="instead of position_m and velocity_mps: placed by its closest approach"
    )

    @model_serializer(mode="wrap")
    def _derived_left_out(self, handler):
        """An encounter's position and velocity are derived: written out, they would conflict with
        the encounter when the file is read again."""
        data = handler(self)
        if self.encounter is None:
            data.pop("encounter", None)
        else:
            data.pop("position_m", None)
            data.pop("velocity_mps", None)
        return data

    @field_validator("name")
    @classmethod
    def _identifier(cls, name: str) -> str:
        if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_-]{0,31}", name):
            raise ValueError("expected a name of letters, digits, '_' or '-', starting with a letter")
        return name


PAPER_OBSTACLES = (
    Obstacle(name="static", position_m=(-450.0, -30.0, 77.0)),
    Obstacle(name="moving", position_m=(-50.0, 225.0, 80.0), velocity_mps=(-3.6, -4.4, 0.0)),
)


# The detector reads a blob's edge in a 3 x 3 and its background in a 5 x 5 neighbourhood: a frame
# narrower than this holds no blob clear of its edges (and 1 px has no pixel area to difference).
MIN_FRAME_PX = 8


class Camera(_Section):
    """The forward camera (pinhole, eq. 2-3) and its errors; its rate is the control rate."""

    focal_px: float = Field(695.0, gt=0.0, description="f, Table II")
    width_px: int = Field(640, ge=MIN_FRAME_PX, description="image width")
    height_px: int = Field(480, ge=MIN_FRAME_PX, description="image height")
    rate_hz: float = Field(20.0, gt=0.0, le=1000.0, description="frames per second, also the control rate")
    pixel_noise_px: float = Field(0.0, ge=0.0, description="std of white image noise")
    boresight: Literal["trim", "body"] = Field(
        "trim", description="JSBSim: optical axis along the trimmed velocity, or along the body x axis"
    )
    stabilised_roll: bool = Field(False, description="JSBSim: a gimbal cancels the bank")
    mount_pitch_deg: float = Field(0.0, ge=-45.0, le=45.0, description="misalignment, up")
    mount_yaw_deg: float = Field(0.0, ge=-45.0, le=45.0, description="misalignment, right")
    mount_roll_deg: float = Field(0.0, ge=-45.0, le=45.0, description="misalignment, clockwise")
    focal_error_scale: float = Field(1.0, gt=0.5, lt=2.0, description="the controllers assume focal x this")
    latency_s: float = Field(0.0, ge=0.0, le=2.0, description="age of the image the controller gets")
    drop_rate: float = Field(
        0.0, ge=0.0, lt=1.0, description="chance a frame is lost (the last one is reused)"
    )
    model: Literal["geometric", "rendered", "error-model"] = Field(
        "geometric",
        description=(
            "project centres; render frames and detect features in them; or replay a perception "
            "error model fitted from rendered runs (camera.error_model)"
        ),
    )
    error_model: str | None = Field(
        None, description="error-model: the model file `harness perception fit` wrote"
    )
    # the rendered camera (camera.model = "rendered")
    noise_dn: float = Field(0.0, ge=0.0, le=100.0, description="rendered: white noise std, grey levels")
    exposure_s: float = Field(0.0, ge=0.0, le=0.1, description="rendered: motion blur over this exposure")
    defocus_px: float = Field(0.0, ge=0.0, le=10.0, description="rendered: Gaussian blur sigma")
    k1: float = Field(0.0, ge=-0.5, le=0.5, description="rendered: radial distortion, r^2 term")
    k2: float = Field(0.0, ge=-0.5, le=0.5, description="rendered: radial distortion, r^4 term")
    exposure_gain: float = Field(1.0, gt=0.1, le=5.0, description="rendered: exposure (radiance scale)")
    gamma: float = Field(1.0, ge=0.3, le=3.0, description="rendered: output gamma")
    beacon_radius_m: float = Field(2.0, gt=0.0, le=50.0, description="rendered: the destination's beacon")
    min_blob_area_px: float = Field(2.0, ge=0.0, description="rendered: smaller blobs are ignored")
    detector: Literal["classes", "contrast"] = Field(
        "classes",
        description=(
            "rendered: 'classes' knows the plain scene's grey levels; 'contrast' finds blobs against "
            "the frame's own background, of either polarity, the beacon by its saturation"
        ),
    )

    @model_validator(mode="after")
    def _distortion_invertible(self):
        """The detector undistorts every pixel of the frame: the radial map must increase up to the
        frame's corner, or some pixels have no undistorted ray (and the ideal canvas is unbounded)."""
        corner = math.hypot(self.width_px, self.height_px) / (2.0 * self.focal_px)
        peak = distortion_peak(self.k1, self.k2)
        if peak <= corner:
            raise ValueError(
                f"camera.k1 = {self.k1:g}, camera.k2 = {self.k2:g}: the radial distortion "
                f"r (1 + k1 r^2 + k2 r^4) turns back at r_d = {peak:.3f}, inside the frame's corner at "
                f"r_d = {corner:.3f} (hypot(width_px, height_px) / 2 / focal_px); expected it to "
                "increase up to the corner: k1, k2 nearer 0 or a longer focal_px"
            )
        return self


def distortion_peak(k1: float, k2: float) -> float:
    """The largest distorted radius r_d = r (1 + k1 r^2 + k2 r^4) reached while it still increases
    (normalised radii; inf where it always does): r_d at the first r > 0 where its derivative
    1 + 3 k1 r^2 + 5 k2 r^4 vanishes, a quadratic in s = r^2."""
    a, b = 5.0 * k2, 3.0 * k1
    if a == 0.0:
        roots = [-1.0 / b] if b < 0.0 else []
    else:
        disc = b * b - 4.0 * a
        roots = [(-b + sign * math.sqrt(disc)) / (2.0 * a) for sign in (-1.0, 1.0)] if disc >= 0.0 else []
    positive = [s for s in roots if s > 0.0]
    if not positive:
        return math.inf
    r = math.sqrt(min(positive))
    return r * (1.0 + k1 * r * r + k2 * r**4)


class SceneConfig(_Section):
    """The world the rendered camera sees behind the obstacles (harness/perception/scene.py)."""

    terrain: Literal["flat", "fields", "hills", "coast"] = Field(
        "flat", description="rendered: the ground's texture (hills are shaded relief on flat ground)"
    )
    cloud_cover: float = Field(0.0, ge=0.0, le=1.0, description="rendered: share of the sky's layer covered")
    sun_elevation_deg: float = Field(45.0, description="rendered: above the horizon, (0, 90]")
    sun_azimuth_deg: float = Field(0.0, ge=0.0, le=360.0, description="rendered: from north, clockwise")
    haze: float = Field(
        0.0, ge=0.0, le=1.0, description="rendered: 1 is a 300 m visibility, 0.1 3 km, 0 none"
    )
    ground_alt_msl_m: float = Field(
        0.0, ge=-POSITION_LIMIT_M, le=POSITION_LIMIT_M, description="rendered: the ground plane's altitude"
    )

    @field_validator("sun_elevation_deg")
    @classmethod
    def _sun_up(cls, elevation: float) -> float:
        if not 0.0 < elevation <= 90.0:
            raise ValueError(
                "a sun at or below the horizon is not supported (the scene has no night or twilight "
                "sky); expected 0 < sun_elevation_deg <= 90"
            )
        return elevation


class Sensors(_Section):
    """The range sensor that gives each seen obstacle's depth."""

    range_max_m: float = Field(300.0, gt=0.0, description="range sensor's reach")
    range_noise_m: float = Field(0.0, ge=0.0, description="std of white range noise")
    range_bias_m: float = Field(0.0, ge=-50.0, le=50.0, description="constant range error")


class Tracker(_Section):
    """The constant-velocity tracker that estimates each obstacle's motion from its image and range."""

    enabled: bool = Field(True, description="off: obstacles are assumed static")
    accel_noise_mps2: float = Field(0.5, gt=0.0, description="process noise of the CV model")
    position_noise_m: float = Field(1.0, gt=0.0, description="assumed measurement std")
    coast_s: float = Field(10.0, ge=0.0, description="how long a lost track is predicted")
    confirm_frames: int = Field(3, ge=1, le=50, description="rendered: hits before a track is born")
    gate_chi2: float = Field(9.21, gt=0.0, description="rendered: image-space gate, chi-square with 2 dof")
    bearing_gate_deg: float = Field(1.0, gt=0.0, le=10.0, description="rendered: range return to blob")


class PointMass(_Section):
    """The point-mass plant (eq. 1) and its integration."""

    substeps: int = Field(
        4, ge=1, le=100, description="RK4 steps per control tick (at least: none is longer than 0.05 s)"
    )


class Aircraft(_Section):
    """The JSBSim airframe and its perturbations (1 and 0 are nominal)."""

    model: str = Field("sparrow", description="folder under aircraft/")
    mass_scale: float = Field(1.0, gt=0.2, lt=5.0, description="mass x this")
    inertia_scale: float = Field(1.0, gt=0.2, lt=5.0, description="every moment of inertia x this")
    cg_shift_m: Vec3 = Field((0.0, 0.0, 0.0), description="body x forward, y right, z down")
    lift_slope_scale: float = Field(1.0, gt=0.2, lt=5.0, description="C_L_alpha x this")
    pitch_stiffness_scale: float = Field(
        1.0, gt=-2.0, lt=5.0, description="C_m_alpha x this (below 0: unstable)"
    )
    pitch_damping_scale: float = Field(1.0, ge=0.0, lt=5.0, description="C_m_q x this")
    control_scale: float = Field(1.0, gt=0.0, lt=5.0, description="all surfaces' effectiveness")
    servo_rate_scale: float = Field(1.0, gt=0.0, lt=10.0, description="the servos' rate limits x this")
    servo_lag_scale: float = Field(1.0, gt=0.0, lt=20.0, description="the servos' time constants x this")
    stall_alpha_deg: float = Field(14.0, gt=0.0, lt=45.0, description="envelope: beyond is a stall")
    max_bank_deg: float = Field(70.0, gt=0.0, lt=180.0, description="envelope: beyond is an upset")
    min_airspeed_mps: float = Field(3.0, ge=0.0, description="envelope: below is a stall")


class Wind(_Section):
    """A steady wind and, on JSBSim, turbulence."""

    speed_mps: float = Field(0.0, ge=0.0, le=30.0, description="steady, horizontal")
    direction_deg: float = Field(0.0, ge=-360.0, le=360.0, description="where it blows from")
    turbulence: Literal["none", "milspec", "tustin"] = Field(
        "none", description="JSBSim: its Dryden turbulence (MIL-F-8785C), in either form"
    )
    turbulence_severity: int = Field(3, ge=1, le=7, description="MIL-F-8785C probability of exceedance")


class Jsbsim(_Section):
    """The JSBSim plant's integration."""

    rate_hz: float = Field(120.0, ge=120.0, le=2000.0, description="JSBSim and autopilot rate")


NAVIGATION_PRESETS = tuple(PRESETS)


class Navigation(_Section):
    """What the controllers are told about their own state (harness/navigation): the truth, or
    a navigation filter's estimate from simulated GPS, IMU, attitude reference, barometer and
    pitot. Noises are 1-sigma; GPS vertical figures are GPS_VERTICAL_SCALE x the horizontal."""

    model: Literal["truth", "filter"] = Field(
        "truth", description="the controllers get the filter's estimate"
    )
    preset: Literal[NAVIGATION_PRESETS] = Field(  # type: ignore[valid-type]
        "none", description="fills every key the file and --set leave out (harness/navigation/presets.py)"
    )
    gps_rate_hz: float = Field(5.0, gt=0.0, description="fixes per second; at most camera.rate_hz")
    gps_noise_m: float = Field(0.0, ge=0.0, le=100.0, description="white, per fix, horizontal")
    gps_vel_noise_mps: float = Field(0.0, ge=0.0, le=10.0, description="white velocity noise per fix")
    gps_bias_m: float = Field(0.0, ge=0.0, le=100.0, description="std of the Gauss-Markov bias, horizontal")
    gps_bias_tau_s: float = Field(60.0, gt=0.0, le=1e5, description="the bias's time constant")
    gps_latency_s: float = Field(0.0, ge=0.0, le=2.0, description="age of a fix (whole control steps)")
    gps_dropout_rate: float = Field(0.0, ge=0.0, le=1.0, description="fraction of the run without fixes")
    gps_dropout_s: float = Field(5.0, gt=0.0, le=600.0, description="mean length of a dropout window")
    gyro_noise_dps: float = Field(0.0, ge=0.0, le=10.0, description="white, per control-rate sample")
    gyro_bias_dps: float = Field(0.0, ge=0.0, le=10.0, description="std of the constant bias, per axis")
    accel_noise_mps2: float = Field(0.0, ge=0.0, le=10.0, description="white, per control-rate sample")
    accel_bias_mps2: float = Field(0.0, ge=0.0, le=10.0, description="std of the constant bias, per axis")
    tilt_noise_deg: float = Field(0.0, ge=0.0, le=30.0, description="attitude reference: roll and pitch")
    heading_noise_deg: float = Field(0.0, ge=0.0, le=30.0, description="heading reference")
    attitude_bias_deg: float = Field(
        0.0,
        ge=0.0,
        le=30.0,
        description="constant error angle of the attitude reference, about (1, 1, 1) / sqrt(3) of NED",
    )
    airspeed_noise_mps: float = Field(0.0, ge=0.0, le=10.0, description="pitot: white")
    airspeed_bias_mps: float = Field(0.0, ge=-10.0, le=10.0, description="pitot: constant offset")
    airspeed_scale: float = Field(1.0, gt=0.5, lt=2.0, description="pitot: scale factor (1: none)")
    baro_noise_m: float = Field(0.0, ge=0.0, le=100.0, description="white altitude noise")
    baro_drift_mps: float = Field(0.0, ge=-1.0, le=1.0, description="altitude drift rate")

    @model_validator(mode="before")
    @classmethod
    def _apply_preset(cls, data: Any) -> Any:
        """A preset's value for every key the data leaves out (load_scenario hands ``--set`` the
        section as the file wrote it, so a preset fills what neither the file nor --set gave)."""
        if not isinstance(data, dict) or data.get("preset", "none") not in PRESETS:
            return data  # an unknown preset is reported by the field
        return {**PRESETS[data.get("preset", "none")], **data}


class Requirements(_Section):
    """The mission's bounds, judged on every run whatever the controller's own limits are."""

    visibility_deg: float = Field(15.0, gt=0.0, lt=90.0, description="valid area of the LOS, +-")
    u_gamma_min_mps2: float = Field(9.61, description="Table II's box on u_gamma")
    u_gamma_max_mps2: float = Field(10.1, description="Table II's box on u_gamma")
    u_psi_max_mps2: float = Field(0.2, gt=0.0, description="Table II's box on |u_psi|")
    max_failure_probability: float = Field(
        0.05,
        gt=0.0,
        lt=1.0,
        description=(
            "validate's READY needs the 95 % upper bound on P(failure) over its envelope at or below "
            "this (per encounter). 0.05: the strictest round bound validate's sequential Monte Carlo "
            "shows within its ~5 minutes on 2 cores: 93 failure-free runs (~150 s on JSBSim), where "
            "0.02 takes 236 and 0.01 473 (~12 min). A screening bound for a research law, not a "
            "certification one (1e-3 and below): show those with `harness estimate` (subset)."
        ),
    )

    @model_validator(mode="after")
    def _ordered(self):
        if self.u_gamma_min_mps2 >= self.u_gamma_max_mps2:
            raise ValueError("expected u_gamma_min_mps2 below u_gamma_max_mps2")
        return self


class Scenario(_Section):
    """A scenario file: every key defaults to the paper's scenario (Section IV)."""

    name: str = Field("paper", description="also the default output folder's name")
    duration_s: float = Field(200.0, gt=0.0, le=36000.0, description="at least one control step")
    seed: int = Field(
        0, ge=0, description="the run's random streams (noise, drops, turbulence) derive from it"
    )
    home: Home = Home()
    uav: Uav = Uav()
    destination: Destination = Destination()
    obstacles: tuple[Obstacle, ...] = PAPER_OBSTACLES
    camera: Camera = Camera()
    scene: SceneConfig = SceneConfig()
    sensors: Sensors = Sensors()
    tracker: Tracker = Tracker()
    pointmass: PointMass = PointMass()
    aircraft: Aircraft = Aircraft()
    wind: Wind = Wind()
    jsbsim: Jsbsim = Jsbsim()
    autopilot: AutopilotConfig = AutopilotConfig()
    requirements: Requirements = Requirements()
    navigation: Navigation = Navigation()
    nmpc: NmpcConfig = NmpcConfig()
    pid: PidConfig = PidConfig()

    @model_validator(mode="before")
    @classmethod
    def _place_encounters(cls, data: Any) -> Any:
        """Give each encounter obstacle the position and velocity its encounter implies."""
        if not isinstance(data, dict) or not isinstance(data.get("obstacles"), (list, tuple)):
            return data
        if not any(isinstance(o, dict) and o.get("encounter") is not None for o in data["obstacles"]):
            return data
        try:
            uav = Uav.model_validate(data.get("uav", {}))
            destination = Destination.model_validate(data.get("destination", {}))
        except ValidationError:
            return data  # reported where it is, by the field's own validation
        obstacles = []
        for i, o in enumerate(data["obstacles"]):
            if isinstance(o, dict) and o.get("encounter") is not None:
                given = [k for k in ("position_m", "velocity_mps") if k in o]
                if given:
                    raise ValueError(
                        f"obstacles.{i}: expected an encounter or {' and '.join(given)}, not both"
                    )
                try:
                    encounter = Encounter.model_validate(o["encounter"])
                except ValidationError:  # placeholders: the encounter's own error is reported
                    position = velocity = (0.0, 0.0, 0.0)
                else:
                    position, velocity = encounter_motion(uav, destination, encounter)
                    _check_placement(i, position)
                o = {**o, "position_m": position, "velocity_mps": velocity}
            obstacles.append(o)
        return {**data, "obstacles": obstacles}

    @field_validator("obstacles", mode="before")
    @classmethod
    def _array_as_tuple(cls, obstacles):
        """A TOML array of tables (strict mode takes no list for a tuple)."""
        return tuple(obstacles) if isinstance(obstacles, list) else obstacles

    @field_validator("obstacles")
    @classmethod
    def _unique_names(cls, obstacles):
        names = [o.name for o in obstacles]
        if len(set(names)) != len(names):
            raise ValueError(f"obstacle names must be unique, got {names}")
        return obstacles

    @field_validator("name")
    @classmethod
    def _safe_name(cls, name: str) -> str:
        if not re.fullmatch(r"[A-Za-z0-9_-][A-Za-z0-9_.-]{0,63}", name):
            raise ValueError("expected at most 64 letters, digits, '_', '-' or '.', not starting with '.'")
        return name

    @model_validator(mode="after")
    def _one_step(self):
        if self.duration_s < self.control_dt_s:
            raise ValueError(
                f"expected duration_s of at least one control step ({self.control_dt_s:g} s "
                f"at camera.rate_hz {self.camera.rate_hz:g}); got {self.duration_s:g}"
            )
        return self

    @model_validator(mode="after")
    def _gps_rate(self):
        """A fix reaches the filter at a control step: no more of them than steps (with the filter
        on: the truth reads no sensor)."""
        if self.navigation.model == "filter" and self.navigation.gps_rate_hz > self.camera.rate_hz:
            raise ValueError(
                f"navigation.gps_rate_hz = {self.navigation.gps_rate_hz:g}: expected at most the control "
                f"rate, camera.rate_hz = {self.camera.rate_hz:g}"
            )
        return self

    @model_validator(mode="after")
    def _above_the_ground(self):
        """The rendered scene's ground plane lies below the UAV's start (a camera under it would see
        sky everywhere)."""
        if self.camera.model != "geometric" and self.uav.position_m[2] >= self.ground_down_m:
            raise ValueError(
                f"scene.ground_alt_msl_m = {self.scene.ground_alt_msl_m:g}: the UAV starts at "
                f"{self.home.alt_msl_m - self.uav.position_m[2]:g} m MSL, at or below the ground; "
                "expected the ground below the UAV"
            )
        return self

    @model_validator(mode="after")
    def _within_the_error_model(self):
        """An error model holds where it was fitted: its file must exist and the scenario's scene,
        detector and camera lie within the conditions of its rendered runs."""
        if self.camera.model != "error-model":
            return self
        if not self.camera.error_model:
            raise ValueError(
                'camera.model = "error-model" needs camera.error_model: the file `harness perception '
                "fit CAMPAIGN_DIR` wrote"
            )
        from harness.perception.error_model import ErrorModelError, load_error_model

        try:
            outside = load_error_model(self.camera.error_model).outside(self)
        except ErrorModelError as exc:
            raise ValueError(f"camera.error_model = {self.camera.error_model!r}: {exc}") from None
        if outside:
            raise ValueError(
                f"camera.error_model = {self.camera.error_model!r} was fitted in other conditions: "
                f"{'; '.join(outside)}; expected settings the model's rendered runs had (fit it on them)"
            )
        return self

    @property
    def ground_down_m(self) -> float:
        """The rendered scene's ground plane as an NED depth (z down from home)."""
        return self.home.alt_msl_m - self.scene.ground_alt_msl_m

    @property
    def control_dt_s(self) -> float:
        return 1.0 / self.camera.rate_hz


def builtin_names() -> list[str]:
    return loading.builtin_names("harness.config", "scenarios")


def validate_scenario(data: dict, source: str) -> Scenario:
    """A scenario from its JSON object (a run's scenario.json); ScenarioError naming ``source``."""
    return _validate(data, source)


def parse_value(text: str) -> Any:
    """A --set VALUE as TOML reads it (1.0, true, [1, 2], "x"); text that is no TOML value stays text."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _apply_override(data: dict, assignment: str) -> None:
    if "=" not in assignment:
        raise ScenarioError("--set", assignment, "expected KEY=VALUE")
    key, text = assignment.split("=", 1)
    parts = key.strip().split(".")
    if not all(parts):
        raise ScenarioError("--set", None, f"expected KEY=VALUE with a dotted key, got {clip(assignment)!r}")
    node: Any = data
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ScenarioError("--set", key, f"expected a list index below {len(node)}")
            part = int(part)
        elif not isinstance(node, dict):
            raise ScenarioError("--set", key, "expected a section or list before the last dot")
        if last:
            try:
                node[part] = parse_value(text.strip())
            except RecursionError:
                raise ScenarioError("--set", key, "malformed value: nested too deeply") from None
        else:
            if isinstance(node, dict) and part not in node:
                hint = loading.suggestion(Scenario, tuple(parts[: depth + 1]))
                raise ScenarioError("--set", key, f"unknown key '{part}'{hint}")
            node = node[part]


def resolve_path(spec: str) -> tuple[str, str]:
    """(source label, TOML text) of a built-in name or a file path."""
    source, _, text = loading.locate(spec, "harness.config", "scenarios", "scenario")
    return source, text


def _validate(data: dict, source: str) -> Scenario:
    """A scenario from data; ScenarioError naming `source` and the key (the report reads
    scenario.json through it)."""
    return validate(Scenario, data, source)


def load_scenario(spec: str, overrides: tuple[str, ...] = (), seed: int | None = None) -> Scenario:
    """The scenario from a built-in name or a TOML path, then ``--set`` overrides and the seed."""
    data, source, _ = loading.load_toml(spec, "harness.config", "scenarios", "scenario")
    scenario = _validate(data, source)
    if not overrides and seed is None:
        return scenario
    merged = scenario.model_dump(mode="python")
    merged = _to_lists(merged)
    # the navigation section as the file wrote it: a preset set here fills the keys left out
    written = data.get("navigation") if isinstance(data, dict) else None
    merged["navigation"] = dict(written) if isinstance(written, dict) else {}
    for assignment in overrides:
        _apply_override(merged, assignment)
    if seed is not None:
        merged["seed"] = seed
    return _validate(merged, "--set" if overrides else "--seed")


def _to_lists(node: Any) -> Any:
    """model_dump gives tuples; make them lists so --set can assign into them."""
    if isinstance(node, dict):
        return {k: _to_lists(v) for k, v in node.items()}
    if isinstance(node, (list, tuple)):
        return [_to_lists(v) for v in node]
    return node
