"""The operator's status page at ``/``: area, strips, captures received and gaps as inline SVG.

No map tiles and no JavaScript (there is no internet in the field): the page is drawn on the server
in the survey's local metric frame and refreshes itself every few seconds. The browser authenticates
once with ``/?token=…`` (the URL ``ofs serve`` prints); the token then lives in an HttpOnly cookie.
"""

from __future__ import annotations

import html
from typing import Any

import numpy as np
from fastapi import APIRouter, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from shapely.geometry import shape

from ofs_mission.service.app import state_of
from ofs_mission.service.auth import COOKIE_NAME, bearer_from_header, token_matches
from ofs_mission.service.storage import SERVER_ID

router = APIRouter(include_in_schema=False)
COLOURS = {"nadir": "#1f77b4", "N": "#2ca02c", "E": "#ff7f0e", "S": "#9467bd", "W": "#8c564b"}
SIZE_PX = 640
REFRESH_S = 5


@router.get("/", response_class=HTMLResponse)
def status(request: Request, token: str | None = None, survey: str | None = None) -> Response:
    """The status page; 401 without the token (query once, then cookie)."""
    state = state_of(request)
    if token is not None and token_matches(state.token, token):
        target = f"/?survey={survey}" if survey and SERVER_ID.match(survey) else "/"
        reply = RedirectResponse(target, status_code=303)
        reply.set_cookie(COOKIE_NAME, token, httponly=True, samesite="strict")
        return reply
    offered = request.cookies.get(COOKIE_NAME) or bearer_from_header(request.headers.get("authorization"))
    if not token_matches(state.token, offered):
        body = "<h1>401</h1><p>Open the URL that <code>ofs serve</code> printed (<code>/?token=…</code>).</p>"
        return HTMLResponse(_page("OpenFlyScan", body, refresh=False), status_code=401)
    surveys = state.store.list_surveys()
    chosen = next((s for s in surveys if s["id"] == survey), surveys[-1] if surveys else None)
    return HTMLResponse(_page("OpenFlyScan workstation", _body(request, surveys, chosen)))


def _body(request: Request, surveys: list[dict[str, Any]], chosen: dict[str, Any] | None) -> str:
    from ofs_mission.service.routes_surveys import progress_view

    items = "".join(f'<li><a href="/?survey={s["id"]}">{html.escape(s["name"])}</a> · {s["id"]} · '
                    f'{s["capture_count"]} captures</li>' for s in surveys)
    parts = [f"<ul id='surveys'>{items or '<li>no survey yet</li>'}</ul>"]
    if chosen is None:
        return "".join(parts)
    state = state_of(request)
    mission = state.mission(chosen["id"])
    captures = state.store.list_captures(chosen["id"])
    job = state.store.latest_job(chosen["id"], "coverage")
    report = job["result"] if job else None
    assessment = latest_assessment(state.store, chosen["id"])
    prog = progress_view(mission, captures)
    parts.append(f"<h2>{html.escape(chosen['name'])} <small>{chosen['id']}</small></h2>")
    parts.append(f"<p id='received'>Received captures: <b id='received-count'>{len(captures)}</b> of "
                 f"{prog['planned_images']} planned</p>")
    parts.append(_svg(mission, captures, report, assessment))
    rows = "".join(f"<tr><td>{s['number']}</td><td>{s['received_images']} / {s['planned_images']}</td>"
                   f"<td>{s['legs_complete']} / {s['legs_total']}</td></tr>" for s in prog["sorties"])
    parts.append(f"<table><tr><th>sortie</th><th>images</th><th>strips complete</th></tr>{rows}</table>")
    parts.append(_coverage_table(report))
    parts.append(targets_table(assessment))
    return "".join(parts)


