"""A failed run's explanation: what failed, when, and the circumstances that
explain it, in a flight-test engineer's words, derived from the trace and the
truth alone (nothing here changes a verdict).

Each failed requirement has a function that returns its sentences; the
outcome's failure comes first, then at most one sentence for each further
failure: three sentences, unless more than two requirements fail (each is named)."""

from __future__ import annotations

import numpy as np

from harness.plants.sections import plants_reading
from harness.sim.trace_schema import Trace, separation_column
from harness.verdict.margins import closest_approach_m, segment_distances
from harness.verdict.summary import Outcome
from harness.verdict.wind import along_and_cross, crosswind_limit_mps, ground_speed_along_mps, wind_to_ned

_LOOKBACK_S = 30.0  # the history a collision is explained by
_CONSTANT_BEARING_DEG = 3.0  # drift of the off-axis angle below which a bearing is "near-constant"
_TURNING_FRACTION = 0.25  # |u_psi| above this share of the box counts as turning


def _wind(summary, scenario) -> str:
    """The air the run flew: the turbulence only where its plant flies it."""
    w = scenario.wind
    turbulent = w.turbulence != "none" and summary.plant in plants_reading("wind.turbulence")
    if w.speed_mps <= 0.0:
        return f"in {w.turbulence} turbulence with no steady wind" if turbulent else "in still air"
    text = f"in a {w.speed_mps:.3g} m/s wind from {w.direction_deg % 360:.0f} deg"
    return text + (f" with {w.turbulence} turbulence" if turbulent else "")


def _at(trace: dict, key: str, k: int, default: float = 0.0) -> float:
    column = trace.get(key)
    return float(column[min(k, len(column) - 1)]) if column is not None and len(column) else default


def _row_at(trace: dict, time_s: float) -> int:
    """The trace row (control tick) at or before ``time_s``: the truth is sampled finer."""
    return max(0, int(np.searchsorted(trace["t_s"], time_s, side="right")) - 1)


def _ground_speed_mps(truth) -> np.ndarray:
    return np.linalg.norm(np.diff(truth.uav_ned_m, axis=0), axis=1) / np.maximum(np.diff(truth.time_s), 1e-9)


def collision(summary, trace, truth, scenario) -> list[str]:
    margins = summary.robustness.no_collision_by_obstacle_m
    name = min(margins, key=margins.get)
    obstacle = next(o for o in scenario.obstacles if o.name == name)
    d_min, k = closest_approach_m(truth.uav_ned_m, truth.obstacles_ned_m[name])
    t_hit = float(truth.time_s[min(k + 1, len(truth.time_s) - 1)])
    verb = "hit" if d_min < obstacle.radius_m else "came within"
    sentences = [
        f"It {verb} '{name}' (radius {obstacle.radius_m:g} m, closest {d_min:.2f} m between centres) "
        f"at t = {t_hit:.1f} s, {_wind(summary, scenario)}."
    ]
    nav = navigation(trace, scenario, t_hit - 5.0, None, "5 s before")
    if nav is not None:
        sentences.append(nav)
    t = trace["t_s"]
    window = (t >= t_hit - _LOOKBACK_S) & (t <= t_hit)
    columns = Trace(trace)
    off = columns.off_axis(name)
    gate = scenario.nmpc.los_threshold_deg
    if off is not None and window.any():
        in_front = window & (off < 90.0)
        seen = columns.tracked(name)
        seen = np.ones_like(t) if seen is None else seen  # a trace from before the column
        span = float(t_hit - t[window][0])
        if not np.any(seen[window] > 0):
            sentences.append(
                f"The controller had no track of it in the {span:.0f} s before: it was outside the "
                f"camera's view or not detected."
            )
        elif in_front.any():
            lo, hi = float(off[in_front].min()), float(off[in_front].max())
            depth = columns.separation(name) * np.cos(np.radians(off))  # its camera-frame depth
            inside = (t <= t_hit) & (off < gate) & (depth < scenario.nmpc.depth_threshold_m)  # whole run
            if not (in_front & (off < gate)).any():
                bearing = ", on a near-constant bearing" if hi - lo < _CONSTANT_BEARING_DEG else ""
                sentences.append(
                    f"Over the {span:.0f} s before, it stayed {lo:.1f}-{hi:.1f} deg off the image centre, "
                    f"outside the {gate:g} deg gate of eq. (26){bearing}, so the threat term barely saw it."
                )
            elif inside.any():
                k_in = int(np.argmax(inside))
                sep = _at(trace, separation_column(name), k_in)
                sentences.append(
                    f"It entered eq. (26)'s gate ({gate:g} deg, {scenario.nmpc.depth_threshold_m:g} m) at "
                    f"t = {t[k_in]:.1f} s, {t_hit - t[k_in]:.1f} s before the hit, {sep:.0f} m away."
                )
            else:
                sentences.append(
                    f"It came within {gate:g} deg of the image centre only farther than eq. (26)'s "
                    f"{scenario.nmpc.depth_threshold_m:g} m."
                )
    sentences.append(_avoidance(trace, scenario, window, t_hit))
    return sentences


