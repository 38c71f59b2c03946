"""JSBSim adapter: loading an airframe (or a perturbed variant of it), trim,
and the linear model. With jsbsim_plant.py, the only code that speaks feet, knots and slugs.

Why our own trim: JSBSim's ``do_simple_trim`` does not converge on a 0.5 kg
airframe at 5 m/s (docs/design/conventions.md, "JSBSim"). We solve for angle of attack, elevator and
throttle with scipy's least squares on the accelerations that ``run_ic()``
computes with integration suspended. Each evaluation uses a fresh FGFDMExec,
because JSBSim's actuators take their input only on their first run; in a new
instance they start at the commanded value, so the residual is the
steady-state one (1.6 ms a model on these machines).
"""

from __future__ import annotations

import math
import os
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

os.environ.setdefault("JSBSIM_DEBUG", "0")  # no start-up banner for every FGFDMExec
import jsbsim
from scipy.optimize import least_squares

from harness.sim.geometry import body_to_ned

# JSBSim's own data (engines, systems) ships in its package; its default lookup searches only
# the interpreter's site folders and fails where jsbsim is on sys.path another way
JSBSIM_ROOT = str(Path(jsbsim.__file__).parent)
FT = 0.3048  # m per ft
SLUG = 14.5939029  # kg per slug
# The airframes are package data (aircraft/ in the source tree), so a wheel flies too; pip
# installs unpacked, so the resource is a real folder that JSBSim can read.
AIRCRAFT_DIR = Path(os.environ.get("HARNESS_AIRCRAFT_DIR", str(resources.files("harness.aircraft"))))


class AirframeError(ValueError):
    """The airframe cannot be loaded or trimmed where the scenario asks (exit 2)."""


@dataclass(frozen=True)
class Perturbation:
    """Airframe mismatch: scales and shifts applied to a generated copy of the model
    (mass, inertia, CG) or through its properties (aerodynamics, actuators)."""

    mass_scale: float = 1.0
    inertia_scale: float = 1.0
    cg_shift_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # body x forward, y right, z down
    lift_slope_scale: float = 1.0
    pitch_stiffness_scale: float = 1.0
    pitch_damping_scale: float = 1.0
    control_scale: float = 1.0
    servo_rate_scale: float = 1.0
    servo_lag_scale: float = 1.0

    @property
    def changes_model_file(self) -> bool:
        return self.mass_scale != 1.0 or self.inertia_scale != 1.0 or any(self.cg_shift_m)


@dataclass(frozen=True)
class Trim:
    airspeed_mps: float
    flight_path_rad: float
    alpha_rad: float
    elevator_norm: float
    throttle_norm: float
    residual: float  # largest |acceleration| left: m/s^2 or rad/s^2


def model_path(model: str, aircraft_dir: Path = AIRCRAFT_DIR) -> Path:
    path = Path(aircraft_dir) / model / f"{model}.xml"
    if not path.is_file():
        raise AirframeError(f"no aircraft file {path} (aircraft.model = {model!r})")
    return path


def write_variant(
    model: str, perturbation: Perturbation, folder: Path, aircraft_dir: Path = AIRCRAFT_DIR
) -> Path:
    """A copy of the model with mass, inertia and CG perturbed, in ``folder/<model>/``.
    The committed model is never edited."""
    tree = ET.parse(model_path(model, aircraft_dir))
    mb = tree.getroot().find("mass_balance")
    for tag in ("ixx", "iyy", "izz", "ixz"):
        el = mb.find(tag)
        if el is not None:
            el.text = f" {float(el.text) * perturbation.mass_scale * perturbation.inertia_scale:.8g} "
    empty = mb.find("emptywt")
    empty.text = f" {float(empty.text) * perturbation.mass_scale:.8g} "
    cg = mb.find("location[@name='CG']")
    if cg.get("unit", "IN") != "M":
        raise AirframeError(f"{model}: CG location must be given in M to be shifted")
    dx, dy, dz = perturbation.cg_shift_m  # body axes -> structural (x aft, z up)
    for axis, delta in (("x", -dx), ("y", dy), ("z", -dz)):
        el = cg.find(axis)
        el.text = f" {float(el.text) + delta:.8g} "
    out = Path(folder) / model
    out.mkdir(parents=True, exist_ok=True)
    tree.write(out / f"{model}.xml")
    return Path(folder)


