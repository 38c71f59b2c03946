"""Navigation in the loop: sensors, the error-state EKF, the loop's estimate, its consistency."""

import math

import numpy as np
import pytest

from harness.config.scenario import ScenarioError, load_scenario
from harness.navigation.ekf import N_ERROR, Nominal, airspeed, airspeed_jacobian, propagate, transition
from harness.navigation.rotations import exp_so3, log_so3
from harness.navigation.sensors import NavigationSensors, Truth


def _nominal(rng) -> Nominal:
    return Nominal(
        rng.normal(size=3) * 100,
        rng.normal(size=3) * 5,
        exp_so3(rng.normal(size=3)),
        rng.normal(size=3) * 0.05,
        rng.normal(size=3) * 0.01,
        rng.normal(size=3),
        rng.normal(size=2),
    )


def _error(true: Nominal, est: Nominal) -> np.ndarray:
    """The error state, true minus estimate (delta theta global: C_true = exp(dth) C_est)."""
    return np.concatenate(
        [
            true.p - est.p,
            true.v - est.v,
            log_so3(true.C @ est.C.T),
            true.ba - est.ba,
            true.bg - est.bg,
            true.bgps - est.bgps,
            true.w - est.w,
        ]
    )


@pytest.mark.unit
def test_the_transition_is_the_jacobian_of_the_propagation():
    """F and G against central differences of the nominal propagation (Groves ch. 14's error model)."""
    rng = np.random.default_rng(3)
    x = _nominal(rng)
    dth, dv, dt, decay = rng.normal(size=3) * 0.05, rng.normal(size=3) * 0.5, 0.05, 0.99
    F, G = transition(x, dth, dv, dt, decay)
    base = propagate(x, dth, dv, dt, decay)
    h = 1e-6
    for j in range(N_ERROR):
        dx = np.zeros(N_ERROR)
        dx[j] = h
        plus = _error(propagate(x.inject(dx), dth, dv, dt, decay), base)
        minus = _error(propagate(x.inject(-dx), dth, dv, dt, decay), base)
        np.testing.assert_allclose((plus - minus) / (2 * h), F[:, j], atol=1e-6, err_msg=f"column {j}")
    for j in range(6):  # the IMU's noise: delta-velocity (0-2) and delta-angle (3-5), added to dv, dth
        e = np.zeros(6)
        e[j] = h
        plus = _error(base, propagate(x, dth + e[3:], dv + e[:3], dt, decay))
        minus = _error(base, propagate(x, dth - e[3:], dv - e[:3], dt, decay))
        np.testing.assert_allclose((plus - minus) / (2 * h), G[:, j], atol=1e-6, err_msg=f"noise {j}")


@pytest.mark.unit
def test_the_airspeed_row_is_the_jacobian_of_the_pitot_model():
    rng = np.random.default_rng(4)
    x = _nominal(rng)
    H = airspeed_jacobian(x)[0]
    h = 1e-6
    for j in range(N_ERROR):
        dx = np.zeros(N_ERROR)
        dx[j] = h
        fd = (airspeed(x.inject(dx).v, x.inject(dx).w) - airspeed(x.inject(-dx).v, x.inject(-dx).w)) / (2 * h)
        assert fd == pytest.approx(H[j], abs=1e-7), j


def _sensors(**keys):
    scenario = load_scenario("paper", tuple(f"navigation.{k}={v}" for k, v in keys.items()))
    return NavigationSensors(scenario.navigation, 0, scenario.control_dt_s)


@pytest.mark.unit
def test_gps_noise_bias_and_dropouts_have_the_settings_statistics():
    """The receiver's white noise, its Gauss-Markov bias (stationary std, correlation exp(-dt/tau))
    and its dropout fraction, over a long stationary record."""
    s = _sensors(
        gps_rate_hz=20.0,
        gps_noise_m=2.0,
        gps_bias_m=3.0,
        gps_bias_tau_s=2.0,
        gps_dropout_rate=0.3,
        gps_dropout_s=1.0,
    )
    truth = Truth(0.0, np.zeros(3), np.zeros(3), np.eye(3), 5.0)
    s.reset(truth)
    fixes, biases, out = [], [], []
    for k in range(1, 20_000):
        r = s.measure(Truth(k * 0.05, np.zeros(3), np.zeros(3), np.eye(3), 5.0))
        biases.append(s.bgps.copy())
        out.append(r.gps_out)
        if r.gps_pos_m is not None:
            fixes.append(r.gps_pos_m - s.bgps)
    fixes, biases = np.array(fixes), np.array(biases)
    assert np.std(fixes[:, 0]) == pytest.approx(2.0, rel=0.03)
    assert np.std(fixes[:, 2]) == pytest.approx(3.0, rel=0.03)  # vertical: 1.5 x
    assert np.std(biases[:, 1]) == pytest.approx(3.0, rel=0.15)
    lag = 20  # 1 s
    rho = np.corrcoef(biases[:-lag, 0], biases[lag:, 0])[0, 1]
    assert rho == pytest.approx(math.exp(-1.0 / 2.0), abs=0.05)
    assert np.mean(out) == pytest.approx(0.3, abs=0.05)
    assert len(fixes) == pytest.approx((1 - np.mean(out)) * len(out), rel=0.01)


