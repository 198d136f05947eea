"""The coverage job's quick reacquisition suggestion for flat coverage gaps (seconds, no reconstruction).

The real planner runs in the ``quality`` job (``ofs assess``: geometry → predicted quality → targets →
``ofs_mission.reacq.plan_reacquisition``), whose mission becomes a reacquisition survey the phone flies.
Until that answer arrives, this suggestion is a small survey of the gap polygons (grown by a margin) in
just the directions that have gaps, planned by the ordinary survey planner.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from typing import Any

import shapely
from shapely.geometry import mapping

from ofs_mission.errors import OfsError
from ofs_mission.geo.area import json_lists
from ofs_mission.mission import Mission
from ofs_mission.mission_geojson import mission_to_geojson

log = logging.getLogger(__name__)
GAP_MARGIN_M = 10.0


def suggest_reacquisition(mission: Mission, gaps_local: dict[str, Any]) -> dict[str, Any] | None:
    """A mission that re-flies the gaps (``gaps_local``: direction → local-frame geometry), or None."""
    if not gaps_local:
        return None
    from ofs_mission.geo.area import load_area
    from ofs_mission.survey import plan_survey

    area_local = shapely.union_all([shapely.buffer(g, GAP_MARGIN_M, join_style="mitre") for g in gaps_local.values()])
    area_local = area_local.simplify(0.5)
    area_wgs = shapely.transform(area_local, mission.frame.to_wgs84_array)
    settings = replace(mission.settings, directions=tuple(gaps_local))
    try:
        plan = plan_survey(load_area(json_lists(mapping(area_wgs))), mission.camera, settings, mission.home)
    except OfsError as exc:
        log.warning("no reacquisition suggestion: %s", exc)
        return {"planner": "survey-of-gaps", "error": str(exc)}
    plan = replace(plan, name=f"{mission.name}-reacquisition")
    strips = [f for f in mission_to_geojson(plan)["features"] if f["properties"]["kind"] == "strip"]
    return {
        "planner": "survey-of-gaps",
        "directions": list(gaps_local),
        "image_count": plan.summary.image_count,
        "flight_time_s": round(plan.summary.flight_time_s, 1),
        "sortie_count": plan.summary.sortie_count,
        "strips": {"type": "FeatureCollection", "features": strips},
        "mission": plan.to_dict(),
    }