def _avoidance(trace, scenario, window, t_hit) -> str:
    t, threat, up = trace["t_s"], trace["threat"], np.abs(trace["u_psi_cmd"])
    limit = scenario.requirements.u_psi_max_mps2
    turn = float(up[window].max()) if window.any() else 0.0
    active = window & (threat > 0.0)
    if not active.any():
        return (
            f"The threat term stayed zero until the hit; the turn command reached {turn:.2f} m/s^2 at most."
        )
    t0 = float(t[active][0])
    hard = ", the limit" if turn >= limit - 1e-6 else f" of the {limit:g} allowed"
    return (
        f"Avoidance started at t = {t0:.1f} s, {t_hit - t0:.1f} s before the hit, and turned at most "
        f"{turn:.2f} m/s^2{hard}."
    )


def not_reached(summary, trace, truth, scenario) -> list[str]:
    dest = np.asarray(scenario.destination.position_m, float)
    radius = scenario.destination.arrival_radius_m
    d = segment_distances(truth.uav_ned_m, np.broadcast_to(dest, truth.uav_ned_m.shape))
    k = int(np.argmin(d))
    t_min, end = float(truth.time_s[k]), float(truth.time_s[-1])
    crab = _at(trace, "crab_deg", _row_at(trace, t_min))
    r_end = float(np.linalg.norm(truth.uav_ned_m[-1] - dest))
    if summary.outcome is not Outcome.TIMEOUT:
        nav = navigation(trace, scenario, t_min, float(d[k]), "at its closest approach")
        return [
            f"It did not reach the destination: closest {d[k]:.1f} m at t = {t_min:.1f} s.",
            *([nav] if nav else []),
        ]
    tail = truth.time_s >= end - 10.0
    closing = -np.polyfit(truth.time_s[tail], np.linalg.norm(truth.uav_ned_m[tail] - dest, axis=1), 1)[0]
    ground = _ground_speed_mps(truth)
    if closing > 0.1 and k >= len(d) - 2:
        return [
            f"It was still {r_end:.0f} m from the destination and closing at {closing:.1f} m/s when the run "
            f"ended at {end:g} s: too slow to arrive in time, {_wind(summary, scenario)}.",
            f"Its ground speed averaged {ground.mean():.1f} m/s at {scenario.uav.airspeed_mps:g} m/s airspeed "
            f"(at that closing rate it needed about {r_end / closing:.0f} s more); {_time_needed(truth, scenario)}",
        ]
    if k == 0:  # e.g. blown away from it: a wind stronger than the airspeed
        return [
            f"It never came closer to the destination than at the start ({d[k]:.0f} m), "
            f"{_wind(summary, scenario)}; it was {r_end:.0f} m away when the run ended at {end:g} s.",
            _first_upper(_time_needed(truth, scenario)),
        ]
    sentences = [
        f"It passed {d[k]:.1f} m from the destination (arrival radius {radius:g} m) at t = {t_min:.1f} s "
        f"with a crab angle of {abs(crab):.0f} deg, {_wind(summary, scenario)}."
    ]
    nav = navigation(trace, scenario, t_min, float(d[k]), "at its closest approach")
    if nav is not None:
        sentences.append(nav)
    after = trace["t_s"] > t_min
    worst = np.maximum(np.abs(trace["dest_lat_deg"]), np.abs(trace["dest_lon_deg"]))
    lost = after & (trace["dest_visible"] == 0) if "dest_visible" in trace else after & (worst > 25.0)
    turned = np.abs(np.diff(np.unwrap(np.radians(trace["psi_deg"][after])))).sum() if after.sum() > 1 else 0.0
    if np.degrees(turned) > 300.0:
        what = f"then orbited, turning through {np.degrees(turned):.0f} deg without closing in"
    elif lost.any():
        t_lost = float(trace["t_s"][lost][0])
        what = f"lost the destination from view at t = {t_lost:.1f} s and flew on"
    else:
        what = "kept it in view but did not come back to it"
    sentences.append(f"It {what}; it was {r_end:.0f} m away when the run ended at {end:g} s.")
    return sentences


