"""Autopilot: the NMPC's accelerations [u_gamma, u_psi] (m/s^2) to elevator,
aileron, rudder and throttle by successive loop closure, at the JSBSim rate.

Lateral: the bank of a coordinated turn that gives the point-mass model's
lateral and vertical accelerations, phi_c = atan2(u_psi, u_gamma), tracked
with aileron (PI on bank; the airframe's own roll damping, L_p = -45 1/s, is
ample); rudder damps yaw about the turn's yaw rate (g/V) sin(phi) and drives
the sideslip to zero (P + I on beta).

Longitudinal: the flight-path rate of eq. (1), gamma_dot_c = (u_gamma - g cos
gamma)/V, is integrated into a flight-path reference gamma_r (held within
+-gamma_window of the flown gamma: anti-windup); the pitch-rate command is
the rate a coordinated turn at that gamma_dot needs plus k_gamma (gamma_r -
gamma), tracked with elevator (P + I on pitch rate). Airspeed is held with
throttle: PI on the airspeed error plus the thrust that climbing at gamma_r
needs (the energy-rate feed-forward of TECS).

Every integrator is clamped, every output is limited to [-1, 1] ([0, 1] for
throttle) around the trim values it starts from. Gains are derived in
docs/design/jsbsim.md from the airframe's linear model; ``gain_scale`` scales all of them
(a model-mismatch dimension).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from pydantic import BaseModel, ConfigDict, Field

from controllers.design_model import GRAVITY_MPS2

G = GRAVITY_MPS2  # one gravity for the design model, the plants and the autopilot


class AutopilotConfig(BaseModel):
    """The scenario's ``[autopilot]`` section."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)

    bank_limit_deg: float = Field(30.0, gt=0.0, lt=80.0, description="largest bank commanded")
    k_bank: float = Field(4.0, ge=0.0, description="aileron per rad of bank error")
    ki_bank: float = Field(0.3, ge=0.0, description="aileron per rad s")
    k_roll_rate: float = Field(0.0, ge=0.0, description="aileron per rad/s of roll rate")
    k_yaw_rate: float = Field(0.5, ge=0.0, description="rudder per rad/s of yaw-rate error")
    k_sideslip: float = Field(3.0, ge=0.0, description="rudder per rad of sideslip")
    k_aileron_rudder: float = Field(0.83, description="rudder per aileron: cancels adverse yaw, N_da/N_dr")
    k_roll_rate_rudder: float = Field(
        0.80, description="rudder per rad/s of roll rate: cancels N_p, N_p/N_dr"
    )
    k_turn_rudder: float = Field(0.82, description="rudder per rad/s of turn rate: holds N_r r, N_r/N_dr")
    k_yaw_rate_aileron: float = Field(
        0.25, description="aileron per rad/s of yaw rate: cancels L_r, L_r/L_da"
    )
    ki_sideslip: float = Field(1.0, ge=0.0, description="rudder per rad s of sideslip")
    k_gamma: float = Field(1.5, ge=0.0, description="pitch-rate command per rad of flight-path error, 1/s")
    gamma_window_deg: float = Field(
        5.0, gt=0.0, description="flight-path error beyond which the pitch-rate command saturates"
    )
    speed_protection: bool = Field(
        True, description="hold the flight-path reference inside what the power can sustain"
    )
    speed_protection_margin_deg: float = Field(
        0.5, ge=0.0, description="speed protection: kept this far inside the sustainable climb angle"
    )
    k_pitch_rate: float = Field(0.5, ge=0.0, description="elevator per rad/s of pitch-rate error")
    ki_pitch_rate: float = Field(2.0, ge=0.0, description="elevator per rad of integrated pitch-rate error")
    k_airspeed: float = Field(0.15, ge=0.0, description="throttle per m/s of airspeed error")
    ki_airspeed: float = Field(0.05, ge=0.0, description="throttle per m of integrated airspeed error")
    integrator_limit: float = Field(0.5, gt=0.0, description="largest integrator contribution (norm)")
    gain_scale: float = Field(1.0, gt=0.0, description="scales every gain (mismatch studies)")