def new_fdm(model: str, aircraft_dir: Path, dt_s: float) -> jsbsim.FGFDMExec:
    model_path(model, aircraft_dir)  # our message, not JSBSim's, for a missing file
    fdm = jsbsim.FGFDMExec(JSBSIM_ROOT)
    fdm.set_debug_level(0)
    fdm.set_aircraft_path(str(aircraft_dir))
    try:
        if not fdm.load_model(model):
            raise AirframeError(f"JSBSim could not load aircraft {model!r} from {aircraft_dir}")
    except jsbsim.BaseError as exc:  # XML errors and the like
        raise AirframeError(f"JSBSim could not load aircraft {model!r}: {exc}") from None
    fdm.set_dt(dt_s)
    return fdm


def apply_properties(fdm, perturbation: Perturbation) -> None:
    fdm["aero/scale/lift-slope"] = perturbation.lift_slope_scale
    fdm["aero/scale/pitch-stiffness"] = perturbation.pitch_stiffness_scale
    fdm["aero/scale/pitch-damping"] = perturbation.pitch_damping_scale
    fdm["aero/scale/control"] = perturbation.control_scale
    fdm["fcs/servo-rate-rad_sec"] = fdm["fcs/servo-rate-rad_sec"] * perturbation.servo_rate_scale
    fdm["fcs/servo-bandwidth-rad_sec"] = fdm["fcs/servo-bandwidth-rad_sec"] / perturbation.servo_lag_scale


def set_initial_conditions(
    fdm,
    *,
    alt_msl_m,
    airspeed_mps,
    flight_path_rad,
    heading_rad=0.0,
    alpha_rad=0.0,
    lat_deg=0.0,
    lon_deg=0.0,
    phi_rad=0.0,
    beta_rad=0.0,
    wind_ned_mps=(0.0, 0.0, 0.0),
):
    """Attitude (theta = alpha + gamma), then the ground velocity that gives the airspeed,
    alpha and beta in the given wind (JSBSim's airspeed IC would keep the ground speed)."""
    fdm["ic/lat-geod-deg"] = lat_deg
    fdm["ic/long-gc-deg"] = lon_deg
    fdm["ic/h-sl-ft"] = alt_msl_m / FT
    wn, we, _ = wind_ned_mps
    fdm["ic/vw-mag-fps"] = math.hypot(wn, we) / FT
    fdm["ic/vw-dir-deg"] = math.degrees(math.atan2(we, wn))  # where it blows to
    theta = alpha_rad + flight_path_rad
    fdm["ic/phi-rad"], fdm["ic/theta-rad"], fdm["ic/psi-true-rad"] = phi_rad, theta, heading_rad
    air_body = airspeed_mps * np.array(
        [
            math.cos(alpha_rad) * math.cos(beta_rad),
            math.sin(beta_rad),
            math.sin(alpha_rad) * math.cos(beta_rad),
        ]
    )
    ground = body_to_ned(phi_rad, theta, heading_rad) @ air_body + np.asarray(wind_ned_mps, float)
    fdm["ic/vn-fps"], fdm["ic/ve-fps"], fdm["ic/vd-fps"] = ground / FT
    fdm["ic/p-rad_sec"] = fdm["ic/q-rad_sec"] = fdm["ic/r-rad_sec"] = 0.0


def _accelerations(fdm) -> np.ndarray:
    """Body accelerations [udot, vdot, wdot] (m/s^2) and [pdot, qdot, rdot] (rad/s^2)."""
    return np.array(
        [
            fdm["accelerations/udot-ft_sec2"] * FT,
            fdm["accelerations/vdot-ft_sec2"] * FT,
            fdm["accelerations/wdot-ft_sec2"] * FT,
            fdm["accelerations/pdot-rad_sec2"],
            fdm["accelerations/qdot-rad_sec2"],
            fdm["accelerations/rdot-rad_sec2"],
        ]
    )


