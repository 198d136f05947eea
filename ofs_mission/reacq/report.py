"""``reacq_report.json`` (what was selected and why, what it achieves) and ``reacq.png``."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ofs_mission.mission import Mission
from ofs_mission.plotting import finish_map_png, plot_home
from ofs_mission.reacq.config import ReacqConfig, ReacqLimits
from ofs_mission.reacq.coverage import N_DIRECTIONS
from ofs_mission.reacq.grouping import DIRECTIONS
from ofs_mission.reacq.metrics import directional_support
from ofs_mission.reacq.package_select import tour_cost
from ofs_mission.reacq.support import sample_support

if TYPE_CHECKING:
    from ofs_mission.reacq.plan import PlanState

SCHEMA = "ofs.reacq_report/1"
DIRECTIONAL_MAX_SAMPLES = 5000  # the directional measure is O(views²) per sample; skipped above this


def _r(x: float, nd: int = 4) -> float:
    return round(float(x), nd)


def support_summary(state: PlanState, cfg: ReacqConfig) -> dict[str, Any]:
    """Error-weighted mean best-pair (and directional) support of the target samples, before and after."""
    st = state.tables
    w = st.w
    out = {"best_pair_before": _r(np.average(state.support_before, weights=w)),
           "best_pair_after": _r(np.average(sample_support(st), weights=w))}
    if len(st.pts) <= DIRECTIONAL_MAX_SAMPLES:
        hq0, hu0 = state.history_before
        args = (cfg.stereo_min_deg, cfg.stereo_max_deg, cfg.kernel_sigma_deg)
        out["directional_before"] = _r(np.average(directional_support(hq0, hu0, st.normals, *args), weights=w))
        out["directional_after"] = _r(np.average(directional_support(st.hq, st.hu, st.normals, *args), weights=w))
    return out


def _coverage_groups(state: PlanState) -> list[dict[str, Any]]:
    """Per region–direction group: its targets, covered weight, and the accepted packages that covered it."""
    cs, log = state.coverage, state.selection.log
    fractions = cs.group_fractions()
    fams = state.families
    rows = []
    for g in sorted(set(int(x) for x in cs.group)):
        members = np.flatnonzero(cs.group == g).tolist()
        by = sorted({cs.covered_by[i] for i in members if i in cs.covered_by})
        frac = fractions.get(g)
        rows.append({
            "task": g // N_DIRECTIONS, "direction": DIRECTIONS[g % N_DIRECTIONS], "targets": int(len(members)),
            "with_candidates": int(np.count_nonzero(cs.best[members] > 0)),
            "covered_weight_fraction": None if frac is None else _r(frac),
            "satisfied": None if frac is None else frac >= cs.group_weight_fraction - 1e-9,
            "covered_by": [{"package": k, "family": log[k]["family"], "task": log[k]["task"],
                            "direction": fams[log[k]["family"]].direction, "rows": log[k]["rows"]} for k in by],
        })
    return rows


def _targets(state: PlanState) -> list[dict[str, Any]]:
    st, cs = state.tables, state.coverage
    after = sample_support(st)
    covered = cs.covered()
    out = []
    for p in np.flatnonzero(st.centre):
        k = int(st.target[p])
        items = np.flatnonzero(cs.target == k)
        out.append({"id": state.target_ids[k], "task": int(state.target_task[k]),
                    "error": _r(state.targets["error"][k]), "enu_m": [_r(v, 3) for v in state.targets["pos"][k]],
                    "principal_directions": [DIRECTIONS[int(cs.group[i]) % N_DIRECTIONS] for i in items],
                    "covered_directions": [DIRECTIONS[int(cs.group[i]) % N_DIRECTIONS] for i in items if covered[i]],
                    "support_before": _r(state.support_before[p]), "support_after": _r(after[p])})
    return out


def _rejections(state: PlanState) -> dict[str, Any]:
    rej = state.selection.rejected
    counts: dict[str, int] = {}
    for r in rej:
        counts[r["reason"]] = counts.get(r["reason"], 0) + 1
    return {"counts": counts, "height": [r for r in rej if r["reason"] == "height"][:50]}


def build_report(state: PlanState, mission: Mission, limits: ReacqLimits, cfg: ReacqConfig) -> dict[str, Any]:
    """The report dict (JSON-ready)."""
    sel = state.selection
    est_path, est_time = tour_cost(state.order, sel.home_xy, sel.model, sel.battery_s)
    s = mission.summary
    n_rows = sum(len(f.rows) for f in state.families)
    stages = [e["stage"] for e in sel.log]
    return {
        "schema": SCHEMA,
        "counts": {"regions_in": state.n_regions, "regions_after_merge": int(len(state.merged)),
                   "duplicates_merged": int(state.merged.sum()), "targets": len(state.target_ids),
                   "tasks": len(state.tasks), "families": len(state.families), "candidate_strips": n_rows,
                   "packages": sum(len(f.rows) * (len(f.rows) + 1) // 2 for f in state.families)},
        "limits": limits.to_dict(), "config": cfg.to_dict(),
        "selection": {"strips": len(mission.legs), "images": s.image_count,
                      "coverage_packages": stages.count("coverage"), "support_packages": stages.count("support"),
                      "accepted": sel.log, "rejected": _rejections(state)},
        "mission": {"image_count": s.image_count, "path_length_m": s.path_length_m,
                    "flight_time_s": s.flight_time_s, "sortie_count": s.sortie_count},
        "estimate": {"path_length_m": _r(est_path, 2), "flight_time_s": _r(est_time, 2)},
        "limits_met": {"max_images": s.image_count <= limits.max_images,
                       "max_path_m": s.path_length_m <= limits.max_path_m,
                       "max_time_s": s.flight_time_s <= limits.max_time_s},
        "coverage": _coverage_groups(state),
        "candidate_families": {"extra_families": cfg.extra_families,
                               "by_source": {k: sum(1 for f in state.families if f.source == k)
                                             for k in dict.fromkeys(f.source for f in state.families)}},
        "support": support_summary(state, cfg),
        "tasks": [{"index": t.index, "kind": t.kind, "targets": int(len(t.targets)), "extent_m": _r(t.extent_m, 2)}
                  for t in state.tasks],
        "targets": _targets(state),
    }


def render_reacq_png(mission: Mission, report: dict[str, Any], title: str = "") -> bytes:
    """Targets coloured by predicted error, selected strips by direction, and the transit route."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ofs_mission.mission_plot import DIRECTION_COLOURS

    fig, ax = plt.subplots(figsize=(9, 9), dpi=110)
    tg = report["targets"]
    pos = np.array([t["enu_m"] for t in tg]).reshape(-1, 3)
    sc = ax.scatter(pos[:, 0], pos[:, 1], c=[t["error"] for t in tg], cmap="magma_r", vmin=0, vmax=1, s=40,
                    edgecolor="black", lw=0.4, zorder=4, label="targets")
    fig.colorbar(sc, ax=ax, shrink=0.7, label="predicted error")
    frame = mission.frame
    home = np.array(frame.to_local(mission.home.lon_deg, mission.home.lat_deg))
    seen: set[str] = set()
    others = [d for d in dict.fromkeys(leg.direction for leg in mission.legs) if d not in DIRECTION_COLOURS]
    palette = plt.get_cmap("tab10")
    colours = {**DIRECTION_COLOURS, **{d: palette((k + 5) % 10) for k, d in enumerate(others)}}
    for sortie in mission.sorties:
        route = [home]
        for leg in mission.sortie_legs(sortie.index):
            xy = frame.to_local_array(np.array([[lon, lat] for lat, lon in leg.photos]))
            colour = colours[leg.direction]
            ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=2.0, label=None if leg.direction in seen else leg.direction)
            ax.scatter(xy[:, 0], xy[:, 1], s=6, color=colour, zorder=3)
            seen.add(leg.direction)
            route += [xy[0], xy[-1]]
        r = np.array([*route, home])
        ax.plot(r[:, 0], r[:, 1], ls="--", color="#777", lw=0.8, zorder=1,
                label="transit" if sortie.index == 0 else None)
    plot_home(ax, mission)
    s = mission.summary
    return finish_map_png(fig, ax, title or f"reacquisition: {len(mission.legs)} strips, {s.image_count} images, "
                                            f"{s.path_length_m:.0f} m, {s.flight_time_s / 60:.1f} min")
