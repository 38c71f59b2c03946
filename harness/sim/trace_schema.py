"""The trace's columns (trace.csv, one row per control step; CONTRACTS.md "trace.csv").
Every row of a run has the same columns: these, one group per obstacle, then the
plant's own (``PlantState.extras``, e.g. the JSBSim surfaces)."""

from __future__ import annotations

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

OBSTACLE_COLUMNS: dict[str, str] = {
    "sep_{name}_m": "distance between centres (truth)",
    "obs_{name}_x_m": "obstacle north (truth)",
    "obs_{name}_y_m": "obstacle east",
    "obs_{name}_z_m": "obstacle down",
    "obs_{name}_offaxis_deg": "angle of its centre off the optical axis (truth; past 90 behind)",
    "obs_{name}_tracked": "1 when it is in the controller's scene",
}


PERCEPTION_COLUMNS: dict[str, str] = {
    "img_{name}_true_u_px": "the object's true image point (its centre projected), px right of centre",
    "img_{name}_true_v_px": "px below centre",
    "img_{name}_det_u_px": "what perception detected (NaN: not detected)",
    "img_{name}_det_v_px": "",
}


def columns(obstacle_names, plant_extras, perception_columns=()) -> tuple[str, ...]:
    """Base, the perception's (PERCEPTION_COLUMNS for the destination and each obstacle),
    one group per obstacle, the plant's."""
    per_obstacle = [c.format(name=n) for n in obstacle_names for c in OBSTACLE_COLUMNS]
    return (*BASE_COLUMNS, *perception_columns, *per_obstacle, *plant_extras)
