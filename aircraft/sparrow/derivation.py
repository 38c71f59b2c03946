"""Derives every number of the Sparrow airframe and writes sparrow.xml.

    python aircraft/sparrow/derivation.py           # print the numbers (markdown)
    python aircraft/sparrow/derivation.py --write   # regenerate sparrow.xml

Sources of the estimates: Helmbold's lifting-line lift slope, downwash
d(eps)/d(alpha) = 2 a_w / (pi AR), tail-volume coefficients, strip theory for
the roll damping, and the classic tail-arm formulas of Etkin & Reid (Dynamics
of Flight, ch. 5) and Nelson (Flight Stability and Automatic Control, ch. 2-5).
All in SI units; JSBSim reads them through its unit attributes.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

RHO = 1.225  # sea-level ISA density, kg/m^3
G = 9.81
CRUISE_MPS = 5.0

# --- geometry (rectangular wing, conventional tail) ---------------------------------
SPAN_M = 1.8
CHORD_M = 0.278
WING_AREA_M2 = SPAN_M * CHORD_M  # 0.5004
AR = SPAN_M**2 / WING_AREA_M2
DIHEDRAL_RAD = math.radians(10.0)
TAIL_ARM_M = 0.80  # CG to the tails' quarter chords
HTAIL_VOLUME = 0.50
VTAIL_VOLUME = 0.035
HTAIL_AREA_M2 = HTAIL_VOLUME * WING_AREA_M2 * CHORD_M / TAIL_ARM_M
VTAIL_AREA_M2 = VTAIL_VOLUME * WING_AREA_M2 * SPAN_M / TAIL_ARM_M
HTAIL_AR = 4.5
VTAIL_AR_EFFECTIVE = 2.0  # fin on a boom with the stabiliser as an end plate
VTAIL_HEIGHT_M = 0.10  # fin centre of pressure above the CG
TAIL_EFFICIENCY = 0.9  # dynamic-pressure ratio at the tails
STATIC_MARGIN_TARGET = None  # the CG below gives the margin; printed

# --- mass build-up: (name, kg, x aft of the CG, y, z down) -------------------------
COMPONENTS = (
    ("wing (spread over the span)", 0.150, 0.02, 0.0, -0.02),
    ("fuselage boom", 0.060, 0.35, 0.0, 0.0),
    ("tail surfaces", 0.030, 0.80, 0.0, -0.03),
    ("motor, propeller, ESC", 0.060, -0.30, 0.0, 0.0),
    ("battery 2S 450 mAh", 0.120, -0.22, 0.0, 0.01),
    ("autopilot, camera, radio", 0.080, -0.05, 0.0, 0.01),
)
BOOM_LENGTH_M = 0.90

# --- airfoil and drag ------------------------------------------------------------
ZERO_LIFT_ALPHA_RAD = math.radians(-3.5)  # cambered low-Reynolds section
CL_MAX = 1.20
ALPHA_STALL_DEG = 12.0
CD0 = 0.035  # Re ~ 1e5: laminar bubbles, fuselage, tails, fixed prop hub
OSWALD = 0.75

# --- controls ------------------------------------------------------------------
ELEVATOR_TAU = 0.45  # flap effectiveness of a 35 % chord elevator
RUDDER_TAU = 0.50
AILERON_TAU = 0.45
AILERON_SPAN = (0.54, 0.90)  # from the root, m: the outer 40 % of each half span
ELEVATOR_MAX_DEG, AILERON_MAX_DEG, RUDDER_MAX_DEG = 25.0, 20.0, 25.0
SERVO_RATE_DEG_S = 300.0  # a micro servo: 0.12 s per 60 deg, derated
SERVO_LAG_S = 0.03

# --- propulsion: brushless motor with a speed-controlling ESC and an 8x4 propeller ----
PROP_DIAMETER_M = 0.203
PROP_CT0 = 0.100  # static thrust coefficient of an 8x4 (UIUC propeller data, low Re)
PROP_CT_SLOPE = 0.165  # dCT/dJ: thrust vanishes near J = 0.6 (pitch/diameter ~ 0.5)
MOTOR_MAX_RPS = 150.0  # 9000 rpm at full throttle under load
MOTOR_LAG_S = 0.08


def lift_slope(aspect_ratio: float) -> float:
    """Helmbold's lifting-line estimate, per rad."""
    return 2 * math.pi * aspect_ratio / (2 + math.sqrt(aspect_ratio**2 + 4))