_NAV_SHARE = 0.3  # a navigation error of this share of the miss (or more) is named as a cause
_NAV_MARKER_PX = 15.0  # a flight-path marker moved this far by the attitude error is named
_COMPASS = ("north", "north-east", "east", "south-east", "south", "south-west", "west", "north-west")


def _nav_source(scenario) -> str:
    """The configured error that dominates the position estimate's."""
    n = scenario.navigation
    sources = {"the GPS bias": n.gps_bias_m, "the GPS noise": n.gps_noise_m / 3.0}  # noise averages out
    if n.gps_dropout_rate > 0.0:
        sources["a GPS dropout"] = n.gps_dropout_rate * 10.0
    return max(sources, key=sources.get)


def _uses_marker(scenario) -> bool:
    """The law steers by the camera-relative attitude (the flight-path marker), not the image centre."""
    nmpc = scenario.nmpc
    return not (nmpc.threat == "paper" and nmpc.los_reference == "image")


def navigation(trace, scenario, time_s: float, miss_m: float | None, what: str) -> str | None:
    """A sentence naming the navigation where its error at ``time_s`` explains the failure: a
    position error of at least _NAV_SHARE of ``miss_m`` (the closest distance to the destination),
    or an attitude error that moved the flight-path marker of a law that steers by it."""
    if "nav_pos_err_m" not in trace:
        return None
    k = _row_at(trace, time_s)
    n, e, d = (_at(trace, f"nav_pos_err_{c}_m", k) for c in "ned")
    horizontal = float(np.hypot(n, e))
    if miss_m is not None and horizontal >= _NAV_SHARE * max(miss_m, 1e-9) and horizontal >= 1.0:
        direction = _COMPASS[int(round(np.degrees(np.arctan2(e, n)) % 360 / 45.0)) % 8]
        share = "mostly" if horizontal >= 0.5 * miss_m else "partly"
        return (
            f"The navigation solution was {horizontal:.1f} m {direction} of the truth {what}; "
            f"the miss of {miss_m:.1f} m is {share} {_nav_source(scenario)}."
        )
    att = _at(trace, "nav_att_err_deg", k)
    moved_px = scenario.camera.focal_px * float(np.tan(np.radians(att)))
    if _uses_marker(scenario) and moved_px >= _NAV_MARKER_PX:
        return (
            f"The camera-relative attitude was {att:.1f} deg off {what}, which moved the flight-path "
            f"marker the law steers by up to {moved_px:.0f} px."
        )
    return None


def _first_upper(clause: str) -> str:
    return clause[:1].upper() + clause[1:]


def _time_needed(truth, scenario) -> str:
    """Wind or guidance: could a straight flight in this wind have arrived within the duration?
    (A clause, to end a sentence.)"""
    dest = np.asarray(scenario.destination.position_m, float)
    start = truth.uav_ned_m[0]
    line = (dest - start)[:2]
    distance = float(np.linalg.norm(line))
    along, cross = along_and_cross(wind_to_ned(scenario.wind.speed_mps, scenario.wind.direction_deg), line)
    v_ground = ground_speed_along_mps(scenario.uav.airspeed_mps, along, cross)
    duration = scenario.duration_s
    if v_ground * duration < distance:
        return (
            f"no law could have arrived: a straight flight from the start makes {v_ground:.1f} m/s over "
            f"ground in this wind, {v_ground * duration:.0f} m in {duration:g} s, and the destination was "
            f"{distance:.0f} m away (it needed {distance / duration:.1f} m/s): the wind and the mission's "
            "duration, not the guidance."
        )
    flown = float(np.linalg.norm(np.diff(truth.uav_ned_m[:, :2], axis=0), axis=1).sum())
    return (
        f"a straight flight in this wind makes {v_ground:.1f} m/s over ground and would have arrived at "
        f"t = {distance / v_ground:.0f} s: the guidance lost the time (it flew {flown:.0f} m over ground "
        f"for a straight line of {distance:.0f} m)."
    )


def _crosswind(trace, k, scenario, bound_deg) -> str:
    """The crosswind across the line to the destination and the one at which a track pointing at
    the destination puts it bound_deg off a body-fixed camera's centre."""
    dest = np.asarray(scenario.destination.position_m, float)
    line = dest[:2] - np.array([_at(trace, "x_m", k), _at(trace, "y_m", k)])
    _, cross = along_and_cross(wind_to_ned(scenario.wind.speed_mps, scenario.wind.direction_deg), line)
    limit = crosswind_limit_mps(scenario.uav.airspeed_mps, bound_deg)
    return (
        f"a crosswind of {abs(cross):.2g} m/s (from {limit:.2g} m/s on, a track pointed at the destination "
        f"puts it beyond +-{bound_deg:g} deg of the image centre)"
    )


