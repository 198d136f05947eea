"""``plan_reacquisition(targets, captures, surface, camera, limits) -> (Mission, report)``: the stage function."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from ofs_mission.captures import CaptureManifest
from ofs_mission.errors import ReacquisitionError
from ofs_mission.flight_time import FlightModel
from ofs_mission.geo.camera import Camera
from ofs_mission.mission import Home, Mission
from ofs_mission.reacq.build import build_reacq_mission
from ofs_mission.reacq.candidates import Family, generate_candidates
from ofs_mission.reacq.config import ReacqConfig, ReacqLimits
from ofs_mission.reacq.coverage import CoverageState, coverage_state, strip_scores
from ofs_mission.reacq.grouping import CaptureTask, direction_bins, group_targets, merge_duplicates, select_targets
from ofs_mission.reacq.ordering import order_rows
from ofs_mission.reacq.package_select import Candidate, Selection, family_packages, greedy_select
from ofs_mission.reacq.support import (
    F,
    TaskTables,
    accept_rows,
    added_support,
    build_family_table,
    init_history,
    sample_support,
)
from ofs_mission.reacq.surface import SurfaceSamples, splat_occluder
from ofs_mission.reacq.targets import TargetOrigin, TargetSet, region_arrays
from ofs_mission.reacq.view_quality import Occluder, Views, camera_tan_halves

log = logging.getLogger(__name__)
Progress = Callable[[str, int, int], None]


@dataclass
class PlanState:
    """Everything the stages produced, for the report and the evaluation."""

    n_regions: int
    merged: np.ndarray
    targets: dict[str, np.ndarray]
    target_ids: list
    tasks: list[CaptureTask]
    families: list[Family]
    tables: dict[int, TaskTables]
    coverage: dict[int, CoverageState]
    selection: Selection
    support_before: dict[int, np.ndarray] = field(default_factory=dict)
    history_before: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    order: list = field(default_factory=list)


def existing_views(captures: CaptureManifest | None, origin: TargetOrigin) -> Views | None:
    """The initial survey's camera poses in the targets' ENU frame (z = height above the targets' origin)."""
    if captures is None or not captures.records:
        return None
    frame = origin.frame()
    recs = captures.records
    x, y = frame.to_local(np.array([r.lon_deg for r in recs]), np.array([r.lat_deg for r in recs]))
    z = np.array([r.alt_rel_m for r in recs]) + (captures.origin.alt_amsl_m - origin.alt_m)
    return Views.from_poses(np.column_stack([x, y, z]), np.array([r.gimbal_yaw_deg for r in recs]),
                            np.array([r.gimbal_pitch_deg for r in recs]),
                            np.array([r.width_px / (2 * r.fx_px) for r in recs]),
                            np.array([r.height_px / (2 * r.fy_px) for r in recs]))


def task_tables(task: CaptureTask, arr: dict[str, np.ndarray], tree: cKDTree | None, surface: SurfaceSamples,
                cfg: ReacqConfig) -> TaskTables:
    """Samples of a task: each target's centre plus up to k−1 surface samples on its surface within its radius."""
    t = task.targets
    pos, nrm = arr["pos"][t], arr["normal"][t]
    pts, nrms = pos[:, None, :], nrm[:, None, :]  # (n, 1 + k, 3): centre first, then nearest samples
    mask = np.ones((len(t), 1), bool)
    if tree is not None and cfg.samples_per_target > 1:
        k = min(cfg.samples_per_target + 4, len(surface.points))
        d, idx = (a.reshape(len(t), k) for a in tree.query(pos, k=k))
        ok = (d > 1e-6) & (d <= arr["radius"][t][:, None])
        ok &= np.einsum("tkc,tc->tk", surface.normals[idx], nrm) >= 0.7
        ok &= np.cumsum(ok, axis=1) <= cfg.samples_per_target - 1
        pts = np.concatenate([pts, surface.points[idx]], axis=1)
        nrms = np.concatenate([nrms, surface.normals[idx]], axis=1)
        mask = np.hstack([mask, ok])
    count = mask.sum(axis=1)
    centre = np.broadcast_to(np.arange(mask.shape[1]) == 0, mask.shape)[mask]
    e = np.zeros((0,), F)
    return TaskTables(task.index, pts[mask], nrms[mask], np.repeat(arr["confidence"][t], count),
                      np.repeat(arr["error"][t] / count, count), np.repeat(t, count), centre, e, e, e)


def _existing_azimuths(tt: TaskTables) -> np.ndarray:
    hu = tt.hu[tt.centre][tt.hq[tt.centre] > 0]
    return np.degrees(np.arctan2(hu[:, 0], hu[:, 1])) % 360.0 if len(hu) else np.zeros(0)


def prepare(targets: TargetSet, captures: CaptureManifest | None, surface: SurfaceSamples, camera: Camera,
            limits: ReacqLimits, cfg: ReacqConfig, occluder: Occluder | None, interval_mode: bool,
            progress: Progress | None = None) -> PlanState:
    """Steps 1–3 and the view tables: merge, select, group, candidates, qualities."""
    kept, merged = merge_duplicates(targets.regions, cfg.merge_radius_m, cfg.merge_normal_deg)
    chosen = select_targets(kept, limits.n_targets)
    if not chosen:
        raise ReacquisitionError("the targets file has no regions")
    arr = region_arrays(chosen)
    tasks = group_targets(arr["pos"], cfg.group_radius_m, cfg.max_task_extent_m, cfg.area_task_extent_m,
                          cfg.area_task_min_targets)
    existing = existing_views(captures, targets.origin)
    tree = cKDTree(surface.points) if len(surface.points) else None
    tables = {}
    for k, task in enumerate(tasks):
        tables[task.index] = task_tables(task, arr, tree, surface, cfg)
        init_history(tables[task.index], existing, cfg, occluder)
        if progress:
            progress("existing views", k + 1, len(tasks))
    families = generate_candidates(tasks, arr["pos"], arr["normal"], camera, cfg, limits, interval_mode,
                                   [_existing_azimuths(tables[t.index]) for t in tasks])
    tan_w, tan_h = camera_tan_halves(camera.sensor_width_mm, camera.effective_sensor_height_mm, camera.focal_length_mm)
    for k, fam in enumerate(families):
        tt = tables[fam.task]
        tt.families[fam.index] = build_family_table(fam, tt, tan_w, tan_h, cfg, occluder)
        if progress:
            progress("candidate views", k + 1, len(families))
    coverage = {}
    for task in tasks:
        tt = tables[task.index]
        weight = np.where(tt.centre, arr["error"][tt.target], 0.0)
        coverage[task.index] = coverage_state(list(tt.families.values()), weight, direction_bins(tt.normals),
                                              cfg.coverage_fraction, cfg.group_weight_fraction)
    model = FlightModel.from_camera(camera)
    return PlanState(len(targets.regions), merged, arr, [r.id for r in chosen], tasks, families, tables, coverage,
                     Selection(np.zeros(2), model, battery_s=camera.flight_time_s * (1.0 - cfg.reserve)),
                     support_before={t: sample_support(tt).copy() for t, tt in tables.items()},
                     history_before={t: (tt.hq.copy(), tt.hu.copy()) for t, tt in tables.items()})


def select(state: PlanState, limits: ReacqLimits, cfg: ReacqConfig, stages: tuple[str, ...] = ("coverage", "support"),
           ) -> None:
    """Steps 4–5: coverage greedy, then support greedy, both on the same selection and H."""
    cands = [Candidate(f.task, f.index, lo, hi) for f in state.families for lo, hi in family_packages(f)]
    scores = {f.index: strip_scores(state.tables[f.task].families[f.index]) for f in state.families}

    def cov_gain(c: Candidate, eff: list[int]) -> float:
        return state.coverage[c.task].gain(scores[c.family][eff].max(axis=0))

    def cov_accept(c: Candidate, eff: list[int]) -> None:
        state.coverage[c.task].add(scores[c.family][eff].max(axis=0))
        accept_rows(state.tables[c.task], state.tables[c.task].families[c.family], eff, cfg)

    def sup_gain(c: Candidate, eff: list[int]) -> float:
        tt = state.tables[c.task]
        return float(tt.w @ added_support(tt.families[c.family], eff))

    def sup_accept(c: Candidate, eff: list[int]) -> None:
        accept_rows(state.tables[c.task], state.tables[c.task].families[c.family], eff, cfg)

    if "coverage" in stages:
        greedy_select(cands, state.families, state.selection, limits, cov_gain, cov_accept, "coverage")
    if "support" in stages:
        greedy_select(cands, state.families, state.selection, limits, sup_gain, sup_accept, "support")


def plan_reacquisition(targets: TargetSet, captures: CaptureManifest | None, surface: SurfaceSamples,
                       camera: Camera, limits: ReacqLimits, config: ReacqConfig | None = None,
                       occluder: Occluder | None = None, progress: Progress | None = None,
                       ) -> tuple[Mission, dict]:
    """Plan complementary reacquisition strips for the worst regions; returns the mission and its report."""
    from ofs_mission.reacq.report import build_report
    from ofs_mission.settings import PlanSettings
    from ofs_mission.survey import capture_mode_for

    cfg = config or ReacqConfig()
    if occluder is None and cfg.occlusion == "splat" and len(surface.points):
        occluder = splat_occluder(surface)
    interval_mode = capture_mode_for(camera, PlanSettings()) == "interval"
    state = prepare(targets, captures, surface, camera, limits, cfg, occluder, interval_mode, progress)
    select(state, limits, cfg)
    state.order = order_rows(state.selection.all_rows(), np.zeros(2), initial=state.selection.tour)
    home = Home(lat_deg=targets.origin.lat_deg, lon_deg=targets.origin.lon_deg, alt_amsl_m=targets.origin.alt_m)

    def build() -> Mission:
        return build_reacq_mission(state.order, targets.origin.frame(), home, camera, cfg, interval_mode,
                                   state.targets["pos"][:, :2])

    mission, trimmed = build(), 0
    while not _within(mission, limits) and len(state.selection.log) > trimmed + 1:
        # the tour estimate is conservative, so this is rare: drop the last accepted packages' strips
        last = state.selection.log[-1 - trimmed]
        state.order = [(r, rev) for r, rev in state.order if not (r.family == last["family"] and r.row in last["rows"])]
        trimmed += 1
        mission = build()
    log.info("reacquisition: %d strips, %d images", len(mission.legs), mission.summary.image_count)
    report = build_report(state, mission, limits, cfg)
    report["selection"]["trimmed_packages"] = trimmed  # > 0: support_after is an upper bound
    return mission, report


def _within(mission: Mission, limits: ReacqLimits) -> bool:
    s = mission.summary
    return s.image_count <= limits.max_images and s.path_length_m <= limits.max_path_m and \
        s.flight_time_s <= limits.max_time_s