def mass_properties():
    mass = sum(m for _, m, *_ in COMPONENTS)
    cg = [sum(m * p[i] for _, m, *p in COMPONENTS) / mass for i in range(3)]
    ixx = iyy = izz = ixz = 0.0
    for name, m, x, y, z in COMPONENTS:
        x, y, z = x - cg[0], y - cg[1], z - cg[2]
        ixx += m * (y * y + z * z)
        iyy += m * (x * x + z * z)
        izz += m * (x * x + y * y)
        ixz += m * x * z
        if name.startswith("wing"):  # a uniform bar along the span, a plate along the chord
            ixx += m * SPAN_M**2 / 12
            izz += m * (SPAN_M**2 + CHORD_M**2) / 12
            iyy += m * CHORD_M**2 / 12
        if name.startswith("fuselage"):
            iyy += m * BOOM_LENGTH_M**2 / 12
            izz += m * BOOM_LENGTH_M**2 / 12
    return mass, cg, ixx, iyy, izz, ixz


def derive() -> dict:
    d: dict[str, float] = {}
    a_w = lift_slope(AR)
    a_t = lift_slope(HTAIL_AR)
    a_v = lift_slope(VTAIL_AR_EFFECTIVE)
    deps = 2 * a_w / (math.pi * AR)
    sh_s, sv_s = HTAIL_AREA_M2 / WING_AREA_M2, VTAIL_AREA_M2 / WING_AREA_M2
    eta = TAIL_EFFICIENCY
    mass, cg, ixx, iyy, izz, ixz = mass_properties()
    d.update(mass_kg=mass, ixx=ixx, iyy=iyy, izz=izz, ixz=ixz, cg_error_m=math.hypot(*cg))
    d.update(
        wing_area_m2=WING_AREA_M2,
        aspect_ratio=AR,
        htail_area_m2=HTAIL_AREA_M2,
        vtail_area_m2=VTAIL_AREA_M2,
        wing_loading_npm2=mass * G / WING_AREA_M2,
    )
    d.update(a_wing=a_w, a_htail=a_t, a_vtail=a_v, downwash=deps)

    # longitudinal
    cl_alpha = a_w + eta * sh_s * a_t * (1 - deps)
    neutral_point = 0.25 + eta * HTAIL_VOLUME * (a_t / a_w) * (1 - deps)  # fraction of chord
    # the CG sits at 33 % of the chord: the mass build-up places the wing there
    cg_chord = 0.33
    static_margin = neutral_point - cg_chord
    d.update(cl_alpha=cl_alpha, neutral_point_chord=neutral_point, static_margin=static_margin)
    d["cl0"] = -a_w * ZERO_LIFT_ALPHA_RAD
    d["cm_alpha"] = -cl_alpha * static_margin
    d["cm_q"] = -2 * eta * HTAIL_VOLUME * a_t * TAIL_ARM_M / CHORD_M
    d["cm_alphadot"] = d["cm_q"] * deps
    d["cl_q"] = 2 * eta * HTAIL_VOLUME * a_t
    d["cl_de"] = eta * sh_s * a_t * ELEVATOR_TAU
    d["cm_de"] = -eta * HTAIL_VOLUME * a_t * ELEVATOR_TAU
    cl_cruise = mass * G / (0.5 * RHO * CRUISE_MPS**2 * WING_AREA_M2)
    alpha_cruise = (cl_cruise - d["cl0"]) / cl_alpha
    d.update(cl_cruise=cl_cruise, alpha_cruise_deg=math.degrees(alpha_cruise))
    d["cm0"] = -d["cm_alpha"] * alpha_cruise  # trims at cruise with the elevator neutral
    d["cd0"] = CD0
    d["k_induced"] = 1 / (math.pi * OSWALD * AR)
    d["stall_speed_mps"] = math.sqrt(2 * mass * G / (RHO * WING_AREA_M2 * CL_MAX))

    # lateral-directional
    d["cy_beta"] = -eta * sv_s * a_v - 0.02  # fin + fuselage
    d["cn_beta"] = eta * VTAIL_VOLUME * a_v - 0.015  # fin - destabilising fuselage
    d["cl_beta"] = -a_w * DIHEDRAL_RAD * 3 / 12 - (-d["cy_beta"]) * VTAIL_HEIGHT_M / SPAN_M
    d["cl_p"] = -a_w * 4 / 24  # strip theory, rectangular wing: -a (1 + 3 lam) / (12 (1 + lam))
    d["cn_p"] = -cl_cruise / 8
    d["cl_r"] = cl_cruise / 4
    d["cn_r"] = -2 * eta * VTAIL_VOLUME * a_v * TAIL_ARM_M / SPAN_M - CD0 / 4
    d["cy_r"] = 2 * eta * sv_s * a_v * TAIL_ARM_M / SPAN_M
    y1, y2 = AILERON_SPAN
    d["cl_da"] = a_w * AILERON_TAU * CHORD_M * (y2**2 - y1**2) / (WING_AREA_M2 * SPAN_M)
    d["cn_da"] = -0.2 * cl_cruise * d["cl_da"]  # adverse yaw
    d["cy_dr"] = eta * sv_s * a_v * RUDDER_TAU
    d["cn_dr"] = -eta * VTAIL_VOLUME * a_v * RUDDER_TAU
    d["cl_dr"] = d["cy_dr"] * VTAIL_HEIGHT_M / SPAN_M

    # propulsion: T = rho n^2 D^4 (CT0 - CT1 J), J = u / (n D)
    n_trim_guess = MOTOR_MAX_RPS / 2
    d["thrust_static_n"] = RHO * MOTOR_MAX_RPS**2 * PROP_DIAMETER_M**4 * PROP_CT0
    drag_cruise = 0.5 * RHO * CRUISE_MPS**2 * WING_AREA_M2 * (CD0 + d["k_induced"] * cl_cruise**2)
    d["drag_cruise_n"] = drag_cruise
    d["thrust_at_half_throttle_n"] = (
        RHO
        * PROP_DIAMETER_M**4
        * (PROP_CT0 * n_trim_guess**2 - PROP_CT_SLOPE * n_trim_guess * CRUISE_MPS / PROP_DIAMETER_M)
    )
    return d