def steady_accelerations(
    model,
    aircraft_dir,
    perturbation,
    *,
    alt_msl_m,
    airspeed_mps,
    flight_path_rad,
    alpha_rad,
    elevator_norm,
    throttle_norm,
    dt_s=1 / 120,
) -> np.ndarray:
    fdm = new_fdm(model, aircraft_dir, dt_s)
    apply_properties(fdm, perturbation)
    set_initial_conditions(
        fdm,
        alt_msl_m=alt_msl_m,
        airspeed_mps=airspeed_mps,
        flight_path_rad=flight_path_rad,
        alpha_rad=alpha_rad,
    )
    fdm["fcs/elevator-cmd-norm"] = elevator_norm
    fdm["fcs/throttle-cmd-norm"] = throttle_norm
    fdm.run_ic()
    return _accelerations(fdm)


def trim(
    model: str,
    aircraft_dir: Path,
    perturbation: Perturbation,
    *,
    alt_msl_m: float,
    airspeed_mps: float,
    flight_path_rad: float,
    tolerance: float = 1e-4,
) -> Trim:
    """Straight, wings-level flight at the given airspeed and flight-path angle."""

    def residual(x):
        acc = steady_accelerations(
            model,
            aircraft_dir,
            perturbation,
            alt_msl_m=alt_msl_m,
            airspeed_mps=airspeed_mps,
            flight_path_rad=flight_path_rad,
            alpha_rad=x[0],
            elevator_norm=x[1],
            throttle_norm=x[2],
        )
        return acc[[0, 2, 4]]

    sol = least_squares(
        residual,
        x0=[math.radians(4.0), 0.0, 0.5],
        bounds=([math.radians(-10), -1.0, 0.0], [math.radians(20), 1.0, 1.0]),
        xtol=1e-12,
        ftol=1e-12,
        gtol=1e-12,
        diff_step=1e-6,
    )
    worst = float(np.max(np.abs(sol.fun)))
    result = Trim(airspeed_mps, flight_path_rad, float(sol.x[0]), float(sol.x[1]), float(sol.x[2]), worst)
    if worst > tolerance:
        raise AirframeError(
            f"cannot trim {model!r} at {airspeed_mps:g} m/s and {math.degrees(flight_path_rad):+.1f} deg "
            f"of flight path (largest acceleration left {worst:.3g}; alpha {math.degrees(sol.x[0]):.1f} deg, "
            f"elevator {sol.x[1]:+.2f}, throttle {sol.x[2]:.2f}): outside the airframe's envelope"
        )
    return result


def variant_dir(model: str, perturbation: Perturbation, aircraft_dir: Path = AIRCRAFT_DIR):
    """(folder to load from, temporary directory to clean up or None)."""
    if not perturbation.changes_model_file:
        return Path(aircraft_dir), None
    tmp = tempfile.TemporaryDirectory(prefix="harness-airframe-")
    return write_variant(model, perturbation, Path(tmp.name), aircraft_dir), tmp


LONGITUDINAL = ("u", "w", "q", "theta")
LATERAL = ("v", "p", "r", "phi")


@dataclass(frozen=True)
class LinearModel:
    """Body-axis small-perturbation model about a trim: x' = A x + B d, SI units.

    Longitudinal x = [u, w, q, theta], d = [elevator_norm, throttle_norm];
    lateral x = [v, p, r, phi], d = [aileron_norm, rudder_norm]. JSBSim derives
    alpha-dot from the accelerations it computes, so the alpha-dot terms are in:
    dq/dt = M_w w + M_wdot dw/dt + ... is what the differences see.
    """

    A_lon: np.ndarray
    B_lon: np.ndarray
    A_lat: np.ndarray
    B_lat: np.ndarray


def _body_accelerations(model, aircraft_dir, perturbation, alt_msl_m, state, controls, dt_s=1 / 120):
    fdm = new_fdm(model, aircraft_dir, dt_s)
    apply_properties(fdm, perturbation)
    fdm["ic/h-sl-ft"] = alt_msl_m / FT
    # attitude first: JSBSim keeps the velocity in the local frame when the attitude changes
    fdm["ic/phi-rad"], fdm["ic/theta-rad"], fdm["ic/psi-true-rad"] = state["phi"], state["theta"], 0.0
    for name, key, scale in (
        ("u", "ic/u-fps", 1 / FT),
        ("v", "ic/v-fps", 1 / FT),
        ("w", "ic/w-fps", 1 / FT),
        ("p", "ic/p-rad_sec", 1),
        ("q", "ic/q-rad_sec", 1),
        ("r", "ic/r-rad_sec", 1),
    ):
        fdm[key] = state[name] * scale
    for key, value in controls.items():
        fdm[key] = value
    fdm.run_ic()
    return _accelerations(fdm)


