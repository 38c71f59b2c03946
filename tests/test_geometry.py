"""The plant's geodetic conversions: the per-tick fast paths (one point in scalars, a path
compiled) give what the array form gives, to the bit (the path the verdict judges must not
depend on which one ran), and invert ned_to_geodetic; the JSBSim plant's compiled state assembly
gives what they give."""

import numpy as np
import pytest

from harness.sim.geometry import geodetic_path_to_ned, geodetic_to_ned, ned_to_geodetic

pytestmark = pytest.mark.unit
FT = 0.3048


@pytest.mark.parametrize("seed", range(5))
def test_the_fast_paths_equal_the_array_form_to_the_bit(seed):
    rng = np.random.default_rng(seed)
    for _ in range(200):
        lat0, lon0, alt0 = rng.uniform(-80, 80), rng.uniform(-179, 179), rng.uniform(0, 3000)
        samples = [
            (t, lat0 + dlat, lon0 + dlon, alt)
            for t, dlat, dlon, alt in zip(
                rng.uniform(0, 100, 7), rng.normal(0, 0.02, 7), rng.normal(0, 0.02, 7), rng.uniform(0, 1e4, 7)
            )
        ]
        times, lat, lon, alt_ft = np.array(samples).T
        reference = geodetic_to_ned(lat, lon, alt_ft * FT, lat0, lon0, alt0).T
        t, ned = geodetic_path_to_ned(samples, lat0, lon0, alt0, FT)
        np.testing.assert_array_equal(t, times)
        np.testing.assert_array_equal(ned, reference)
        point = geodetic_to_ned(float(lat[0]), float(lon[0]), float(alt_ft[0] * FT), lat0, lon0, alt0)
        np.testing.assert_array_equal(point, reference[0])


def test_geodetic_to_ned_inverts_ned_to_geodetic():
    ned = np.array([1234.5, -678.9, -70.0])
    lat, lon, alt = ned_to_geodetic(ned, 47.4, 8.5, 400.0)
    np.testing.assert_allclose(geodetic_to_ned(lat, lon, alt, 47.4, 8.5, 400.0), ned, atol=1e-6)


@pytest.mark.parametrize("seed", range(3))
def test_the_jsbsim_state_kernel_is_the_array_form(seed):
    """The JSBSim plant's compiled state assembly: position and path to the bit of the array
    form above, the velocity and the scalars to the bit of their Python formulas, the camera's
    axes to rounding of numpy's matrix product (the kernel sums the product in its own order)."""
    import math

    from controllers.design_model import GRAVITY_MPS2
    from harness.plants.jsbsim_plant import _SCALARS, assemble_state
    from harness.sim.geometry import body_to_ned, camera_axes_from_frd, camera_mount, earth_radii

    rng = np.random.default_rng(seed)
    for _ in range(100):
        lat0, lon0, alt0 = rng.uniform(-80, 80), rng.uniform(-179, 179), rng.uniform(0, 3000)
        m_radius, n_radius = earth_radii(lat0)
        home = np.array([lat0, lon0, alt0, m_radius, n_radius, math.cos(math.radians(lat0))])
        values = rng.uniform(-2.0, 2.0, 21)
        values[:3] *= 40.0  # velocities, ft/s
        values[5:8] = lat0 + rng.normal(0, 0.02), lon0 + rng.normal(0, 0.02), rng.uniform(0, 1e4)
        values[20] = rng.uniform(30, 90)
        previous, interval = rng.normal(0, 10, 3), 0.05
        path = [
            v for k in range(7) for v in (0.01 * k, lat0 + 1e-4 * k, lon0 - 1e-4 * k, rng.uniform(0, 1e4))
        ]
        mount = camera_mount(*rng.uniform(-0.1, 0.1, 3))
        pos, vel, camera, scalars, times, ned = assemble_state(
            values, previous, interval, values[8], mount, home, np.array(path)
        )
        lat, lon, alt = values[5], values[6], values[7] * FT
        np.testing.assert_array_equal(pos, geodetic_to_ned(lat, lon, alt, lat0, lon0, alt0))
        t_ref, ned_ref = geodetic_path_to_ned(
            [path[i : i + 4] for i in range(0, 28, 4)], lat0, lon0, alt0, FT
        )
        np.testing.assert_array_equal(times, t_ref)
        np.testing.assert_array_equal(ned, ned_ref)
        np.testing.assert_array_equal(vel, np.array(values[:3]) * FT)
        reference = camera_axes_from_frd(body_to_ned(values[8], values[9], values[10]), mount)
        np.testing.assert_allclose(camera, reference, rtol=0, atol=4e-16)
        vn, ve, vd = vel.tolist()
        an, ae, ad = ((v - p) / interval for v, p in zip((vn, ve, vd), previous.tolist()))
        gamma = math.asin(max(-1.0, min(1.0, -vd / math.sqrt(vn * vn + ve * ve + vd * vd))))
        track = math.atan2(ve, vn)
        sg, cg, st, ct = math.sin(gamma), math.cos(gamma), math.sin(track), math.cos(track)
        expected = {
            "gamma": gamma,
            "track": track,
            "u_gamma_ach": (-sg * ct * an - sg * st * ae - cg * ad) + GRAVITY_MPS2 * cg,
            "u_psi_ach": -st * an + ct * ae,
            "alpha_deg": math.degrees(values[3]),
            "rudder_deg": math.degrees(values[13]),
            "r_deg_s": math.degrees(values[18]),
            "alt_msl_m": alt,
            "airspeed_mps": values[20] * FT,
        }
        got = dict(zip(_SCALARS, scalars.tolist()))
        assert {k: got[k] for k in expected} == expected