@pytest.mark.unit
def test_the_imu_gives_the_truths_rotation_and_velocity_change_back():
    s = _sensors()
    C0, C1 = exp_so3([0.1, -0.2, 0.3]), exp_so3([0.12, -0.19, 0.33])
    t0 = Truth(0.0, np.zeros(3), np.array([5.0, 0.0, 0.0]), C0, 5.0)
    s.reset(t0)
    r = s.measure(Truth(0.05, np.zeros(3), np.array([5.0, 0.1, -0.05]), C1, 5.0))
    x = Nominal(np.zeros(3), t0.velocity_mps, C0, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(2))
    x1 = propagate(x, r.dtheta_b, r.dv_b, 0.05, 1.0)
    np.testing.assert_allclose(x1.C, C1, atol=1e-12)
    np.testing.assert_allclose(x1.v, [5.0, 0.1, -0.05], atol=1e-12)


@pytest.mark.unit
def test_truth_is_the_default_and_a_preset_fills_only_defaults():
    sc = load_scenario("paper")
    assert sc.navigation.model == "truth" and sc.navigation.gps_noise_m == 0.0
    sc = load_scenario("paper", ("navigation.preset=ublox-m8-mems", "navigation.gps_noise_m=4.0"))
    assert sc.navigation.gps_noise_m == 4.0 and sc.navigation.gps_bias_m == 2.0
    again = load_scenario(
        "paper", ("navigation.preset=ublox-m8-mems", "navigation.gps_noise_m=4.0", "seed=1")
    )
    assert again.navigation == sc.navigation
    zero = load_scenario("paper", ("navigation.preset=ublox-m8-mems", "navigation.gps_latency_s=0.0"))
    assert zero.navigation.gps_latency_s == 0.0 and zero.navigation.gps_noise_m == 0.5  # given, even 0
    from harness.config.scenario import validate_scenario

    assert validate_scenario(zero.model_dump(mode="json"), "scenario.json") == zero  # a run's record


@pytest.mark.unit
def test_navigation_has_its_own_stream_and_the_others_do_not_move():
    from harness.sim.random_streams import STREAMS, navigation_stream, stream

    assert STREAMS[:5] == ("pixel_noise", "range_noise", "frame_drops", "turbulence", "tracker")
    expected = np.random.default_rng(np.random.SeedSequence(7, spawn_key=(1,))).random()
    assert stream(7, "range_noise").random() == expected
    assert navigation_stream(7, "gps").random() != navigation_stream(7, "imu").random()


@pytest.mark.unit
@pytest.mark.parametrize(
    ("setting", "message"),
    [
        (
            "navigation.gps_noise_m=-1.0",
            "key 'navigation.gps_noise_m': Input should be greater than or equal to 0",
        ),
        ("navigation.gps_bias_tau_s=0.0", "key 'navigation.gps_bias_tau_s': Input should be greater than 0"),
        (
            "navigation.model=filter navigation.gps_rate_hz=50.0",
            "gps_rate_hz = 50: expected at most the control rate",
        ),
        (
            "navigation.gps_dropout_rate=1.5",
            "key 'navigation.gps_dropout_rate': Input should be less than or equal to 1",
        ),
        ("navigation.preset=zed-f9p", "key 'navigation.preset'"),
    ],
)
def test_bad_navigation_settings_are_refused_naming_the_key(setting, message):
    with pytest.raises(ScenarioError, match=None) as info:
        load_scenario("paper", tuple(setting.split()))
    assert message in str(info.value)