def visibility(summary, trace, truth, scenario) -> list[str]:
    bound = scenario.requirements.visibility_deg
    judged = trace["dest_range_m"] > scenario.destination.terminal_range_m
    lat, lon = np.abs(trace["dest_lat_deg"]), np.abs(trace["dest_lon_deg"])
    worst = np.where(judged, np.maximum(lat, lon), -np.inf)
    t = trace["t_s"]
    k1, kw = int(np.argmax(worst > bound)), int(np.argmax(worst))
    axis = "lateral" if lat[kw] >= lon[kw] else "longitudinal"
    reasons = ["already at the start of the run"] if k1 == 0 else []
    if np.any(trace["threat"][max(0, kw - 40) : kw + 1] > 0.0):
        reasons.append("while the law was turning away from an obstacle")
    crab = _at(trace, "crab_deg", kw)
    if abs(crab) > 5.0:
        reasons.append(f"in a {abs(crab):.0f} deg crab, {_crosswind(trace, kw, scenario, bound)}")
    bank = _at(trace, "phi_deg", kw)
    if abs(bank) > 15.0:
        reasons.append(f"banked {abs(bank):.0f} deg")
    why = " and ".join(reasons) or "with no obstacle, crab or bank to explain it"
    return [
        f"The destination left the +-{bound:g} deg valid area at t = {t[k1]:.1f} s and reached "
        f"{worst[kw]:.1f} deg ({axis}) at t = {t[kw]:.1f} s, {why}."
    ]


def diverged(summary, trace, truth, scenario) -> list[str]:
    end = float(truth.time_s[-1])
    span = min(5.0, end)
    recent = trace["t_s"] >= end - span
    parts = [f"bank up to {np.abs(trace['phi_deg'][recent]).max():.0f} deg"]
    parts.append(f"airspeed down to {trace['airspeed_mps'][recent].min():.2f} m/s")
    if "alpha_deg" in trace:
        parts.append(f"angle of attack up to {trace['alpha_deg'][recent].max():.1f} deg")
    limit = scenario.requirements.u_psi_max_mps2
    share = float(np.mean(np.abs(trace["u_psi_cmd"][recent]) >= limit - 1e-6))
    if share > 0:
        parts.append(f"the turn command at its limit {100 * share:.0f} % of the time")
    reason = summary.reason.removeprefix("left the flight envelope: ")
    return [
        f"It left the flight envelope ({reason}), {_wind(summary, scenario)}.",
        f"In the {span:.2g} s before: {', '.join(parts)}.",
    ]


def input_bounds(summary, trace, truth, scenario) -> list[str]:
    req = scenario.requirements
    ug, up = trace["u_gamma_cmd"], trace["u_psi_cmd"]
    excess = np.maximum.reduce(
        [req.u_gamma_min_mps2 - ug, ug - req.u_gamma_max_mps2, np.abs(up) - req.u_psi_max_mps2]
    )
    k = int(np.argmax(excess > 1e-9))
    return [
        f"It issued inputs outside the mission's box from t = {trace['t_s'][k]:.1f} s, by up to "
        f"{excess.max():.3f} m/s^2 (box: u_gamma {req.u_gamma_min_mps2:g}-{req.u_gamma_max_mps2:g}, "
        f"|u_psi| {req.u_psi_max_mps2:g} m/s^2)."
    ]


def solver(summary, trace, truth, scenario) -> list[str]:
    bad = trace["status"] == "nonfinite"
    return [
        f"{int(bad.sum())} of {len(bad)} solves returned a non-finite result, the first at "
        f"t = {trace['t_s'][np.argmax(bad)]:.1f} s."
    ]


_BY_REQUIREMENT = {
    "no_collision": collision,
    "reached": not_reached,
    "visibility": visibility,
    "input_bounds": input_bounds,
    "solver": solver,
}


def explain(summary, trace: dict, truth, scenario) -> str:
    """One to three sentences on why ``summary`` failed ("" when it passed)."""
    if summary.passed:
        return ""
    if summary.errored:
        return f"The run did not complete: {summary.reason}."
    failed = summary.failed_requirements
    if summary.outcome is Outcome.DIVERGED:
        first = diverged
    elif summary.outcome is Outcome.COLLISION or "no_collision" in failed:
        first = collision
    else:
        first = _BY_REQUIREMENT[failed[0]]
    further = [
        _BY_REQUIREMENT[name]
        for name in failed
        if _BY_REQUIREMENT[name] is not first and not (name == "reached" and first in (collision, diverged))
    ]
    sentences = first(summary, trace, truth, scenario)[: max(1, 3 - len(further))]
    return " ".join(sentences + [f(summary, trace, truth, scenario)[0] for f in further])
