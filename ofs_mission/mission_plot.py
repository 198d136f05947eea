"""``mission.png``: area, strips coloured by direction, photos, home and sortie boundaries."""

from __future__ import annotations

import numpy as np

from ofs_mission.mission import Mission
from ofs_mission.plotting import finish_map_png, plot_area, plot_home

DIRECTION_COLOURS = {"nadir": "#1f77b4", "N": "#d62728", "E": "#2ca02c", "S": "#ff7f0e", "W": "#9467bd"}


def render_mission_png(mission: Mission, title: str | None = None) -> bytes:
    """Render the plan map in the local metric frame and return PNG bytes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frame = mission.frame
    fig, ax = plt.subplots(figsize=(9, 9), dpi=110)
    plot_area(ax, mission)
    seen: set[str] = set()
    for leg in mission.legs:
        xy = frame.to_local_array(np.array([[w.lon_deg, w.lat_deg] for w in leg.waypoints]))
        colour = DIRECTION_COLOURS.get(leg.direction, "#8c564b")
        label = leg.direction if leg.direction not in seen else None
        seen.add(leg.direction)
        ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=1.0, alpha=0.8, label=label, zorder=2)
        photos = frame.to_local_array(np.array([[lon, lat] for lat, lon in leg.photos]))
        ax.scatter(photos[:, 0], photos[:, 1], s=2, color=colour, zorder=3)
    for sortie in mission.sorties[1:]:
        first = mission.legs[sortie.leg_indices[0]].waypoints[0]
        x, y = frame.to_local(first.lon_deg, first.lat_deg)
        ax.scatter([x], [y], marker="D", s=60, facecolor="none", edgecolor="black", zorder=5)
        ax.annotate(f"sortie {sortie.index + 1}", (x, y), xytext=(5, 5), textcoords="offset points", fontsize=8)
    plot_home(ax, mission)
    s = mission.summary
    return finish_map_png(fig, ax, title or f"{s.image_count} photos · {s.sortie_count} sorties · "
                                            f"{s.flight_time_s / 60:.1f} min")
