"""Autopilot specifications, measured on the JSBSim airframe (docs/design/jsbsim.md, "Autopilot").

- bank: a step is followed with a time constant below 0.5 s;
- flight-path rate: the commanded gamma-dot of eq. (1) is flown within 10 %;
- sideslip: below 2 deg in turns at the NMPC's largest lateral acceleration;
- airspeed: below 0.3 m/s RMS error during the paper run (test_jsbsim_closed_loop.py);
- achieved accelerations follow the commanded ones.
"""

import math

import numpy as np
import pytest

from harness.config.scenario import load_scenario
from harness.plants.jsbsim_plant import JsbsimPlant

pytestmark = pytest.mark.unit

G = 9.81
DT = 0.05


def fly(commands, scenario=None):
    """Hold each command [u_gamma, u_psi] for one control tick; return the plant states."""
    plant = JsbsimPlant(scenario or load_scenario("paper", ("obstacles=[]",)))
    states = [plant.reset()]
    for u in commands:
        states.append(plant.step(np.asarray(u, float), DT))
    plant.close()
    return states


def test_bank_step_time_constant_below_half_a_second():
    bank = math.radians(10.0)
    commands = [(G, 0.0)] * 20 + [(G, G * math.tan(bank))] * 60  # phi_c = atan2(u_psi, u_gamma)
    states = fly(commands)
    t = np.array([s.time_s for s in states]) - states[20].time_s
    phi = np.array([s.phi_rad for s in states])
    reached = t[np.argmax((t > 0) & (phi >= 0.632 * bank))]
    assert 0.0 < reached < 0.5, f"63 % of the bank step after {reached:.2f} s"
    assert abs(phi[-1] - bank) < math.radians(1.0)  # and it settles on the command


def test_flight_path_rate_follows_eq1():
    du = 0.2  # m/s^2 above level flight: gamma-dot = 0.2 / 5 = 0.04 rad/s
    states = fly([(G, 0.0)] * 20 + [(G + du, 0.0)] * 60)
    gamma = np.array([s.gamma_rad for s in states])
    speed = np.array([s.airspeed_mps for s in states])
    # the flight path the command asks for: eq. (1)'s rate (u_gamma - g cos gamma) / V for
    # the flown gamma and V (it grows as gamma does), integrated from the step
    rate = ((G + du) - G * np.cos(gamma[20:-1])) / speed[20:-1]
    reference = gamma[20] + np.concatenate([[0.0], np.cumsum(rate) * DT])
    error_deg = np.degrees(np.abs(gamma[20:] - reference))
    assert np.degrees(gamma[-1] - gamma[20]) > 5.0  # it does climb
    assert error_deg[30:].max() < 0.75, f"flight path {error_deg[30:].max():.2f} deg off after 1.5 s"


def test_sideslip_small_in_turns():
    states = fly([(G, 0.2)] * 200 + [(G, -0.2)] * 200)
    beta = np.array([s.extras["beta_deg"] for s in states])
    assert np.max(np.abs(beta)) < 2.0


def test_achieved_accelerations_follow_commands():
    rng = np.random.default_rng(1)
    commands = []
    for _ in range(20):  # 1 s holds of random commands within Table II's ranges
        commands += [(rng.uniform(9.65, 10.05), rng.uniform(-0.2, 0.2))] * 20
    states = fly(commands)
    ach = np.array([[s.extras["u_gamma_ach"], s.extras["u_psi_ach"]] for s in states[1:]])
    cmd = np.array(commands)
    # judged after each command had half a second to act
    settled = np.array([k % 20 >= 10 for k in range(len(commands))])
    err = np.abs(ach - cmd)[settled]
    assert np.sqrt(np.mean(err[:, 0] ** 2)) < 0.05 and np.sqrt(np.mean(err[:, 1] ** 2)) < 0.05