def _derivative(model, aircraft_dir, perturbation, alt_msl_m, state, controls):
    """x' for the full body state (u, v, w, p, q, r, phi, theta), from JSBSim's accelerations
    and the Euler-angle kinematics."""
    acc = _body_accelerations(model, aircraft_dir, perturbation, alt_msl_m, state, controls)
    phi, theta = state["phi"], state["theta"]
    q, r, p = state["q"], state["r"], state["p"]
    return {
        "u": acc[0],
        "v": acc[1],
        "w": acc[2],
        "p": acc[3],
        "q": acc[4],
        "r": acc[5],
        "theta": q * math.cos(phi) - r * math.sin(phi),
        "phi": p + math.tan(theta) * (q * math.sin(phi) + r * math.cos(phi)),
    }


def linearize(
    model: str, aircraft_dir: Path, perturbation: Perturbation, trim_point: Trim, alt_msl_m: float
) -> LinearModel:
    """Central differences of JSBSim's accelerations about the trim."""
    a, g = trim_point.alpha_rad, trim_point.flight_path_rad
    V = trim_point.airspeed_mps
    x0 = {
        "u": V * math.cos(a),
        "v": 0.0,
        "w": V * math.sin(a),
        "p": 0.0,
        "q": 0.0,
        "r": 0.0,
        "phi": 0.0,
        "theta": a + g,
    }
    c0 = {
        "fcs/elevator-cmd-norm": trim_point.elevator_norm,
        "fcs/throttle-cmd-norm": trim_point.throttle_norm,
        "fcs/aileron-cmd-norm": 0.0,
        "fcs/rudder-cmd-norm": 0.0,
    }
    f = lambda x, c: _derivative(model, aircraft_dir, perturbation, alt_msl_m, x, c)

    def jac(states, inputs):
        A = np.zeros((len(states), len(states)))
        B = np.zeros((len(states), len(inputs)))
        for j, name in enumerate(states):
            h = 1e-4 * (V if name in "uvw" else 1.0)
            plus, minus = f({**x0, name: x0[name] + h}, c0), f({**x0, name: x0[name] - h}, c0)
            A[:, j] = [(plus[s] - minus[s]) / (2 * h) for s in states]
        for j, key in enumerate(inputs):
            h = 1e-3
            plus, minus = f(x0, {**c0, key: c0[key] + h}), f(x0, {**c0, key: c0[key] - h})
            B[:, j] = [(plus[s] - minus[s]) / (2 * h) for s in states]
        return A, B

    A_lon, B_lon = jac(LONGITUDINAL, ("fcs/elevator-cmd-norm", "fcs/throttle-cmd-norm"))
    A_lat, B_lat = jac(LATERAL, ("fcs/aileron-cmd-norm", "fcs/rudder-cmd-norm"))
    return LinearModel(A_lon, B_lon, A_lat, B_lat)


@dataclass(frozen=True)
class Mode:
    name: str
    eigenvalue: complex

    @property
    def damping(self) -> float:
        return -self.eigenvalue.real / abs(self.eigenvalue) if abs(self.eigenvalue) > 0 else 1.0

    @property
    def natural_frequency_rad_s(self) -> float:
        return abs(self.eigenvalue)

    @property
    def time_to_double_s(self) -> float:
        return math.log(2) / self.eigenvalue.real if self.eigenvalue.real > 0 else math.inf


def modes(lin: LinearModel) -> dict[str, Mode]:
    """Short period, phugoid, roll, spiral and dutch roll from the linear model."""
    lon = sorted(np.linalg.eigvals(lin.A_lon), key=abs)
    lat = np.linalg.eigvals(lin.A_lat)
    out = {
        "phugoid": Mode("phugoid", complex(lon[0])),
        "short_period": Mode("short_period", complex(lon[-1])),
    }
    real = sorted((e for e in lat if abs(e.imag) < 1e-9), key=abs)
    cplx = [e for e in lat if abs(e.imag) >= 1e-9]
    if len(real) >= 2:
        out["spiral"] = Mode("spiral", complex(real[0]))
        out["roll"] = Mode("roll", complex(real[-1]))
    if cplx:
        out["dutch_roll"] = Mode("dutch_roll", complex(max(cplx, key=lambda e: e.imag)))
    return out
