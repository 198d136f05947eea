"""``assess.png``: survey footprints, points coloured by predicted error, targets, reacquisition strips, home."""

from __future__ import annotations

from typing import Any

import numpy as np

from ofs_mission.captures import CaptureManifest
from ofs_mission.geo.frame import LocalFrame
from ofs_mission.mission import Mission
from ofs_mission.reacq.targets import TargetSet


def render_assess_png(frame: LocalFrame, survey: Mission, manifest: CaptureManifest, points: np.ndarray,
                      point_error: np.ndarray, targets: TargetSet, reacq: Mission, title: str) -> bytes:
    """The map of one assessment, north up, in the targets' local frame."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ofs_mission.mission_plot import DIRECTION_COLOURS
    from ofs_mission.plotting import finish_map_png
    from ofs_mission.quality.outputs import COLOUR_MAP

    fig, ax = plt.subplots(figsize=(9, 9), dpi=110)
    _area(ax, frame, survey)
    _footprints(ax, frame, survey, manifest)
    order = np.argsort(point_error, kind="stable")  # worst on top
    sc = ax.scatter(points[order, 0], points[order, 1], c=point_error[order], cmap=COLOUR_MAP, vmin=0, vmax=1,
                    s=4, lw=0, zorder=3, label="points")
    fig.colorbar(sc, ax=ax, shrink=0.7, label="predicted error")
    arr = targets.arrays()
    ax.scatter(arr["pos"][:, 0], arr["pos"][:, 1], s=90, facecolor="none", edgecolor="red", lw=1.6, zorder=5,
               label="targets")
    for k, (x, y) in enumerate(arr["pos"][:, :2]):
        ax.annotate(f"{k + 1}: {arr['error'][k]:.2f}", (x, y), xytext=(4, 4), textcoords="offset points",
                    fontsize=6, color="#900", zorder=6)
    seen: set[str] = set()
    for leg in reacq.legs:
        xy = frame.to_local_array(np.array([[lon, lat] for lat, lon in leg.photos]))
        colour = DIRECTION_COLOURS.get(leg.direction, "#444")
        ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=2.2, zorder=4,
                label=None if leg.direction in seen else f"reacq {leg.direction}")
        seen.add(leg.direction)
    hx, hy = frame.to_local(reacq.home.lon_deg, reacq.home.lat_deg)
    ax.scatter([hx], [hy], marker="s", s=80, color="black", zorder=7, label="home")
    return finish_map_png(fig, ax, title)


def _area(ax: Any, frame: LocalFrame, survey: Mission) -> None:
    import shapely
    from shapely.geometry import shape

    area = shapely.transform(shape(survey.area), frame.to_local_array)
    for poly in getattr(area, "geoms", [area]):
        ax.plot(*poly.exterior.xy, color="black", lw=1.2, zorder=2, label=None)


def _footprints(ax: Any, frame: LocalFrame, survey: Mission, manifest: CaptureManifest) -> None:
    """Ground footprints of the arrived frames (flat ground at the origin's height), light grey."""
    from ofs_mission.errors import GeometryError
    from ofs_mission.geo.footprint import compute_footprint

    if not manifest.records:
        return
    lonlat = np.array([[r.lon_deg, r.lat_deg] for r in manifest.records])
    xy = frame.to_local_array(lonlat)
    first = True
    for rec, (x, y) in zip(manifest.records, xy, strict=True):
        try:
            fp = compute_footprint(survey.camera, rec.alt_rel_m, rec.gimbal_pitch_deg, rec.gimbal_yaw_deg)
        except GeometryError:
            continue
        px, py = fp.polygon.exterior.xy
        ax.fill(np.asarray(px) + x, np.asarray(py) + y, color="#9bb", alpha=0.06, lw=0, zorder=1,
                label="survey footprints" if first else None)
        first = False
