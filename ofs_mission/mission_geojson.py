"""The mission as GeoJSON (strips, photo points, home, area) for QGIS or any web map."""

from __future__ import annotations

from typing import Any

from ofs_mission.mission import Mission


def mission_to_geojson(mission: Mission) -> dict[str, Any]:
    """A FeatureCollection: the area, one LineString per leg, one Point per photo, and home."""
    sortie_of = {i: s.index for s in mission.sorties for i in s.leg_indices}
    features: list[dict[str, Any]] = [
        {"type": "Feature", "geometry": mission.area, "properties": {"kind": "area"}},
        {
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": [mission.home.lon_deg, mission.home.lat_deg]},
            "properties": {"kind": "home"},
        },
    ]
    for leg in mission.legs:
        props = {
            "leg": leg.index, "direction": leg.direction, "sortie": sortie_of.get(leg.index),
            "gimbal_pitch_deg": leg.gimbal_pitch_deg, "heading_deg": leg.waypoints[0].heading_deg,
            "speed_m_s": leg.speed_m_s, "photos": leg.photo_count,
        }
        features.append({
            "type": "Feature",
            "geometry": {"type": "LineString", "coordinates": [[w.lon_deg, w.lat_deg] for w in leg.waypoints]},
            "properties": {"kind": "strip", **props},
        })
        for n, (lat, lon) in enumerate(leg.photos):
            features.append({
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [lon, lat]},
                "properties": {"kind": "photo", "leg": leg.index, "n": n, "direction": leg.direction},
            })
    return {"type": "FeatureCollection", "features": features}