@pytest.mark.cli
def test_a_bad_navigation_setting_exits_2_with_one_line(capsys, tmp_path, monkeypatch):
    from harness.cli import main

    monkeypatch.chdir(tmp_path)
    argv = ["run", "paper", "--plant", "pointmass", "--no-figures", "--set", "navigation.gps_bias_tau_s=0"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "navigation.gps_bias_tau_s" in err and "Traceback" not in err
    assert not any(tmp_path.iterdir())


@pytest.mark.unit
def test_navigation_keys_are_sweepable_searchable_and_estimable(tmp_path):
    """The sweep, falsify and estimate loaders find the section in the schema, with its bounds."""
    from harness.campaign.sweep import field_bounds, scenario_field
    from harness.estimation.envelope import load_envelope
    from harness.falsify.search import load_spec

    assert field_bounds(scenario_field("navigation.gps_noise_m"))[:2] == (0.0, 100.0)
    spec = tmp_path / "nav.toml"
    spec.write_text(
        'name = "nav"\nscenario = "paper"\nplant = "pointmass"\nbudget = 4\nmethod = "random"\n'
        '[space]\n"navigation.gps_bias_m" = {low = 0.0, high = 10.0}\n'
        '"navigation.model" = {values = ["filter"]}\n'
    )
    loaded, _, _ = load_spec(str(spec))
    assert "navigation.gps_bias_m" in loaded.space
    spec.write_text(spec.read_text().replace("low = 0.0, high = 10.0", "low = -1.0, high = 10.0"))
    with pytest.raises(ScenarioError, match="navigation.gps_bias_m"):
        load_spec(str(spec))
    env = tmp_path / "env.toml"
    env.write_text(
        'name = "nav"\nscenario = "paper"\nplant = "pointmass"\ncontroller = "nmpc"\nmethod = "mc"\nbudget = 10\n'
        '[fixed]\n"navigation.model" = "filter"\n[distributions]\n'
        '"navigation.gps_noise_m" = {dist = "lognormal", median = 1.0, sigma = 0.5, high = 5.0}\n'
    )
    envelope, _, _ = load_envelope(str(env))
    assert "navigation.gps_noise_m" in envelope.distributions


@pytest.mark.unit
def test_explanation_names_a_gps_bias_near_the_destination():
    """A constructed miss: the estimate 6.2 m east of the truth at the closest approach, 14 m off."""
    from harness.verdict.explain import navigation

    sc = load_scenario("paper", ("navigation.model=filter", "navigation.gps_bias_m=8.0"))
    t = np.arange(0.0, 10.0, 0.05)
    trace = {
        "t_s": t,
        "nav_pos_err_m": np.full_like(t, 6.2),
        "nav_pos_err_n_m": np.zeros_like(t),
        "nav_pos_err_e_m": np.full_like(t, 6.2),
        "nav_pos_err_d_m": np.zeros_like(t),
        "nav_att_err_deg": np.zeros_like(t),
    }
    text = navigation(trace, sc, 8.0, 14.0, "at its closest approach")
    assert text == (
        "The navigation solution was 6.2 m east of the truth at its closest approach; "
        "the miss of 14.0 m is partly the GPS bias."
    )
    trace["nav_pos_err_e_m"] = np.full_like(t, 0.3)
    assert navigation(trace, sc, 8.0, 14.0, "at its closest approach") is None  # the estimate was good
    trace["nav_att_err_deg"] = np.full_like(t, 2.5)
    assert navigation(trace, sc, 8.0, 14.0, "x") is None  # the paper's law does not steer by the marker
    remedy = load_scenario("paper", ("navigation.model=filter", "nmpc.los_reference=terminal"))
    assert "moved the flight-path marker the law steers by up to 30 px" in navigation(
        trace, remedy, 8.0, 14.0, "x"
    )
    assert navigation({"t_s": t}, remedy, 8.0, 14.0, "x") is None  # truth navigation: never named


@pytest.mark.loop
def test_with_every_noise_zero_the_estimate_is_the_truth():
    from harness.sim.closed_loop import run

    sc = load_scenario("paper", ("navigation.model=filter", "duration_s=40"))
    r = run(sc, "pointmass", "nmpc")
    for column in ("nav_pos_err_m", "nav_vel_err_mps", "nav_att_err_deg", "nav_airspeed_err_mps"):
        assert np.abs(r.trace[column]).max() < 1e-6, column
    truth = run(load_scenario("paper", ("duration_s=40",)), "pointmass", "nmpc")
    assert "nav_pos_err_m" not in truth.trace and truth.summary.navigation is None
    np.testing.assert_allclose(r.trace["x_m"], truth.trace["x_m"], atol=1e-5)


@pytest.mark.loop
def test_on_jsbsim_with_every_noise_zero_the_estimate_is_the_truth_to_the_plants_own_consistency():
    """With fixes every control step, within 1e-6 as on the point-mass. At 5 Hz the estimate
    integrates the velocity between fixes, and JSBSim's own position and velocity disagree by
    about 1e-5 m a step (its integrator, not the filter): measured 1.4e-4 m, bounded at 1e-3."""
    from harness.sim.closed_loop import run

    for rate_hz, bound in ((20.0, 1e-6), (5.0, 1e-3)):
        sc = load_scenario(
            "paper", ("navigation.model=filter", "duration_s=20", f"navigation.gps_rate_hz={rate_hz}")
        )
        trace = run(sc, "jsbsim", "nmpc").trace
        assert np.abs(trace["nav_pos_err_m"]).max() < bound, rate_hz
        assert np.abs(trace["nav_vel_err_mps"]).max() < bound, rate_hz


@pytest.mark.loop
@pytest.mark.parametrize("plant", ["pointmass", "jsbsim"])
def test_the_filter_is_consistent_on_the_paper_run_with_the_preset(plant):
    """NEES of position and velocity inside the two-sided 95 % chi-square band (3 dof) for at least
    90 % of the run, and errors the size the filter's own covariance says."""
    from harness.sim.closed_loop import run

    sc = load_scenario("paper", ("navigation.model=filter", "navigation.preset=ublox-m8-mems"))
    r = run(sc, plant, "nmpc")
    nav, t = r.summary.navigation, r.trace
    assert nav["pos_nees_in_band"] >= 0.9 and nav["vel_nees_in_band"] >= 0.9, nav
    for err, std in (("nav_pos_err_m", "nav_pos_std_m"), ("nav_vel_err_mps", "nav_vel_std_mps")):
        ratio = np.sqrt(np.mean(t[err] ** 2) / np.mean(t[std] ** 2))
        assert 0.4 < ratio < 1.6, (err, ratio)
    # what the settings imply: horizontally no worse than one fix (2 m of bias and 0.5 m of noise per
    # axis), vertically the barometer's 0.2 m averaged over its 20 samples a second
    horizontal = np.hypot(t["nav_pos_err_n_m"], t["nav_pos_err_e_m"])
    assert 0.1 < np.sqrt(np.mean(horizontal**2)) < math.sqrt(2 * (2.0**2 + 0.5**2))
    assert 0.005 < np.sqrt(np.mean(t["nav_pos_err_d_m"] ** 2)) < 0.2
    assert 0.0 < nav["att_err_rms_deg"] < 3.0
    assert (
        abs(np.mean(t["nav_airspeed_err_mps"]) - 0.5) < 0.3
    )  # the pitot's 0.5 m/s offset, partly in the wind


@pytest.mark.loop
def test_telemetry_sends_the_receiver_at_its_rate_the_estimate_and_the_truth(tmp_path):
    """pymavlink reads GPS_RAW_INT at the receiver's 5 Hz (its fixes, NO_FIX in a dropout),
    GLOBAL_POSITION_INT from the estimate and SIM_STATE from the truth."""
    import os

    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    from harness.sim.session import RunRequest, fly
    from harness.telemetry.tlog import EPOCH_US

    sets = (
        "navigation.model=filter",
        "navigation.preset=ublox-m8-mems",
        "navigation.gps_rate_hz=4.0",
        "navigation.gps_dropout_rate=0.2",
        "navigation.gps_dropout_s=1.0",
        "duration_s=10",
    )
    result = fly(RunRequest(load_scenario("paper", sets), "pointmass", "nmpc", tmp_path / "r"))
    link = mavutil.mavlink_connection(str(tmp_path / "r" / "telemetry.tlog"))
    gps, sim, pos = [], [], []
    while (msg := link.recv_match()) is not None:
        kind = msg.get_type()
        if kind == "GPS_RAW_INT":
            gps.append(msg)
        elif kind == "SIM_STATE":
            sim.append(msg)
        elif kind == "GLOBAL_POSITION_INT":
            pos.append(msg)
    times = np.array([m.time_usec for m in gps]) / 1e6
    assert len(gps) == pytest.approx(40, abs=1) and np.allclose(np.diff(times), 0.25)
    fix_types = {m.fix_type for m in gps}
    assert fix_types == {mavutil.mavlink.GPS_FIX_TYPE_3D_FIX, mavutil.mavlink.GPS_FIX_TYPE_NO_FIX}
    assert len(sim) == pytest.approx(50, abs=1)
    trace, home = result.result.trace, load_scenario("paper").home
    from harness.sim.geometry import ned_to_geodetic

    def lat_at(msg, prefix):  # the trace's latitude at the packet's (simulation) time
        k = int(np.argmin(np.abs(trace["t_s"] - (msg._timestamp - EPOCH_US / 1e6))))
        ned = np.array([trace[f"{prefix}x_m"][k], trace[f"{prefix}y_m"][k], trace[f"{prefix}z_m"][k]])
        return ned_to_geodetic(ned, home.lat_deg, home.lon_deg, home.alt_msl_m)[0]

    assert all(abs(m.lat_int / 1e7 - lat_at(m, "")) < 2e-7 for m in sim[1:])  # the truth
    assert all(abs(m.lat / 1e7 - lat_at(m, "nav_")) < 2e-7 for m in pos[1:])  # the estimate
    assert max(abs(m.lat / 1e7 - lat_at(m, "")) for m in pos) > 1e-6  # which differ (the GPS bias)


@pytest.mark.unit
def test_the_navigators_columns_are_the_schemas():
    from harness.navigation.navigator import Navigator
    from harness.plants.pointmass import PointMassPlant
    from harness.sim.trace_schema import NAV_COLUMNS

    sc = load_scenario("paper", ("navigation.model=filter", "navigation.preset=ublox-m8-mems"))
    plant, nav = PointMassPlant(sc), Navigator(sc)
    nav.reset(plant.reset())
    first = dict(nav.columns)
    nav.step(plant.step([9.8, 0.0], sc.control_dt_s))
    assert list(first) == list(nav.columns) == list(NAV_COLUMNS)


@pytest.mark.unit
def test_the_controllers_get_the_estimate_its_attitude_and_its_depth():
    """The VehicleState's camera-relative attitude is turned by the filter's attitude error (the
    flight-path marker moves by it); perception measures from the true pose but places what it
    measured with the believed one: the destination's depth and an obstacle's tracked position
    are the estimated pose's."""
    from controllers.design_model import camera_axes
    from harness.navigation.navigator import Navigator, believed_pose
    from harness.perception import GeometricPerception, World
    from harness.plants.pointmass import PointMassPlant

    sc = load_scenario("paper", ("navigation.model=filter", "navigation.attitude_bias_deg=2.0"))
    plant, nav = PointMassPlant(sc), Navigator(sc)
    nav.reset(plant.reset())
    for _ in range(20):
        state = plant.step([9.80665, 0.0], sc.control_dt_s)
        told = nav.step(state)
    truth_marker = (state.camera_axes_ned @ camera_axes(state.gamma_rad, state.psi_rad).T)[:, 2]
    marker = np.degrees(np.arccos(np.clip(np.dot(told.flight_path_direction, truth_marker), -1, 1)))
    att = nav.columns["nav_att_err_deg"]
    assert att == pytest.approx(2.0, rel=0.05)  # the bias: 2 deg about (1, 1, 1) / sqrt(3)
    # flying north, the error about north (a roll about the velocity) leaves the marker where it is;
    # the marker moves by the error about east and down: 2 sqrt(2 / 3) deg
    assert marker == pytest.approx(2.0 * math.sqrt(2.0 / 3.0), rel=0.05)
    assert told.position_ned_m == pytest.approx(
        (nav.columns["nav_x_m"], nav.columns["nav_y_m"], nav.columns["nav_z_m"])
    )
    dest = np.asarray(sc.destination.position_m)
    true_depth = (state.camera_axes_ned @ (dest - state.position_ned_m))[2]
    ahead = state.position_ned_m + 80.0 * state.camera_axes_ned[2]  # an obstacle on the optical axis
    world = World(state.time_s, dest, {"o1": tuple(ahead)})
    perception = GeometricPerception(sc)
    truth_scene = GeometricPerception(sc).perceive(state, world).scene
    scene = perception.perceive(state, world, believed_pose(state, nav)).scene
    seen = scene.destination
    assert seen.depth_m == pytest.approx((nav.camera_axes_ned @ (dest - nav.position_ned_m))[2], abs=1e-9)
    assert abs(seen.depth_m - true_depth) > 1e-3
    assert (seen.u_px, seen.v_px) == (truth_scene.destination.u_px, truth_scene.destination.v_px)  # measured
    tracked = perception.tracks["o1"].position_ned_m  # back-projected with the believed pose
    assert tracked == pytest.approx(nav.position_ned_m + 80.0 * nav.camera_axes_ned[2], abs=1e-6)
    assert np.linalg.norm(tracked - ahead) > 0.1