def test_decoupling_gains_come_from_the_linear_model():
    """docs/design/jsbsim.md: the rudder and aileron cross-feeds cancel N_da, N_p, N_r and L_r of the
    airframe's linear model at 5 m/s; the bank gain gives a 0.3 s roll time constant."""
    from harness.plants.jsbsim_model import AIRCRAFT_DIR, Perturbation, linearize, trim
    from harness.sim.autopilot import AutopilotConfig

    t = trim("sparrow", AIRCRAFT_DIR, Perturbation(), alt_msl_m=230.0, airspeed_mps=5.0, flight_path_rad=0.0)
    lin = linearize("sparrow", AIRCRAFT_DIR, Perturbation(), t, 230.0)
    (l_p, l_r), (n_p, n_r) = lin.A_lat[1, 1:3], lin.A_lat[2, 1:3]  # lateral state [v, p, r, phi]
    l_da, (n_da, n_dr) = lin.B_lat[1, 0], lin.B_lat[2]  # inputs [aileron, rudder]
    c = AutopilotConfig()
    assert c.k_aileron_rudder == pytest.approx(n_da / n_dr, rel=0.05)
    assert c.k_roll_rate_rudder == pytest.approx(n_p / n_dr, rel=0.05)
    assert c.k_turn_rudder == pytest.approx(n_r / n_dr, rel=0.05)
    assert c.k_yaw_rate_aileron == pytest.approx(l_r / l_da, rel=0.05)
    assert -l_p / (l_da * c.k_bank) < 0.5


def test_compiled_law_saturates_and_stops_integrating_like_its_source():
    """The compiled step equals its own Python source (numba's py_func) over random states,
    and its conditional integration holds an integrator while its output is saturated."""
    import numpy as np

    from harness.sim.autopilot import Autopilot, AutopilotConfig, Trim, autopilot_law

    trim_ = Trim(-0.02, 0.4, 0.0, 3.0, 2.0, -5.0, 8.0)
    for config in (AutopilotConfig(), AutopilotConfig(gain_scale=0.7, speed_protection=False)):
        gains = Autopilot(config, trim_, 5.0).gains
        rng = np.random.default_rng(1)
        state = Autopilot.initial_state(0.01)
        for _ in range(2000):
            sensors = rng.normal(size=7) * [1, 0.2, 0.5, 0.5, 0.5, 0.5, 0.1] + [5, 0, 0, 0, 0, 0, 0]
            u = rng.normal(size=2) * [1, 0.3] + [9.8, 0]
            args = (gains, *map(float, u), *map(float, sensors), state, 1 / 120)
            compiled, source = autopilot_law(*args), autopilot_law.py_func(*args)
            flat = [*compiled[:-1], *compiled[-1]]
            assert flat == pytest.approx([*source[:-1], *source[-1]], rel=1e-12, abs=1e-15)
            state = compiled[-1]
    # a bank error far beyond what full aileron corrects: the aileron saturates, its integrator holds
    gains = Autopilot(AutopilotConfig(), trim_, 5.0).gains
    held = (0.0, 0.1, 0.0, 0.0, 0.0)
    out = autopilot_law(gains, 9.8, 0.2, 5.0, 0.0, -0.5, 0.0, 0.0, 0.0, 0.0, held, 1 / 120)
    assert out[1] == 1.0 and out[-1][1] == 0.1


