"""The Sparrow airframe in JSBSim: trim, static stability, modes, stall,
hands-off flight (issue 3's airframe tests)."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from harness.plants.jsbsim_model import (
    AIRCRAFT_DIR,
    FT,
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

NOMINAL = Perturbation()
ALT_M = 230.0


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


def test_statically_stable_in_pitch_yaw_and_roll():
    h = math.radians(1.0)
    cm_alpha = (_coefficient(0.07 + h)[0] - _coefficient(0.07 - h)[0]) / (2 * h)
    (_, cl_plus, cn_plus), (_, cl_minus, cn_minus) = _coefficient(beta_rad=h), _coefficient(beta_rad=-h)
    cl_beta, cn_beta = (cl_plus - cl_minus) / (2 * h), (cn_plus - cn_minus) / (2 * h)
    assert cm_alpha < 0.0 and cn_beta > 0.0 and cl_beta < 0.0, (cm_alpha, cn_beta, cl_beta)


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


def test_committed_model_is_what_the_derivation_generates():
    folder = Path(AIRCRAFT_DIR) / "sparrow"
    code = (
        f"import sys; sys.path.insert(0, {str(folder)!r}); import derivation; "
        "print(derivation.render_xml(derivation.derive()), end='')"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out == (folder / "sparrow.xml").read_text()


def test_derived_airframe_is_a_slow_flyer():
    folder = Path(AIRCRAFT_DIR) / "sparrow"
    sys.path.insert(0, str(folder))
    try:
        import derivation
    finally:
        sys.path.remove(str(folder))
    d = derivation.derive()
    assert d["wing_loading_npm2"] <= 15.0 and d["stall_speed_mps"] < 4.5
    assert np.isclose(d["wing_area_m2"], derivation.SPAN_M * derivation.CHORD_M)


@pytest.mark.parametrize(
    "field, prop",
    [
        ("lift_slope_scale", "aero/force/lift"),
        ("pitch_stiffness_scale", "aero/moment/pitch"),
        ("control_scale", "aero/moment/roll"),
    ],
)
def test_aerodynamic_perturbations_act_through_properties(field, prop):
    """A 20 % scale changes the force or moment it should (the committed file untouched)."""

    def value(perturbation):
        fdm = new_fdm("sparrow", AIRCRAFT_DIR, 1 / 120)
        apply_properties(fdm, perturbation)
        set_initial_conditions(fdm, alt_msl_m=ALT_M, airspeed_mps=5.0, flight_path_rad=0.0, alpha_rad=0.12)
        fdm["fcs/aileron-cmd-norm"] = 0.5
        fdm.run_ic()
        return fdm[prop]

    nominal, scaled = value(NOMINAL), value(Perturbation(**{field: 1.2}))
    assert scaled != pytest.approx(nominal, rel=0.02)