def cl_table(d) -> list[tuple[float, float]]:
    """CL(alpha) of the whole aircraft: linear to 8 deg, rounding into CL_max at 12 deg,
    then the stall break; negative stall at -12 deg."""
    out = []
    for a_deg in (-30, -20, -12, -8, -4, 0, 4, 8, 10, 12, 14, 16, 20, 30, 45, 90):
        a = math.radians(a_deg)
        linear = d["cl0"] + d["cl_alpha"] * a
        if -8 <= a_deg <= 8:
            cl = linear
        elif a_deg == 10:
            cl = 0.5 * (linear + CL_MAX) - 0.02
        elif a_deg == ALPHA_STALL_DEG:
            cl = CL_MAX
        elif a_deg > ALPHA_STALL_DEG:
            cl = {14: 1.10, 16: 0.95, 20: 0.85, 30: 0.85, 45: 0.75, 90: 0.0}[a_deg]
        else:
            cl = {-12: -0.55, -20: -0.50, -30: -0.55}[a_deg]
        out.append((a, cl))
    return out


def cd_stall_table() -> list[tuple[float, float]]:
    """Extra drag of separated flow beyond the stall (flat-plate trend)."""
    pts = (
        (-90, 1.2),
        (-30, 0.45),
        (-15, 0.05),
        (-12, 0.0),
        (12, 0.0),
        (14, 0.05),
        (20, 0.20),
        (30, 0.45),
        (90, 1.2),
    )
    return [(math.radians(a), c) for a, c in pts]


def render_xml(d: dict) -> str:
    template = (Path(__file__).with_name("sparrow.xml.in")).read_text()
    values = {k: f"{v:.6g}" for k, v in d.items()}
    values["cl_table"] = "\n".join(f"                    {a:9.5f} {c:8.4f}" for a, c in cl_table(d))
    values["cd_stall_table"] = "\n".join(
        f"                    {a:9.5f} {c:8.4f}" for a, c in cd_stall_table()
    )
    constants = dict(
        span_m=SPAN_M,
        chord_m=CHORD_M,
        tail_arm_m=TAIL_ARM_M,
        elevator_max_rad=math.radians(ELEVATOR_MAX_DEG),
        aileron_max_rad=math.radians(AILERON_MAX_DEG),
        rudder_max_rad=math.radians(RUDDER_MAX_DEG),
        servo_rate_rad_s=math.radians(SERVO_RATE_DEG_S),
        servo_lag_inv_s=1 / SERVO_LAG_S,
        motor_lag_inv_s=1 / MOTOR_LAG_S,
        motor_max_rps=MOTOR_MAX_RPS,
        prop_d4_ct0=RHO * PROP_DIAMETER_M**4 * PROP_CT0,
        prop_d3_ct1=RHO * PROP_DIAMETER_M**3 * PROP_CT_SLOPE,
    )
    values.update({k: f"{v:.6g}" for k, v in constants.items()})
    return template.format(**values)


def main(argv: list[str]) -> None:
    d = derive()
    if "--write" in argv:
        Path(__file__).with_name("sparrow.xml").write_text(render_xml(d))
        return
    print("| quantity | value |\n|---|---|")
    for k, v in d.items():
        print(f"| {k} | {v:.4g} |")


if __name__ == "__main__":
    main(sys.argv[1:])