@dataclass(frozen=True)
class Trim:
    """What the autopilot starts from: the trim commands and the airframe's thrust per throttle."""

    elevator_norm: float
    throttle_norm: float
    flight_path_rad: float
    thrust_per_throttle_n: float  # slope at the trim
    mass_kg: float
    thrust_idle_minus_trim_n: float  # T(0) - T(trim), at the trim airspeed
    thrust_full_minus_trim_n: float  # T(1) - T(trim)

    def steady_flight_path_range(self) -> tuple[float, float]:
        """Steepest descent and climb held at the trim airspeed, power off and full power:
        W sin(gamma) = T - D with the trim's drag D = T_trim - W sin(gamma_trim)."""
        weight = self.mass_kg * G
        excess_idle, excess_full = self.thrust_idle_minus_trim_n, self.thrust_full_minus_trim_n
        base = math.sin(self.flight_path_rad)
        return (
            math.asin(max(-1.0, base + excess_idle / weight)),
            math.asin(min(1.0, base + excess_full / weight)),
        )


@dataclass(frozen=True)
class Surfaces:
    elevator_norm: float
    aileron_norm: float
    rudder_norm: float
    throttle_norm: float
    bank_cmd_rad: float
    gamma_dot_cmd_rad_s: float


@njit(cache=True)
def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


@njit(cache=True)
def _pi(proportional: float, integral: float, increment: float, limit: float, lo: float, hi: float):
    """Output and integrator of a PI law with clamping and conditional integration:
    the integrator does not grow while the output is saturated in its direction."""
    candidate = _clip(integral + increment, -limit, limit)
    output = proportional + candidate
    if (output > hi and increment > 0.0) or (output < lo and increment < 0.0):
        candidate = integral
    return _clip(proportional + candidate, lo, hi), candidate


@njit(cache=True)
def autopilot_law(g, u_gamma, u_psi, airspeed, gamma, phi, p, q, r, beta, state, dt):
    """One step of the autopilot (the module's docstring) on plain floats, compiled: JSBSim's
    rate makes it the hottest loop of a run. ``g`` is ``Autopilot.gains`` (``autopilot_gains``),
    ``state`` (gamma_ref, i_bank, i_sideslip, i_pitch_rate, i_airspeed). Returns elevator,
    aileron, rudder, throttle, the bank command, the flight-path rate command and the new state."""
    (  # autopilot_gains, in its order (a test holds the two together)
        bank_limit_rad,
        k_bank,
        ki_bank,
        k_roll_rate,
        k_yaw_rate_aileron,
        k_aileron_rudder,
        k_roll_rate_rudder,
        k_turn_rudder,
        k_yaw_rate,
        k_sideslip,
        ki_sideslip,
        gamma_window_rad,
        speed_protection,
        gamma_ref_low_rad,
        gamma_ref_high_rad,
        k_gamma,
        k_pitch_rate,
        ki_pitch_rate,
        k_airspeed,
        ki_airspeed,
        integrator_limit,
        elevator_trim,
        throttle_trim,
        flight_path_trim_rad,
        weight_n,
        airspeed_cmd_mps,
        thrust_per_throttle_n,
    ) = g
    gamma_ref0, i_bank0, i_beta0, i_q0, i_v0 = state
    lim = integrator_limit
    V = max(airspeed, 1.0)

    # lateral: bank for the commanded turn; rudder coordinates
    phi_c = _clip(math.atan2(u_psi, u_gamma), -bank_limit_rad, bank_limit_rad)
    e_phi = phi_c - phi
    aileron, i_bank = _pi(
        k_bank * e_phi - k_roll_rate * p - k_yaw_rate_aileron * r,
        i_bank0,
        ki_bank * e_phi * dt,
        lim,
        -1.0,
        1.0,
    )
    r_turn = G * math.sin(phi) / V
    # positive rudder yaws the nose left (C_n_dr < 0); the interconnect cancels the yaw
    # that aileron and roll rate make (N_da, N_p < 0) so that the turn starts coordinated
    interconnect = -k_aileron_rudder * aileron - k_roll_rate_rudder * p - k_turn_rudder * r_turn
    rudder, i_beta = _pi(
        interconnect + k_yaw_rate * (r - r_turn) - k_sideslip * beta,
        i_beta0,
        -ki_sideslip * beta * dt,
        lim,
        -1.0,
        1.0,
    )

    # longitudinal: flight-path rate of eq. (1) through a flight-path reference
    gamma_dot_c = (u_gamma - G * math.cos(gamma)) / V
    integrated = gamma_ref0 + gamma_dot_c * dt
    gamma_ref = _clip(integrated, gamma - gamma_window_rad, gamma + gamma_window_rad)
    if speed_protection != 0.0:  # a descent steeper than the power-off glide gains speed
        gamma_ref = _clip(gamma_ref, gamma_ref_low_rad, gamma_ref_high_rad)
        gamma_dot_c = gamma_dot_c if gamma_ref == integrated else 0.0
    q_turn = G * math.sin(phi) * math.tan(phi) / V
    q_c = gamma_dot_c * math.cos(phi) + q_turn + k_gamma * (gamma_ref - gamma)
    e_q = q_c - q
    # negative elevator is nose up
    elevator, i_q = _pi(elevator_trim - k_pitch_rate * e_q, i_q0, -ki_pitch_rate * e_q * dt, lim, -1.0, 1.0)

    # airspeed with throttle, plus the thrust for the climb angle (energy rate)
    e_v = airspeed_cmd_mps - airspeed
    climb = weight_n * (math.sin(gamma_ref) - math.sin(flight_path_trim_rad)) / thrust_per_throttle_n
    throttle, i_v = _pi(throttle_trim + climb + k_airspeed * e_v, i_v0, ki_airspeed * e_v * dt, lim, 0.0, 1.0)
    return elevator, aileron, rudder, throttle, phi_c, gamma_dot_c, (gamma_ref, i_bank, i_beta, i_q, i_v)