def _coverage_table(report: dict[str, Any] | None) -> str:
    if not report:
        return "<p id='coverage'>No coverage assessment yet.</p>"
    rows = "".join(
        f"<tr><td>{html.escape(d)}</td><td>{v['received_images']} / {v['planned_images']}</td>"
        f"<td>{_fmt(v['front_overlap']['min'])} (plan {v['planned_front_overlap']:.2f})</td>"
        f"<td>{_fmt(v['side_overlap']['min'])} (plan {v['planned_side_overlap']:.2f})</td>"
        f"<td>{v['gap_area_m2']:.0f}</td></tr>" for d, v in report["directions"].items())
    return (f"<p id='coverage'>Coverage: <b id='gap-count'>{report['gap_count']}</b> gap(s), "
            f"{report['gap_area_m2']:.0f} m² (from {report['received_images']} images)</p>"
            "<table><tr><th>direction</th><th>images</th><th>min front overlap</th><th>min side overlap</th>"
            f"<th>gap m²</th></tr>{rows}</table>")


def _svg(mission: Any, captures: list[Any], report: dict[str, Any] | None,
         assessment: dict[str, Any] | None = None) -> str:
    """Area, strips, received positions, gaps, and the latest assessment's targets and proposed strips."""
    frame = mission.frame
    area = shape(mission.area)
    extent = [np.asarray(area.convex_hull.exterior.coords)[:, :2]]
    extent.append(np.array([[w.lon_deg, w.lat_deg] for leg in mission.legs for w in leg.waypoints]))
    extent.append(np.array([[mission.home.lon_deg, mission.home.lat_deg]]))
    if assessment:
        extent += [line for line in assessment["strips"] if len(line)]
        extent += [np.array([m["lonlat"] for m in assessment["markers"]]).reshape(-1, 2)]
    xy = frame.to_local_array(np.concatenate(extent))
    lo, hi = xy.min(axis=0) - 20.0, xy.max(axis=0) + 20.0
    lo, hi = (lo + hi) / 2 - (hi - lo).max() / 2, (lo + hi) / 2 + (hi - lo).max() / 2  # square, centred
    scale = SIZE_PX / float(max(hi - lo))

    def pts(lonlat: np.ndarray) -> str:
        p = frame.to_local_array(np.asarray(lonlat, dtype=float).reshape(-1, 2))
        return " ".join(f"{(x - lo[0]) * scale:.1f},{(hi[1] - y) * scale:.1f}" for x, y in p)

    out = [f"<svg id='map' xmlns='http://www.w3.org/2000/svg' width='{SIZE_PX}' height='{SIZE_PX}' "
           f"style='background:#f4f1ea'>"]
    for poly in getattr(area, "geoms", [area]):
        out.append(f"<polygon class='area' points='{pts(np.asarray(poly.exterior.coords))}' "
                   "fill='#d9e8c8' stroke='#4a7' stroke-width='2'/>")
        for ring in poly.interiors:
            out.append(f"<polygon class='hole' points='{pts(np.asarray(ring.coords))}' fill='#f4f1ea' stroke='#a44'/>")
    for leg in mission.legs:
        line = np.array([[w.lon_deg, w.lat_deg] for w in leg.waypoints])
        out.append(f"<polyline class='strip' points='{pts(line)}' fill='none' stroke-opacity='0.5' "
                   f"stroke='{COLOURS.get(leg.direction, '#555')}'/>")
    for gap in (report or {}).get("gaps", {}).get("features", []):
        for poly in getattr(shape(gap["geometry"]), "geoms", [shape(gap["geometry"])]):
            out.append(f"<polygon class='gap' points='{pts(np.asarray(poly.exterior.coords))}' "
                       "fill='#e33' fill-opacity='0.45' stroke='#c00'/>")
    if captures:
        lonlat = np.array([[c.metadata["lon_deg"], c.metadata["lat_deg"]] for c in captures])
        for c, p in zip(captures, pts(lonlat).split(" "), strict=True):
            x, y = p.split(",")
            colour = COLOURS.get(mission.legs[c.leg].direction, "#555") if c.leg < len(mission.legs) else "#555"
            out.append(f"<circle class='capture' cx='{x}' cy='{y}' r='2.5' fill='{colour}'/>")
    out += _assessment_svg(assessment, pts)
    hx, hy = pts(np.array([[mission.home.lon_deg, mission.home.lat_deg]])).split(",")
    out.append(f"<rect class='home' x='{float(hx) - 5}' y='{float(hy) - 5}' width='10' height='10' fill='#000'/>")
    legend = " ".join(f"<tspan fill='{c}'>■ {d}</tspan>" for d, c in COLOURS.items())
    out.append(f"<text x='8' y='{SIZE_PX - 8}' font-size='12'>N ↑ · {100 * scale:.0f} px = 100 m · {legend} "
               "<tspan fill='#c00'>■ gap</tspan> · <tspan fill='#e0a'>▬ proposed strip</tspan> · "
               "● target (predicted error) · ■ home</text></svg>")
    return "".join(out)


