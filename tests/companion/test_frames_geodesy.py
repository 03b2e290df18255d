"""The WGS-84 conversions of companion.frames against an independent geodesy (pymap3d)."""

from __future__ import annotations

import numpy as np
import pytest

from companion.frames import (
    ecef_from_geodetic,
    geodetic_from_ecef,
    geodetic_from_ned,
    ned_from_geodetic,
)

pymap3d = pytest.importorskip("pymap3d")

ORIGINS = [(47.397742, 8.545594, 488.0), (-33.85, 151.21, 0.0), (64.1, -21.9, 12.0), (0.5, 179.9, 0.0)]


@pytest.mark.parametrize("origin", ORIGINS)
def test_ned_to_geodetic_and_back_match_pymap3d_to_a_centimetre_over_5_km(origin) -> None:
    rng = np.random.default_rng(7)
    ned = np.column_stack([rng.uniform(-5000, 5000, 40), rng.uniform(-5000, 5000, 40), rng.uniform(-300, 50, 40)])
    lat, lon, alt = geodetic_from_ned(ned, *origin)
    lat_r, lon_r, alt_r = pymap3d.ned2geodetic(ned[:, 0], ned[:, 1], ned[:, 2], *origin)
    # 1 cm: 1e-2 / 6.4e6 rad = 9e-8 deg of latitude
    back = ned_from_geodetic(lat_r, lon_r, alt_r, *origin)
    assert np.max(np.abs(back - ned)) < 0.01
    n_r, e_r, d_r = pymap3d.geodetic2ned(lat, lon, alt, *origin)
    assert np.max(np.abs(np.column_stack([n_r, e_r, d_r]) - ned)) < 0.01
    assert np.max(np.abs(alt - alt_r)) < 0.01


def test_ecef_round_trip_and_pymap3d() -> None:
    lat, lon, alt = np.array([47.4, -80.0, 0.0]), np.array([8.5, 12.0, -170.0]), np.array([488.0, 10.0, -20.0])
    e = ecef_from_geodetic(lat, lon, alt)
    x, y, z = pymap3d.geodetic2ecef(lat, lon, alt)
    assert np.allclose(e, np.column_stack([x, y, z]), atol=1e-6)
    la, lo, h = geodetic_from_ecef(e)
    assert np.allclose(la, lat, atol=1e-11) and np.allclose(lo, lon, atol=1e-11) and np.allclose(h, alt, atol=1e-6)