def autopilot_gains(config: AutopilotConfig, trim: Trim, airspeed_cmd_mps: float) -> dict[str, float]:
    """Every number ``autopilot_law`` uses, by name and in the order it unpacks them: the gains
    times gain_scale where the law scales them, the limits, the trim and the commanded airspeed."""
    c, k = config, config.gain_scale
    low, high = trim.steady_flight_path_range()
    margin = math.radians(c.speed_protection_margin_deg)
    return {
        "bank_limit_rad": math.radians(c.bank_limit_deg),
        "k_bank": k * c.k_bank,
        "ki_bank": k * c.ki_bank,
        "k_roll_rate": k * c.k_roll_rate,
        "k_yaw_rate_aileron": c.k_yaw_rate_aileron,
        "k_aileron_rudder": c.k_aileron_rudder,
        "k_roll_rate_rudder": c.k_roll_rate_rudder,
        "k_turn_rudder": c.k_turn_rudder,
        "k_yaw_rate": k * c.k_yaw_rate,
        "k_sideslip": k * c.k_sideslip,
        "ki_sideslip": k * c.ki_sideslip,
        "gamma_window_rad": math.radians(c.gamma_window_deg),
        "speed_protection": float(c.speed_protection),
        "gamma_ref_low_rad": low + margin,
        "gamma_ref_high_rad": high - margin,
        "k_gamma": k * c.k_gamma,
        "k_pitch_rate": k * c.k_pitch_rate,
        "ki_pitch_rate": k * c.ki_pitch_rate,
        "k_airspeed": k * c.k_airspeed,
        "ki_airspeed": k * c.ki_airspeed,
        "integrator_limit": c.integrator_limit,
        "elevator_trim": trim.elevator_norm,
        "throttle_trim": trim.throttle_norm,
        "flight_path_trim_rad": trim.flight_path_rad,
        "weight_n": trim.mass_kg * G,
        "airspeed_cmd_mps": airspeed_cmd_mps,
        "thrust_per_throttle_n": trim.thrust_per_throttle_n,
    }


class Autopilot:
    def __init__(self, config: AutopilotConfig, trim: Trim, airspeed_cmd_mps: float):
        self.gains = np.array(list(autopilot_gains(config, trim, airspeed_cmd_mps).values()))

    @staticmethod
    def initial_state(gamma_rad: float) -> tuple[float, float, float, float, float]:
        """``autopilot_law``'s state: the flight-path reference at the flown gamma, integrators empty."""
        return (gamma_rad, 0.0, 0.0, 0.0, 0.0)
