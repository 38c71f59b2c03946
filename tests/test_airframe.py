"""The Sparrow airframe in JSBSim: trim, static stability, modes, stall,
hands-off flight (the airframe's acceptance)."""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from harness.plants.jsbsim_model import (
    AIRCRAFT_DIR,
    FT,
    LONGITUDINAL,
    AirframeError,
    Perturbation,
    apply_properties,
    linearize,
    modes,
    new_fdm,
    set_initial_conditions,
    trim,
    write_variant,
)

pytestmark = pytest.mark.unit

NOMINAL = Perturbation()
ALT_M = 230.0


@pytest.fixture(scope="module")
def derivation():
    """aircraft/sparrow/derivation.py as a module (it is a script, not part of the package)."""
    spec = importlib.util.spec_from_file_location(
        "sparrow_derivation", Path(AIRCRAFT_DIR) / "sparrow" / "derivation.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def coefficients(derivation):
    return derivation.derive()


def trimmed(perturbation=NOMINAL, folder=AIRCRAFT_DIR, airspeed_mps=5.0, flight_path_rad=0.0):
    """The level trim and a JSBSim instance initialised there (to read lift coefficient,
    elevator angle, dynamic pressure and the like at the trim)."""
    t = trim(
        "sparrow",
        folder,
        perturbation,
        alt_msl_m=ALT_M,
        airspeed_mps=airspeed_mps,
        flight_path_rad=flight_path_rad,
    )
    fdm = new_fdm("sparrow", folder, 1 / 120)
    apply_properties(fdm, perturbation)
    set_initial_conditions(
        fdm,
        alt_msl_m=ALT_M,
        airspeed_mps=airspeed_mps,
        flight_path_rad=flight_path_rad,
        alpha_rad=t.alpha_rad,
    )
    fdm["fcs/elevator-cmd-norm"] = t.elevator_norm
    fdm["fcs/throttle-cmd-norm"] = t.throttle_norm
    fdm.run_ic()
    return t, fdm


def trim_lift_slope(c) -> float:
    """dCL/d(alpha) along the trims at one airspeed: re-trimming the pitching moment after
    a change of alpha moves the elevator by -Cm_alpha/Cm_de per radian, and the elevator's
    lift, CL_de of it, goes against the wing's."""
    return c["cl_alpha"] - c["cl_de"] * c["cm_alpha"] / c["cm_de"]


@pytest.fixture(scope="module")
def level_trim():
    return trim("sparrow", AIRCRAFT_DIR, NOMINAL, alt_msl_m=ALT_M, airspeed_mps=5.0, flight_path_rad=0.0)


@pytest.mark.parametrize("gamma_deg", [0.0, 3.0, -3.0])
def test_trims_at_5_mps_level_climb_and_descent(gamma_deg):
    t = trim(
        "sparrow",
        AIRCRAFT_DIR,
        NOMINAL,
        alt_msl_m=ALT_M,
        airspeed_mps=5.0,
        flight_path_rad=math.radians(gamma_deg),
    )
    assert t.residual < 1e-6
    assert 0.0 < t.throttle_norm < 1.0 and abs(t.elevator_norm) < 0.5
    assert 0.0 < math.degrees(t.alpha_rad) < 10.0


def test_climb_takes_the_weight_component_in_thrust():
    """Along the flight path T cos(alpha) = D + W sin(gamma): between -3 and +3 deg at the
    same airspeed, thrust differs by 2 W sin(3 deg) / cos(alpha). Drag barely differs (the
    lift, and so the induced drag, differs only by thrust's own normal component, under
    1 % of the weight): 2 % covers it."""
    (up, fdm_up), (down, fdm_down) = (trimmed(flight_path_rad=math.radians(g)) for g in (3.0, -3.0))
    assert up.throttle_norm > trimmed()[0].throttle_norm > down.throttle_norm
    weight_lbs = fdm_up["inertia/weight-lbs"]
    expected = 2 * weight_lbs * math.sin(math.radians(3.0)) / math.cos(up.alpha_rad)
    got = fdm_up["propulsion/thrust-lbs"] - fdm_down["propulsion/thrust-lbs"]
    assert got == pytest.approx(expected, rel=0.02)


def _coefficient(alpha_rad=0.05, beta_rad=0.0):
    """Pitch, roll and yaw moment coefficients with the damping terms switched off."""
    fdm = new_fdm("sparrow", AIRCRAFT_DIR, 1 / 120)
    apply_properties(fdm, NOMINAL)
    fdm["aero/scale/pitch-damping"] = 0.0  # so alpha-dot does not enter Cm
    set_initial_conditions(
        fdm, alt_msl_m=ALT_M, airspeed_mps=5.0, flight_path_rad=0.0, alpha_rad=alpha_rad, beta_rad=beta_rad
    )
    fdm.run_ic()
    qs = fdm["aero/qbar-psf"] * fdm["metrics/Sw-sqft"]
    return (
        fdm["moments/m-aero-lbsft"] / (qs * fdm["metrics/cbarw-ft"]),
        fdm["moments/l-aero-lbsft"] / (qs * fdm["metrics/bw-ft"]),
        fdm["moments/n-aero-lbsft"] / (qs * fdm["metrics/bw-ft"]),
    )


def test_statically_stable_in_pitch_yaw_and_roll(coefficients):
    h = math.radians(1.0)
    cm_alpha = (_coefficient(0.07 + h)[0] - _coefficient(0.07 - h)[0]) / (2 * h)
    (_, cl_plus, cn_plus), (_, cl_minus, cn_minus) = _coefficient(beta_rad=h), _coefficient(beta_rad=-h)
    cl_beta, cn_beta = (cl_plus - cl_minus) / (2 * h), (cn_plus - cn_minus) / (2 * h)
    assert cm_alpha < 0.0 and cn_beta > 0.0 and cl_beta < 0.0, (cm_alpha, cn_beta, cl_beta)
    # and the derived sizes: the moments are linear in alpha and beta there, the aerodynamic
    # reference point is the CG, and the XML holds the coefficients to 6 digits
    assert cm_alpha == pytest.approx(coefficients["cm_alpha"], rel=1e-4)
    assert cn_beta == pytest.approx(coefficients["cn_beta"], rel=1e-4)
    assert cl_beta == pytest.approx(coefficients["cl_beta"], rel=1e-4)


def test_linear_modes_damped_spiral_slow(level_trim):
    m = modes(linearize("sparrow", AIRCRAFT_DIR, NOMINAL, level_trim, ALT_M))
    for name in ("short_period", "phugoid", "dutch_roll", "roll"):
        assert m[name].eigenvalue.real < 0.0, (name, m[name].eigenvalue)
    assert m["phugoid"].eigenvalue.imag > 0.0 and m["dutch_roll"].eigenvalue.imag > 0.0
    assert m["spiral"].time_to_double_s > 20.0


def test_stall_below_4_5_mps():
    trim("sparrow", AIRCRAFT_DIR, NOMINAL, alt_msl_m=ALT_M, airspeed_mps=4.4, flight_path_rad=0.0)
    with pytest.raises(AirframeError, match="outside the airframe's envelope"):
        trim("sparrow", AIRCRAFT_DIR, NOMINAL, alt_msl_m=ALT_M, airspeed_mps=3.0, flight_path_rad=0.0)


def test_hands_off_flight_holds_altitude(level_trim):
    fdm = new_fdm("sparrow", AIRCRAFT_DIR, 1 / 120)
    set_initial_conditions(
        fdm, alt_msl_m=ALT_M, airspeed_mps=5.0, flight_path_rad=0.0, alpha_rad=level_trim.alpha_rad
    )
    fdm["fcs/elevator-cmd-norm"] = level_trim.elevator_norm
    fdm["fcs/throttle-cmd-norm"] = level_trim.throttle_norm
    fdm.run_ic()
    h0 = fdm["position/h-sl-ft"] * FT
    heights = []
    for _ in range(60 * 120):
        fdm.run()
        heights.append(fdm["position/h-sl-ft"] * FT - h0)
    assert max(abs(h) for h in heights) < 3.0
    assert abs(math.degrees(fdm["attitude/phi-rad"])) < 1.0


def test_variant_changes_mass_and_cg_not_the_committed_file(tmp_path):
    committed = (AIRCRAFT_DIR / "sparrow" / "sparrow.xml").read_text()
    folder = write_variant("sparrow", Perturbation(mass_scale=1.2, cg_shift_m=(0.01, 0.0, 0.0)), tmp_path)
    fdm = new_fdm("sparrow", folder, 1 / 120)
    nominal = new_fdm("sparrow", AIRCRAFT_DIR, 1 / 120)
    fdm.run_ic()
    nominal.run_ic()  # the CG properties are computed on the first run
    assert fdm["inertia/mass-slugs"] == pytest.approx(1.2 * nominal["inertia/mass-slugs"], rel=1e-6)
    # CG 1 cm forward: structural x (aft) smaller by 1 cm
    assert fdm["inertia/cg-x-in"] == pytest.approx(nominal["inertia/cg-x-in"] - 1.0 / 2.54, abs=1e-6)
    assert (AIRCRAFT_DIR / "sparrow" / "sparrow.xml").read_text() == committed


def test_committed_model_is_what_the_derivation_generates(derivation):
    rendered = derivation.render_xml(derivation.derive())
    assert rendered == (Path(AIRCRAFT_DIR) / "sparrow" / "sparrow.xml").read_text()


def test_derived_airframe_is_a_slow_flyer(coefficients):
    d = coefficients
    assert d["wing_loading_npm2"] <= 15.0 and d["stall_speed_mps"] < 4.5
    # the numbers aircraft/sparrow/README.md gives, to the digits it prints them with (its
    # aspect ratio 6.48, CL_q 3.68 and CY_beta -0.205 are left out: derive() gives 6.4748,
    # 3.6749 and -0.20446, which round the other way)
    readme = {
        "mass_kg": (0.500, 3),
        "wing_loading_npm2": (9.8, 1),
        "stall_speed_mps": (3.7, 1),
        "downwash": (0.456, 3),
        "cl_alpha": (4.98, 2),
        "cl0": (0.283, 3),
        "cl_de": (0.287, 3),
        "cm_de": (-0.827, 3),
        "cm_alphadot": (-4.82, 2),
        "cl_p": (-0.773, 3),
        "neutral_point_chord": (0.466, 3),
        "static_margin": (0.136, 3),
        "cm_alpha": (-0.676, 3),
        "cm_q": (-10.6, 1),
        "cn_beta": (0.067, 3),
        "cl_beta": (-0.214, 3),
        "cl_da": (0.334, 3),
        "thrust_static_n": (4.7, 1),
    }
    for key, (value, digits) in readme.items():
        assert round(d[key], digits) == pytest.approx(value, abs=1e-9), key


# What the perturbation tests below predict comes from the model's own equations
# (sparrow.xml.in, coefficients from derivation.py), linear in the range they probe:
#   CL = CL0 + s_lift (CL_table(alpha) - CL0) + CL_q q c/2V + s_ctrl CL_de de
#   Cm = Cm0 + s_pitch Cm_alpha alpha + s_damp (Cm_q q + Cm_alphadot alphadot) c/2V + s_ctrl Cm_de de
# with Cm0 = -Cm_alpha alpha_cruise; thrust along the body x axis through the CG.
ALPHA_PROBE_RAD = 0.12  # inside the lift table's linear part (to 8 deg)


def _cl_probe(c, k, aileron_rad):
    return c["cl0"] + k * c["cl_alpha"] * ALPHA_PROBE_RAD  # no rates, elevator neutral


def _cm_probe(c, k, aileron_rad):
    return c["cm0"] + k * c["cm_alpha"] * ALPHA_PROBE_RAD  # pitch damping switched off


def _cl_roll_probe(c, k, aileron_rad):
    return k * c["cl_da"] * aileron_rad  # no sideslip, no rates, rudder neutral


@pytest.mark.parametrize(
    "field, prop, length, coefficient",
    [
        ("lift_slope_scale", "aero/force/lift", None, _cl_probe),
        ("pitch_stiffness_scale", "aero/moment/pitch", "metrics/cbarw-ft", _cm_probe),
        ("control_scale", "aero/moment/roll", "metrics/bw-ft", _cl_roll_probe),
    ],
    ids=["lift", "pitch", "roll"],
)
def test_aerodynamic_perturbations_act_through_properties(
    field, prop, length, coefficient, coefficients, derivation
):
    """At a fixed state (alpha 0.12 rad, half aileron, no rates) the force or moment equals
    qbar S (b or c) times the coefficient the equations above give, nominal and scaled by
    1.2: sign and size, to the 6 digits (CL table: 4 decimals) the XML holds."""
    aileron_rad = 0.5 * math.radians(derivation.AILERON_MAX_DEG)

    def value(perturbation):
        fdm = new_fdm("sparrow", AIRCRAFT_DIR, 1 / 120)
        apply_properties(fdm, perturbation)
        fdm["aero/scale/pitch-damping"] = 0.0  # alpha-dot is not zero at an untrimmed state
        set_initial_conditions(
            fdm, alt_msl_m=ALT_M, airspeed_mps=5.0, flight_path_rad=0.0, alpha_rad=ALPHA_PROBE_RAD
        )
        fdm["fcs/aileron-cmd-norm"] = 0.5
        fdm.run_ic()
        reference = fdm["aero/qbar-psf"] * fdm["metrics/Sw-sqft"] * (fdm[length] if length else 1.0)
        return fdm[prop], reference

    for k in (1.0, 1.2):
        got, reference = value(Perturbation(**{field: k}))
        assert got == pytest.approx(reference * coefficient(coefficients, k, aileron_rad), rel=1e-3), k


# A caveat for the elevator checks: the trim's accelerations are those of run_ic(), where
# JSBSim's aero/alphadot-rad_sec is not zero (-0.018 rad/s at the nominal trim, growing with
# the weight), so each trimmed elevator also balances Cm_alphadot c/2V alphadot, about 0.0024
# of Cm. Comparisons at the same weight see it cancel; a change of mass sees ~3 % of it.


def test_mass_scale_raises_the_trimmed_lift_coefficient_in_proportion(tmp_path, coefficients):
    """20 % more mass at the same airspeed: CL carries 20 % more weight, alpha rises along
    the trim lift slope, and the elevator goes trailing edge up to hold the higher alpha."""
    c, k = coefficients, 1.2
    heavy = Perturbation(mass_scale=k)
    t0, f0 = trimmed()
    t1, f1 = trimmed(heavy, write_variant("sparrow", heavy, tmp_path))
    cl0, cl1 = f0["aero/cl-total"], f1["aero/cl-total"]
    # lift = W - T sin(alpha): thrust's share is under 1 % of the weight at either mass
    assert cl1 / cl0 == pytest.approx(k, rel=0.01)
    # both trims in the linear range (alpha 4.2 and 5.7 deg): 1 % for the numerics
    d_alpha = t1.alpha_rad - t0.alpha_rad
    assert d_alpha == pytest.approx((cl1 - cl0) / trim_lift_slope(c), rel=0.01)
    # Cm_alpha d_alpha + Cm_de d_de = 0; 5 %: the alpha-dot caveat above
    d_elevator = f1["fcs/elevator-pos-rad"] - f0["fcs/elevator-pos-rad"]
    assert d_elevator < 0.0
    assert d_elevator == pytest.approx(-c["cm_alpha"] / c["cm_de"] * d_alpha, rel=0.05)


def test_lift_slope_scale_lowers_the_trimmed_alpha(coefficients):
    """The model scales CL_table(alpha) - CL0, i.e. about alpha = 0 (where the table gives
    CL0), not about the zero-lift angle (-3.5 deg). At the same lift alpha scales by
    (a - e) / (k a - e), a = CL_alpha, e = CL_de Cm_alpha / Cm_de the elevator's share of
    the trim lift slope: 0.827 for k = 1.2, a little under 1/k."""
    c, k = coefficients, 1.2
    t0, f0 = trimmed()
    t1, f1 = trimmed(Perturbation(lift_slope_scale=k))
    # the same weight to carry; thrust's share changes with alpha by ~0.1 % of it
    assert f1["aero/cl-total"] == pytest.approx(f0["aero/cl-total"], rel=0.005)
    e = c["cl_de"] * c["cm_alpha"] / c["cm_de"]
    expected = (c["cl_alpha"] - e) / (k * c["cl_alpha"] - e)
    assert t1.alpha_rad / t0.alpha_rad == pytest.approx(expected, rel=0.01)


def test_pitch_stiffness_scale_moves_m_alpha_and_the_short_period(coefficients):
    """M_alpha = qbar S c Cm_alpha / Iyy grows by (k - 1) of itself. The short period's
    omega^2 does not scale with it here: in the two-state approximation
    omega^2 = Z_alpha M_q / V - M_alpha (1 + Z_q / V), and at 5 m/s the damping product is
    ~87 % of omega^2 (the mode is over-damped), so 20 % more stiffness adds ~2 %; the
    increment is checked, against -dM_alpha (1 + Z_q/V), Z_q/V = -rho S c CL_q / (4 m)."""
    c, k = coefficients, 1.2
    stiff = Perturbation(pitch_stiffness_scale=k)
    (t0, f0), (t1, f1) = trimmed(), trimmed(stiff)
    a0 = linearize("sparrow", AIRCRAFT_DIR, NOMINAL, t0, ALT_M).A_lon
    a1 = linearize("sparrow", AIRCRAFT_DIR, stiff, t1, ALT_M).A_lon
    q, w = LONGITUDINAL.index("q"), LONGITUDINAL.index("w")
    # dq'/dw = M_alpha d(alpha)/dw + alpha-dot terms the stiffness does not touch;
    # d(alpha)/dw = cos(alpha) / V
    m_alpha = [a[q, w] * 5.0 / math.cos(t.alpha_rad) for a, t in ((a0, t0), (a1, t1))]
    qsc = f0["aero/qbar-psf"] * f0["metrics/Sw-sqft"] * f0["metrics/cbarw-ft"]
    qsc_over_iyy = qsc / f0["inertia/iyy-slugs_ft2"]  # 1/s^2, in JSBSim's units throughout
    d_m_alpha = (k - 1) * qsc_over_iyy * c["cm_alpha"]
    assert d_m_alpha < 0.0  # more nose-down moment per radian
    assert m_alpha[1] - m_alpha[0] == pytest.approx(d_m_alpha, rel=0.01)  # finite differences

    def omega2(a):  # the product of the two fast (short-period) roots
        fast = sorted(np.linalg.eigvals(a), key=abs)[2:]
        return (fast[0] * fast[1]).real

    zq_over_v = -(
        f0["atmosphere/rho-slugs_ft3"] * f0["metrics/Sw-sqft"] * f0["metrics/cbarw-ft"] * c["cl_q"]
    ) / (4 * f0["inertia/mass-slugs"])
    # 25 %: the two-state approximation leaves out the coupling with u and theta, which at
    # this speed is not weak (the phugoid's own omega^2 rises by a fifth as much)
    assert omega2(a1) - omega2(a0) == pytest.approx(-d_m_alpha * (1 + zq_over_v), rel=0.25)
    # the elevator trims the extra moment: Cm_de d_de = -Cm_alpha (k alpha_1 - alpha_0)
    d_elevator = f1["fcs/elevator-pos-rad"] - f0["fcs/elevator-pos-rad"]
    expected = -c["cm_alpha"] * (k * t1.alpha_rad - t0.alpha_rad) / c["cm_de"]
    assert d_elevator < 0.0 and d_elevator == pytest.approx(expected, rel=0.01)


def test_control_scale_divides_the_trim_elevator():
    """The elevator enters CL and Cm only as s_ctrl x deflection, so the trim keeps that
    product: alpha and throttle unchanged, the deflection divided by k (to the trim's
    precision). At 6.5 m/s, where the trim needs a clear nose-down elevator: at 5 m/s the
    design trims with it neutral, and 1/k of nearly nothing shows nothing."""
    k = 1.2
    t0, _ = trimmed(airspeed_mps=6.5)
    t1, _ = trimmed(Perturbation(control_scale=k), airspeed_mps=6.5)
    assert t0.elevator_norm > 0.05
    assert t1.alpha_rad == pytest.approx(t0.alpha_rad, abs=1e-6)
    assert t1.throttle_norm == pytest.approx(t0.throttle_norm, abs=1e-6)
    assert t1.elevator_norm == pytest.approx(t0.elevator_norm / k, rel=1e-3)
