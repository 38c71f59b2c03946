"""The trace's columns (trace.csv, one row per control step; docs/reference/trace-columns.md
is generated from this module).
Every row of a run has the same columns: these, one group per obstacle, then the
plant's own (``PlantState.extras``, e.g. the JSBSim surfaces), then the navigation filter's
(NAV_COLUMNS) when it is on.

The per-object column names are built here only: the functions below (for writing a row)
and ``Trace`` (for reading one), so that a renamed column cannot leave a reader behind."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from functools import cache
from typing import Literal

import numpy as np

BASE_COLUMNS: dict[str, str] = {
    "t_s": "simulation time",
    "x_m": "north (NED)",
    "y_m": "east",
    "z_m": "down",
    "airspeed_mps": "true airspeed",
    "gamma_deg": "flight-path angle over ground",
    "psi_deg": "course over ground",
    "heading_deg": "where the nose points",
    "crab_deg": "heading minus course, wrapped to +-180",
    "phi_deg": "bank",
    "theta_deg": "pitch",
    "u_gamma_cmd": "issued u_gamma, m/s^2",
    "u_psi_cmd": "issued u_psi, m/s^2",
    "u_gamma_req": "u_gamma before the controller's own clip",
    "u_psi_req": "u_psi before the controller's own clip",
    "clipped": "1 when the controller clipped its input",
    "dest_lat_deg": "true lateral LOS of the destination (atan2: past 90 behind the camera)",
    "dest_lon_deg": "true longitudinal LOS of the destination",
    "dest_range_m": "distance to the destination",
    "dest_visible": "1 when the camera detected the destination in this frame",
    "obstacles_seen": "obstacles in the controller's scene",
    "solve_ms": "controller wall time",
    "iterations": "solver iterations",
    "status": "solver status",
    "cost": "NMPC cost (sum of the terms)",
    "threat": "obstacle threat term; > 0 while avoiding",
}

# with navigation.model = "filter", after the plant's (harness/navigation/navigator.py): the
# estimate, its errors (estimate minus truth; norms >= 0) and the filter's own standard deviations
NAV_COLUMNS: dict[str, str] = {
    "nav_x_m": "the filter's north",
    "nav_y_m": "east",
    "nav_z_m": "down",
    "nav_pos_err_m": "|estimated - true position|",
    "nav_pos_err_n_m": "estimated - true north",
    "nav_pos_err_e_m": "estimated - true east",
    "nav_pos_err_d_m": "estimated - true down",
    "nav_vel_err_mps": "|estimated - true velocity|",
    "nav_att_err_deg": "angle of the attitude error",
    "nav_airspeed_err_mps": "estimated - true airspeed",
    "nav_pos_std_m": "the filter's own position std (root of its covariance's trace)",
    "nav_vel_std_mps": "the filter's velocity std",
    "nav_att_std_deg": "the filter's attitude std",
    "nav_airspeed_std_mps": "the filter's airspeed std",
    "nav_pos_nees": "position NEES (3 dof)",
    "nav_vel_nees": "velocity NEES (3 dof)",
    "nav_vn_mps": "the filter's velocity, north",
    "nav_ve_mps": "east",
    "nav_vd_mps": "down",
    "nav_phi_deg": "the filter's bank",
    "nav_theta_deg": "pitch",
    "nav_yaw_deg": "heading (the nose)",
    "nav_airspeed_mps": "the filter's airspeed",
    "nav_gps_x_m": "the receiver's last fix, north (NaN before the first and in a dropout)",
    "nav_gps_y_m": "east",
    "nav_gps_z_m": "down",
    "nav_gps_fix": "1 when a GPS fix was fused this step",
    "nav_gps_out": "1 in a GPS dropout window",
}

# the JSBSim plant's own (PlantState.extras, harness/plants/jsbsim_plant.py), after the obstacles'
JSBSIM_COLUMNS: dict[str, str] = {
    "u_gamma_ach": "achieved u_gamma: V gamma' + g cos(gamma) from the airframe's acceleration, m/s^2",
    "u_psi_ach": "achieved u_psi: V cos(gamma) psi', m/s^2",
    "alpha_deg": "angle of attack",
    "beta_deg": "sideslip",
    "bank_cmd_deg": "the autopilot's bank command",
    "elevator_cmd": "elevator command, normalised to [-1, 1]",
    "aileron_cmd": "aileron command, normalised",
    "rudder_cmd": "rudder command, normalised",
    "throttle_cmd": "throttle command, [0, 1]",
    "elevator_deg": "elevator position, after the servo",
    "aileron_deg": "aileron position",
    "rudder_deg": "rudder position",
    "throttle_pos": "throttle position, [0, 1]",
    "thrust_n": "propeller thrust",
    "lat_deg": "geodetic latitude",
    "lon_deg": "longitude",
    "alt_msl_m": "altitude above mean sea level",
    "p_deg_s": "roll rate, body axes",
    "q_deg_s": "pitch rate",
    "r_deg_s": "yaw rate",
    "psi_body_deg": "body heading (JSBSim's psi)",
}

_SEPARATION = "sep_{name}_m"
_POSITION = ("obs_{name}_x_m", "obs_{name}_y_m", "obs_{name}_z_m")
_OFF_AXIS = "obs_{name}_offaxis_deg"
_TRACKED = "obs_{name}_tracked"
_IMAGE = {
    "true": ("img_{name}_true_u_px", "img_{name}_true_v_px"),
    "det": ("img_{name}_det_u_px", "img_{name}_det_v_px"),
}
ImagePoint = Literal["true", "det"]  # the object's centre projected, or what perception detected

OBSTACLE_COLUMNS: dict[str, str] = {
    _SEPARATION: "distance between centres (truth)",
    _POSITION[0]: "obstacle north (truth)",
    _POSITION[1]: "obstacle east",
    _POSITION[2]: "obstacle down",
    _OFF_AXIS: "angle of its centre off the optical axis (truth; past 90 behind)",
    _TRACKED: "1 when it is in the controller's scene",
}


PERCEPTION_COLUMNS: dict[str, str] = {
    _IMAGE["true"][0]: "the object's true image point (its centre projected), px right of centre",
    _IMAGE["true"][1]: "px below centre",
    _IMAGE["det"][0]: "what perception detected (NaN: not detected)",
    _IMAGE["det"][1]: "",
}


@cache  # names are built every tick: once per object is enough
def separation_column(name: str) -> str:
    """The distance between the UAV's and obstacle ``name``'s centres (truth)."""
    return _SEPARATION.format(name=name)


@cache
def obstacle_position_columns(name: str) -> tuple[str, str, str]:
    """Obstacle ``name``'s north, east, down (truth)."""
    return tuple(c.format(name=name) for c in _POSITION)


