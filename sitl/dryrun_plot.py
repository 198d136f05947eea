"""``dryrun.png``: the planned path against the flown path, with photos taken and missed, over the area."""

from __future__ import annotations

import numpy as np

from ofs_mission.mission import Mission
from ofs_mission.plotting import finish_map_png, plot_area, plot_home
from ofs_mission.sitl.dryrun_overlap import flown_xyz_m, planned_path_local
from ofs_mission.sitl.dryrun_report import DryRunReport
from ofs_mission.sitl.flightlog import SortieFlight

SORTIE_COLOURS = ("#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#17becf", "#8c564b", "#e377c2", "#bcbd22")


def render_dryrun_png(mission: Mission, flights: list[SortieFlight], report: DryRunReport) -> bytes:
    """Render the dry-run map in the local metric frame and return PNG bytes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 9), dpi=110)
    plot_area(ax, mission)
    for k, flight in enumerate(flights):
        colour = SORTIE_COLOURS[k % len(SORTIE_COLOURS)]
        plan = planned_path_local(mission, flight.sortie_index)
        ax.plot(plan[:, 0], plan[:, 1], color="black", lw=0.7, ls="--", alpha=0.8, zorder=4,
                label="planned path" if k == 0 else None)
        if flight.rows:
            xy = flown_xyz_m(mission, flight)
            ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=1.2, alpha=0.85, zorder=3,
                    label=f"flown, sortie {flight.sortie_index + 1}")
        taken = np.array([[s.x_m, s.y_m] for s in flight.taken]).reshape(-1, 2)
        missed = np.array([[s.x_m, s.y_m] for s in flight.missed]).reshape(-1, 2)
        ax.scatter(taken[:, 0], taken[:, 1], s=6, color=colour, edgecolor="none", zorder=4)
        if len(missed):
            ax.scatter(missed[:, 0], missed[:, 1], s=28, marker="x", color="red", zorder=5,
                       label="missed photo" if not any(f.missed for f in flights[:k]) else None)
    plot_home(ax, mission)
    taken_n = sum(s.photos_taken for s in report.sorties)
    missed_n = sum(s.photos_missed for s in report.sorties)
    verdict = "OK" if report.ok else f"{len(report.problems)} problem(s)"
    return finish_map_png(fig, ax, f"dry run ({report.engine}): {taken_n} photos, {missed_n} missed · {verdict}")
