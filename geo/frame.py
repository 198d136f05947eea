"""A local metric frame centred on the survey area, so planning is plain Euclidean geometry.

A transverse-Mercator projection with its central meridian and origin at the area centre (scale 1)
keeps distortion below 1e-6 over a few kilometres, whatever UTM zone the area falls in.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pyproj import CRS, Transformer

WGS84 = CRS.from_epsg(4326)


@dataclass(frozen=True)
class LocalFrame:
    """East/north metres around (``origin_lat_deg``, ``origin_lon_deg``); x = east, y = north."""

    origin_lat_deg: float
    origin_lon_deg: float
    _forward: Transformer = field(init=False, repr=False, compare=False)
    _inverse: Transformer = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not (-90.0 <= self.origin_lat_deg <= 90.0 and -180.0 <= self.origin_lon_deg <= 180.0):
            raise ValueError(f"frame origin out of range: {self.origin_lat_deg}, {self.origin_lon_deg}")
        local = CRS.from_proj4(
            f"+proj=tmerc +lat_0={self.origin_lat_deg!r} +lon_0={self.origin_lon_deg!r} "
            "+k=1 +x_0=0 +y_0=0 +ellps=WGS84 +units=m +no_defs"
        )
        object.__setattr__(self, "_forward", Transformer.from_crs(WGS84, local, always_xy=True))
        object.__setattr__(self, "_inverse", Transformer.from_crs(local, WGS84, always_xy=True))

    def to_local(self, lon_deg, lat_deg):  # type: ignore[no-untyped-def]
        """WGS84 lon/lat (scalars or arrays) → local x/y in metres."""
        return self._forward.transform(lon_deg, lat_deg)

    def to_wgs84(self, x_m, y_m):  # type: ignore[no-untyped-def]
        """Local x/y in metres (scalars or arrays) → WGS84 lon/lat in degrees."""
        return self._inverse.transform(x_m, y_m)

    def to_local_array(self, lonlat: np.ndarray) -> np.ndarray:
        """(N, 2) lon/lat → (N, 2) x/y."""
        x, y = self.to_local(lonlat[:, 0], lonlat[:, 1])
        return np.column_stack([x, y])

    def to_wgs84_array(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) x/y → (N, 2) lon/lat."""
        lon, lat = self.to_wgs84(xy[:, 0], xy[:, 1])
        return np.column_stack([lon, lat])

    def to_dict(self) -> dict:
        return {"origin_lat_deg": self.origin_lat_deg, "origin_lon_deg": self.origin_lon_deg}

    @classmethod
    def from_dict(cls, data: dict) -> LocalFrame:
        return cls(origin_lat_deg=float(data["origin_lat_deg"]), origin_lon_deg=float(data["origin_lon_deg"]))
