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
throttle) around the trim values it starts from. Gains are derived in the
README from the airframe's linear model; ``gain_scale`` scales all of them
(a model-mismatch dimension).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pydantic import BaseModel, ConfigDict, Field

from controllers.design_model import GRAVITY_MPS2

G = GRAVITY_MPS2  # one gravity for the design model, the plants and the autopilot


class AutopilotConfig(BaseModel):
    """The scenario's ``[autopilot]`` section."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    bank_limit_deg: float = Field(30.0, gt=0.0, lt=80.0)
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
    gamma_window_deg: float = Field(5.0, gt=0.0)
    speed_protection: bool = Field(
        True, description="hold the flight-path reference inside what the power can sustain"
    )
    speed_protection_margin_deg: float = Field(0.5, ge=0.0)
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
class Measured:
    """The autopilot's sensors (an AHRS, an air-data probe and GNSS velocity)."""

    airspeed_mps: float
    gamma_rad: float
    phi_rad: float
    p_rad_s: float
    q_rad_s: float
    r_rad_s: float
    beta_rad: float


@dataclass(frozen=True)
class AutopilotState:
    gamma_ref_rad: float
    i_bank: float = 0.0
    i_sideslip: float = 0.0
    i_pitch_rate: float = 0.0
    i_airspeed: float = 0.0


@dataclass(frozen=True)
class Surfaces:
    elevator_norm: float
    aileron_norm: float
    rudder_norm: float
    throttle_norm: float
    bank_cmd_rad: float
    gamma_dot_cmd_rad_s: float


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


def _pi(proportional: float, integral: float, increment: float, limit: float, lo: float, hi: float):
    """Output and integrator of a PI law with clamping and conditional integration:
    the integrator does not grow while the output is saturated in its direction."""
    candidate = _clip(integral + increment, -limit, limit)
    output = proportional + candidate
    if (output > hi and increment > 0.0) or (output < lo and increment < 0.0):
        candidate = integral
    return _clip(proportional + candidate, lo, hi), candidate


class Autopilot:
    def __init__(self, config: AutopilotConfig, trim: Trim, airspeed_cmd_mps: float):
        self.config, self.trim, self.airspeed_cmd_mps = config, trim, airspeed_cmd_mps
        self._gamma_range = trim.steady_flight_path_range()

    def initial_state(self, gamma_rad: float) -> AutopilotState:
        return AutopilotState(gamma_ref_rad=gamma_rad)

    def step(self, u, m: Measured, state: AutopilotState, dt: float) -> tuple[Surfaces, AutopilotState]:
        c, k, tr = self.config, self.config.gain_scale, self.trim
        lim = c.integrator_limit
        u_gamma, u_psi = float(u[0]), float(u[1])
        V = max(m.airspeed_mps, 1.0)

        # lateral: bank for the commanded turn; rudder coordinates
        bank_limit = math.radians(c.bank_limit_deg)
        phi_c = _clip(math.atan2(u_psi, u_gamma), -bank_limit, bank_limit)
        e_phi = phi_c - m.phi_rad
        aileron, i_bank = _pi(
            k * c.k_bank * e_phi - k * c.k_roll_rate * m.p_rad_s - c.k_yaw_rate_aileron * m.r_rad_s,
            state.i_bank,
            k * c.ki_bank * e_phi * dt,
            lim,
            -1.0,
            1.0,
        )
        r_turn = G * math.sin(m.phi_rad) / V
        # positive rudder yaws the nose left (C_n_dr < 0); the interconnect cancels the yaw
        # that aileron and roll rate make (N_da, N_p < 0) so that the turn starts coordinated
        interconnect = (
            -c.k_aileron_rudder * aileron - c.k_roll_rate_rudder * m.p_rad_s - c.k_turn_rudder * r_turn
        )
        rudder, i_beta = _pi(
            interconnect + k * c.k_yaw_rate * (m.r_rad_s - r_turn) - k * c.k_sideslip * m.beta_rad,
            state.i_sideslip,
            -k * c.ki_sideslip * m.beta_rad * dt,
            lim,
            -1.0,
            1.0,
        )

        # longitudinal: flight-path rate of eq. (1) through a flight-path reference
        gamma_dot_c = (u_gamma - G * math.cos(m.gamma_rad)) / V
        window = math.radians(c.gamma_window_deg)
        gamma_ref = _clip(state.gamma_ref_rad + gamma_dot_c * dt, m.gamma_rad - window, m.gamma_rad + window)
        if c.speed_protection:  # a descent steeper than the power-off glide would gain speed
            margin = math.radians(c.speed_protection_margin_deg)
            gamma_ref = _clip(gamma_ref, self._gamma_range[0] + margin, self._gamma_range[1] - margin)
            gamma_dot_c = gamma_dot_c if gamma_ref == state.gamma_ref_rad + gamma_dot_c * dt else 0.0
        cos_phi = math.cos(m.phi_rad)
        q_turn = G * math.sin(m.phi_rad) * math.tan(m.phi_rad) / V
        q_c = gamma_dot_c * cos_phi + q_turn + k * c.k_gamma * (gamma_ref - m.gamma_rad)
        e_q = q_c - m.q_rad_s
        # negative elevator is nose up
        elevator, i_q = _pi(
            tr.elevator_norm - k * c.k_pitch_rate * e_q,
            state.i_pitch_rate,
            -k * c.ki_pitch_rate * e_q * dt,
            lim,
            -1.0,
            1.0,
        )

        # airspeed with throttle, plus the thrust for the climb angle (energy rate)
        e_v = self.airspeed_cmd_mps - m.airspeed_mps
        climb = (
            tr.mass_kg * G * (math.sin(gamma_ref) - math.sin(tr.flight_path_rad)) / tr.thrust_per_throttle_n
        )
        throttle, i_v = _pi(
            tr.throttle_norm + climb + k * c.k_airspeed * e_v,
            state.i_airspeed,
            k * c.ki_airspeed * e_v * dt,
            lim,
            0.0,
            1.0,
        )

        return (
            Surfaces(elevator, aileron, rudder, throttle, phi_c, gamma_dot_c),
            AutopilotState(gamma_ref, i_bank, i_beta, i_q, i_v),
        )
