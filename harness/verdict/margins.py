"""Signed robustness margins in physical units (docs/concepts/verdicts.md, "Margins"), each >= 0 exactly where its requirement holds. Pure functions
of the truth: positions at the plant's own (sub)steps (point-mass: RK4 steps of
at most 0.05 s; JSBSim: its 120 Hz or faster steps), the motion between two
samples taken as linear. A chord of h seconds departs from the true path by at
most a h^2 / 8 (a: the acceleration across the path): 0.1 mm for 0.35 m/s^2 at
0.05 s, so nothing is missed between samples whatever the camera rate."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from harness.verdict.requirements import overall

_BOUND_SNAP = 1e-9  # an input clipped to the box edge lands within rounding of it: on the edge


def segment_distances(a_m: np.ndarray, b_m: np.ndarray) -> np.ndarray:
    """Smallest distance between two points moving linearly from sample k to k+1, for
    every interval k ((n, 3) arrays in; n - 1 distances out; one sample: its distance)."""
    a_m, b_m = np.asarray(a_m, float), np.asarray(b_m, float)
    r = b_m - a_m
    if len(r) < 2:
        return np.linalg.norm(r, axis=1)
    r0, dr = r[:-1], r[1:] - r[:-1]
    dd = np.einsum("ij,ij->i", dr, dr)
    with np.errstate(invalid="ignore", divide="ignore"):
        tau = np.where(dd > 0.0, -np.einsum("ij,ij->i", r0, dr) / np.where(dd > 0, dd, 1.0), 0.0)
    tau = np.clip(tau, 0.0, 1.0)
    return np.linalg.norm(r0 + tau[:, None] * dr, axis=1)


def closest_approach_m(a_m: np.ndarray, b_m: np.ndarray) -> tuple[float, int]:
    """Closest approach over the run and the interval (sample index) where it happens."""
    d = segment_distances(a_m, b_m)
    k = int(np.argmin(d))
    return float(d[k]), k


def no_collision_margins(uav_ned_m, obstacles_ned_m: dict[str, np.ndarray], radii_m: dict[str, float]):
    """Per obstacle: the smallest distance from the UAV to its surface (centre distance - radius)."""
    return {
        name: closest_approach_m(uav_ned_m, pos)[0] - radii_m[name] for name, pos in obstacles_ned_m.items()
    }


def visibility_margin_deg(lat_deg, lon_deg, judged, bound_deg: float) -> float:
    """The smallest ``bound - |LOS|`` over the judged samples. The LOS is the true one
    (atan2: a destination outside the image counts by how far outside it is, one behind
    the camera past 90 deg). Nothing judged: the full bound."""
    judged = np.asarray(judged, bool)
    if not judged.any():
        return float(bound_deg)
    worst = np.maximum(np.abs(np.asarray(lat_deg)[judged]), np.abs(np.asarray(lon_deg)[judged]))
    return float(bound_deg - worst.max())


def reached_margin_m(uav_ned_m, destination_ned_m, arrival_radius_m: float, arrived: bool) -> float:
    """Arrival radius minus the closest approach to the destination. A run ends on arrival,
    so for one that arrived the closest approach is that of its final track, the last
    interval extended forward: how centrally it arrived, not how far it had got inside."""
    uav = np.asarray(uav_ned_m, float)
    dest = np.asarray(destination_ned_m, float)
    d = closest_approach_m(uav, np.broadcast_to(dest, uav.shape))[0]
    if arrived and len(uav) >= 2:
        step, r = uav[-1] - uav[-2], dest - uav[-1]
        ahead = max(0.0, float(r @ step) / float(step @ step)) if step @ step > 0 else 0.0
        d = min(d, float(np.linalg.norm(r - ahead * step)))
    return float(arrival_radius_m - d)


def input_margin_mps2(u_gamma_mps2, u_psi_mps2, box) -> float:
    """Smallest distance of an issued input to the edge of the mission's box, negative
    outside it. ``box``: (u_gamma_min, u_gamma_max, u_psi_max) in m/s^2."""
    ug, up = np.asarray(u_gamma_mps2, float), np.asarray(u_psi_mps2, float)
    if ug.size == 0:
        return float(min(box[1] - box[0], 2 * box[2]) / 2)
    lo, hi, psi_max = box
    m = float(np.min(np.minimum(np.minimum(ug - lo, hi - ug), psi_max - np.abs(up))))
    return 0.0 if abs(m) < _BOUND_SNAP else m


@dataclass(frozen=True)
class Truth:
    """What the run's margins are computed from: the positions at the plant's own (sub)steps
    from the start to the final state (a non-finite one left out), m samples."""

    time_s: np.ndarray  # (m,)
    uav_ned_m: np.ndarray  # (m, 3)
    obstacles_ned_m: dict[str, np.ndarray]  # name -> (m, 3)


def robustness(truth: Truth, trace: dict, scenario, arrived: bool) -> dict:
    """The ``robustness`` block of summary.json; ``arrived``: the run ended on arrival."""
    req = scenario.requirements
    per_obstacle = no_collision_margins(
        truth.uav_ned_m, truth.obstacles_ned_m, {o.name: o.radius_m for o in scenario.obstacles}
    )
    judged = trace["dest_range_m"] > scenario.destination.terminal_range_m  # erratum 10
    margins = {
        "no_collision_m": min(per_obstacle.values()) if per_obstacle else None,
        "visibility_deg": visibility_margin_deg(
            trace["dest_lat_deg"], trace["dest_lon_deg"], judged, req.visibility_deg
        ),
        "reached_m": reached_margin_m(
            truth.uav_ned_m, scenario.destination.position_m, scenario.destination.arrival_radius_m, arrived
        ),
        "input_bounds_mps2": input_margin_mps2(
            trace["u_gamma_cmd"],
            trace["u_psi_cmd"],
            (req.u_gamma_min_mps2, req.u_gamma_max_mps2, req.u_psi_max_mps2),
        ),
    }
    return {**margins, "overall": overall(margins), "no_collision_by_obstacle_m": per_obstacle}