@cache
def off_axis_column(name: str) -> str:
    return _OFF_AXIS.format(name=name)


@cache
def tracked_column(name: str) -> str:
    return _TRACKED.format(name=name)


@cache
def image_columns(name: str, point: ImagePoint) -> tuple[str, str]:
    """(u, v) of object ``name``'s true or detected image point ("destination" or an obstacle)."""
    return tuple(c.format(name=name) for c in _IMAGE[point])


def _names(template: str, keys: Iterable[str]) -> list[str]:
    """The object names of the keys that fit a template, in the keys' order."""
    head, tail = template.split("{name}")
    return [k[len(head) : len(k) - len(tail)] for k in keys if k.startswith(head) and k.endswith(tail)]


class Trace(Mapping):
    """A trace's columns (a run's, or trace.csv read back) by name, and its per-object
    groups by object name: ``trace.separation("o1")`` instead of ``trace["sep_o1_m"]``."""

    def __init__(self, columns: Mapping[str, np.ndarray]):
        self._columns = columns

    def __getitem__(self, key: str) -> np.ndarray:
        return self._columns[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._columns)

    def __len__(self) -> int:
        return len(self._columns)

    def obstacles(self) -> list[str]:
        """The obstacles the trace has a group of."""
        return _names(_SEPARATION, self._columns)

    def imaged(self) -> list[str]:
        """The objects whose image points the trace holds (perception's columns)."""
        return _names(_IMAGE["det"][0], self._columns)

    def separation(self, name: str) -> np.ndarray:
        return self._columns[separation_column(name)]

    def obstacle_position(self, name: str) -> np.ndarray:
        """(rows, 3): north, east, down."""
        return np.column_stack([self._columns[c] for c in obstacle_position_columns(name)])

    def off_axis(self, name: str) -> np.ndarray | None:
        """None in a trace without it (written before the column existed)."""
        return self._columns.get(off_axis_column(name))

    def tracked(self, name: str) -> np.ndarray | None:
        return self._columns.get(tracked_column(name))

    def image_point(self, name: str, point: ImagePoint) -> tuple[np.ndarray, np.ndarray]:
        u, v = image_columns(name, point)
        return self._columns[u], self._columns[v]


def columns(obstacle_names, plant_extras, perception_columns=()) -> tuple[str, ...]:
    """Base, the perception's (PERCEPTION_COLUMNS for the destination and each obstacle),
    one group per obstacle, the plant's."""
    per_obstacle = [c for n in obstacle_names for c in obstacle_columns(n)]
    return (*BASE_COLUMNS, *perception_columns, *per_obstacle, *plant_extras)


def obstacle_columns(name: str) -> tuple[str, ...]:
    """Obstacle ``name``'s group, in OBSTACLE_COLUMNS' order."""
    return tuple(c.format(name=name) for c in OBSTACLE_COLUMNS)