def latest_assessment(store: Any, survey_id: str) -> dict[str, Any] | None:
    """Markers (lon/lat, predicted error) and proposed strips (lon/lat lines) of the newest quality job."""
    import json

    from ofs_mission.mission import load_mission
    from ofs_mission.service.quality_job import job_dir

    job = store.latest_job(survey_id, "quality")
    if job is None:
        return None
    out = job_dir(store, survey_id, job["id"]) / "out"
    try:
        features = json.loads((out / "markers.geojson").read_text())["features"]
        reacq = load_mission(out / "mission.json")
    except (OSError, ValueError, KeyError):
        return None
    markers = [{"lonlat": f["geometry"]["coordinates"][:2], **f["properties"]} for f in features]
    strips = [np.array([[lon, lat] for lat, lon in leg.photos]) for leg in reacq.legs]
    return {"job": job["id"], "markers": markers, "strips": strips, "images": reacq.summary.image_count,
            "reacquisition_survey": (job["result"] or {}).get("reacquisition_survey")}


def _assessment_svg(assessment: dict[str, Any] | None, pts: Any) -> list[str]:
    if not assessment:
        return []
    from ofs_mission.quality.outputs import error_colours

    out = [f"<polyline class='reacq-strip' points='{pts(line)}' fill='none' stroke='#e0a' stroke-width='3'/>"
           for line in assessment["strips"] if len(line) > 1]
    errors = np.array([m["predicted_error"] for m in assessment["markers"]], float)
    for m, rgb in zip(assessment["markers"], error_colours(errors), strict=True):
        x, y = pts(np.array([m["lonlat"]])).split(",")
        fill = "#" + "".join(f"{int(c):02x}" for c in rgb)
        out.append(f"<circle class='marker' cx='{x}' cy='{y}' r='6' fill='{fill}' stroke='#000' "
                   f"data-error='{m['predicted_error']:.3f}'><title>target {m['rank']}: predicted error "
                   f"{m['predicted_error']:.2f}</title></circle>"
                   f"<text class='marker-label' x='{float(x) + 7:.1f}' y='{float(y) - 4:.1f}' font-size='10'>"
                   f"{m['rank']}: {m['predicted_error']:.2f}</text>")
    return out


def targets_table(assessment: dict[str, Any] | None) -> str:
    """Each target's rank, predicted error and height, and the size of the proposed reacquisition."""
    if not assessment:
        return "<p id='assessment'>No quality assessment yet.</p>"
    rows = "".join(f"<tr><td>{m['rank']}</td><td>{m['predicted_error']:.2f}</td><td>{m['height_m']:.1f}</td>"
                   f"<td>{m['radius_m']:.1f}</td></tr>" for m in assessment["markers"])
    return (f"<p id='assessment'>Quality assessment {assessment['job']}: <b id='target-count'>"
            f"{len(assessment['markers'])}</b> target(s); proposed reacquisition: {len(assessment['strips'])} "
            f"strips, {assessment['images']} images (survey {html.escape(str(assessment['reacquisition_survey']))})"
            "</p><table id='targets'><tr><th>target</th><th>predicted error</th><th>height m</th>"
            f"<th>radius m</th></tr>{rows}</table>")


def _fmt(value: float | None) -> str:
    return "–" if value is None else f"{value:.2f}"


def _page(title: str, body: str, refresh: bool = True) -> str:
    meta = f"<meta http-equiv='refresh' content='{REFRESH_S}'>" if refresh else ""
    return (f"<!doctype html><html><head><meta charset='utf-8'>{meta}<title>{html.escape(title)}</title>"
            "<style>body{font-family:sans-serif;margin:1.5em}table{border-collapse:collapse;margin:1em 0}"
            "td,th{border:1px solid #bbb;padding:2px 8px}</style></head>"
            f"<body><h1>{html.escape(title)}</h1>{body}</body></html>")
