"""Shared finishing touches for the map PNGs (plan, dry run, reacquisition), in the local metric frame."""

from __future__ import annotations

import io
from typing import Any

from ofs_mission.mission import Mission


def plot_area(ax: Any, mission: Mission) -> None:
    """The survey area filled grey with a black outline; no-fly holes hatched."""
    import shapely
    from shapely.geometry import shape

    area = shapely.transform(shape(mission.area), mission.frame.to_local_array)
    for poly in getattr(area, "geoms", [area]):
        ax.fill(*poly.exterior.xy, color="#e8e8e8", zorder=0)
        ax.plot(*poly.exterior.xy, color="black", lw=1.5, zorder=1)
        for hole in poly.interiors:
            ax.fill(*hole.xy, color="white", hatch="//", edgecolor="#999", zorder=1)


def plot_home(ax: Any, mission: Mission) -> None:
    """The take-off point as a gold star."""
    hx, hy = mission.frame.to_local(mission.home.lon_deg, mission.home.lat_deg)
    ax.scatter([hx], [hy], marker="*", s=250, color="gold", edgecolor="black", zorder=6, label="home")


def finish_map_png(fig: Any, ax: Any, title: str) -> bytes:
    """Title, metric axes, equal aspect, grid and legend; render to PNG bytes and close the figure."""
    import matplotlib.pyplot as plt

    ax.set_title(title)
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()
