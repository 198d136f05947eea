"""Local frame: sub-millimetre round trips, true distances, and areas across a UTM zone border."""

import numpy as np
import pytest
from pyproj import Geod

from ofs_mission.geo.frame import LocalFrame


@pytest.mark.parametrize("lat0, lon0", [(47.37, 8.54), (48.1, 11.9999), (-33.86, 151.21), (64.1, -21.9)])
def test_round_trip_error_below_one_millimetre(lat0, lon0):
    frame = LocalFrame(origin_lat_deg=lat0, origin_lon_deg=lon0)
    rng = np.random.default_rng(1)
    lonlat = np.column_stack([lon0 + rng.uniform(-0.03, 0.03, 500), lat0 + rng.uniform(-0.02, 0.02, 500)])
    xy = frame.to_local_array(lonlat)
    back = frame.to_wgs84_array(xy)
    geod = Geod(ellps="WGS84")
    _, _, err_m = geod.inv(lonlat[:, 0], lonlat[:, 1], back[:, 0], back[:, 1])
    assert np.max(err_m) < 1e-3


def test_origin_maps_to_zero_and_axes_point_east_north():
    frame = LocalFrame(origin_lat_deg=47.37, origin_lon_deg=8.54)
    assert np.allclose(frame.to_local(8.54, 47.37), (0.0, 0.0), atol=1e-9)
    x, y = frame.to_local(8.541, 47.37)
    assert x > 70 and abs(y) < 1.0
    x, y = frame.to_local(8.54, 47.371)
    assert y == pytest.approx(111.2, abs=0.3) and abs(x) < 1e-6


def test_distances_match_the_geodesic_across_the_utm_border():
    """An area straddling the 12°E zone border (UTM 32/33) keeps true distances to 1e-5."""
    frame = LocalFrame(origin_lat_deg=48.1, origin_lon_deg=12.0)
    a, b = (11.985, 48.095), (12.015, 48.105)
    xa, ya = frame.to_local(*a)
    xb, yb = frame.to_local(*b)
    _, _, true_m = Geod(ellps="WGS84").inv(a[0], a[1], b[0], b[1])
    assert np.hypot(xb - xa, yb - ya) == pytest.approx(true_m, rel=1e-5)