def test_every_gain_acts_where_its_name_says():
    """``Autopilot.gains`` is packed in ``autopilot_gains``'s order and unpacked positionally in
    the compiled law: a mismatch makes a gain silently take another's value. So each gain, moved
    alone by name, must move the law's outputs as the module's equations say it does: the
    partial derivative it has there (away from every limit), or, for a limit, the output it
    binds on (at a point where it binds)."""
    from harness.sim.autopilot import Autopilot, AutopilotConfig, Trim, autopilot_gains, autopilot_law

    config, trim_, v_cmd, dt = AutopilotConfig(), Trim(-0.02, 0.4, 0.0, 3.0, 2.0, -5.0, 8.0), 5.0, 1 / 120
    named = autopilot_gains(config, trim_, v_cmd)
    names, packed = list(named), Autopilot(config, trim_, v_cmd).gains
    ELEV, AIL, RUD, THR, PHI_C, GAMMA_REF, I_BANK = 0, 1, 2, 3, 4, 6, 7

    def law(gains, u_gamma, u_psi, airspeed, gamma, phi, p, q, r, beta, state):
        out = autopilot_law(gains, u_gamma, u_psi, airspeed, gamma, phi, p, q, r, beta, state, dt)
        return np.array([*out[:-1], *out[-1]])

    def moved(name, value):
        gains = packed.copy()
        gains[names.index(name)] = value
        return gains

    # away from every limit: small errors, nothing saturates, no reference is clipped
    point = dict(
        u_gamma=9.9, u_psi=0.3, airspeed=5.3, gamma=0.03, phi=0.02, p=0.01, q=0.02, r=0.015, beta=0.02
    )
    state = (0.031, 0.01, 0.005, 0.01, 0.02)
    base = law(packed, **point, state=state)
    assert np.all(np.abs(base[:4]) < 0.9) and 0.0 < base[THR] < 1.0  # no surface or throttle at a limit

    def partial(name, output, h=1e-6):
        x = named[name]
        up, down = (law(moved(name, x + s), **point, state=state)[output] for s in (h, -h))
        return (up - down) / (2 * h)

    g = named
    phi_c, V = math.atan2(point["u_psi"], point["u_gamma"]), point["airspeed"]
    e_phi, r_turn = phi_c - point["phi"], G * math.sin(point["phi"]) / V
    gamma_ref, e_v = base[GAMMA_REF], v_cmd - V
    gamma_dot_c = (point["u_gamma"] - G * math.cos(point["gamma"])) / V
    q_turn = G * math.sin(point["phi"]) * math.tan(point["phi"]) / V
    e_q = (
        gamma_dot_c * math.cos(point["phi"])
        + q_turn
        + g["k_gamma"] * (gamma_ref - point["gamma"])
        - point["q"]
    )
    climb = math.sin(gamma_ref) - math.sin(g["flight_path_trim_rad"])
    expected = {  # name: (output, its partial derivative there), from the module's equations
        "k_bank": (AIL, e_phi),
        "ki_bank": (I_BANK, e_phi * dt),
        "k_roll_rate": (AIL, -point["p"]),
        "k_yaw_rate_aileron": (AIL, -point["r"]),
        "k_aileron_rudder": (RUD, -base[AIL]),
        "k_roll_rate_rudder": (RUD, -point["p"]),
        "k_turn_rudder": (RUD, -r_turn),
        "k_yaw_rate": (RUD, point["r"] - r_turn),
        "k_sideslip": (RUD, -point["beta"]),
        "ki_sideslip": (RUD, -point["beta"] * dt),
        "k_gamma": (ELEV, -(g["k_pitch_rate"] + g["ki_pitch_rate"] * dt) * (gamma_ref - point["gamma"])),
        "k_pitch_rate": (ELEV, -e_q),
        "ki_pitch_rate": (ELEV, -e_q * dt),
        "elevator_trim": (ELEV, 1.0),
        "throttle_trim": (THR, 1.0),
        "k_airspeed": (THR, e_v),
        "ki_airspeed": (THR, e_v * dt),
        "airspeed_cmd_mps": (THR, g["k_airspeed"] + g["ki_airspeed"] * dt),
        "weight_n": (THR, climb / g["thrust_per_throttle_n"]),
        "thrust_per_throttle_n": (THR, -g["weight_n"] * climb / g["thrust_per_throttle_n"] ** 2),
        "flight_path_trim_rad": (
            THR,
            -g["weight_n"] * math.cos(g["flight_path_trim_rad"]) / g["thrust_per_throttle_n"],
        ),
    }
    for name, (output, slope) in expected.items():
        assert partial(name, output) == pytest.approx(slope, rel=1e-5, abs=1e-9), name

    # the limits, each where it binds: the output is the limit itself
    steep = dict(point, u_psi=6.0)  # a bank command beyond the limit
    assert law(packed, **steep, state=state)[PHI_C] == pytest.approx(g["bank_limit_rad"], abs=1e-15)
    far = law(packed, **point, state=(0.5, *state[1:]))  # a reference far above the flight path
    assert far[GAMMA_REF] == pytest.approx(point["gamma"] + g["gamma_window_rad"], abs=1e-15)
    climbing = dict(point, gamma=0.45)  # more climb than full power holds at the trim airspeed
    held = law(packed, **climbing, state=(0.46, *state[1:]))
    assert held[GAMMA_REF] == pytest.approx(g["gamma_ref_high_rad"], abs=1e-15)
    unprotected = law(moved("speed_protection", 0.0), **climbing, state=(0.46, *state[1:]))
    assert unprotected[GAMMA_REF] > g["gamma_ref_high_rad"] + 0.01  # the flag is what clips it
    diving = dict(point, gamma=-0.3)
    assert law(packed, **diving, state=(-0.3, *state[1:]))[GAMMA_REF] == pytest.approx(
        g["gamma_ref_low_rad"], abs=1e-15
    )
    full = law(packed, **point, state=(state[0], 0.7, *state[2:]))  # the bank integrator past its cap
    assert full[I_BANK] == pytest.approx(g["integrator_limit"], abs=1e-15)
    checked = {*expected, "bank_limit_rad", "gamma_window_rad", "gamma_ref_high_rad", "speed_protection"}
    assert checked | {"gamma_ref_low_rad", "integrator_limit"} == set(names)  # every gain, once
