"""The plant's geodetic conversions: the per-tick fast paths (one point in scalars, a path
compiled) give what the array form gives, to the bit (the path the verdict judges must not
depend on which one ran), and invert ned_to_geodetic."""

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
