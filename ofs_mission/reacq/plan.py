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
from ofs_mission.reacq.coverage import N_DIRECTIONS, CoverageState, FamilyItems, coverage_state, strip_scores
from ofs_mission.reacq.grouping import (
    CaptureTask,
    direction_index,
    group_targets,
    merge_duplicates,
    principal_directions,
    select_targets,
)
from ofs_mission.reacq.ordering import order_rows
from ofs_mission.reacq.package_select import Candidate, Selection, family_packages, greedy_select
from ofs_mission.reacq.support import (
    F,
    SampleTables,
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
    tables: SampleTables  # all samples, the global H and every family's table
    coverage: CoverageState
    fam_items: dict[int, FamilyItems]
    selection: Selection
    target_task: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    support_before: np.ndarray = field(default_factory=lambda: np.zeros(0))
    history_before: tuple[np.ndarray, np.ndarray] = field(default_factory=lambda: (np.zeros(0), np.zeros(0)))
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


def target_samples(arr: dict[str, np.ndarray], tree: cKDTree | None, surface: SurfaceSamples,
                   cfg: ReacqConfig) -> SampleTables:
    """Samples of all targets: each centre plus up to k−1 surface samples on its surface within its radius."""
    n = len(arr["pos"])
    pos, nrm = arr["pos"], arr["normal"]
    pts, nrms = pos[:, None, :], nrm[:, None, :]  # (n, 1 + k, 3): centre first, then nearest samples
    mask = np.ones((n, 1), bool)
    if tree is not None and cfg.samples_per_target > 1:
        k = min(cfg.samples_per_target + 4, len(surface.points))
        d, idx = (a.reshape(n, k) for a in tree.query(pos, k=k))
        ok = (d > 1e-6) & (d <= arr["radius"][:, None])
        ok &= np.einsum("tkc,tc->tk", surface.normals[idx], nrm) >= 0.7
        ok &= np.cumsum(ok, axis=1) <= cfg.samples_per_target - 1
        pts = np.concatenate([pts, surface.points[idx]], axis=1)
        nrms = np.concatenate([nrms, surface.normals[idx]], axis=1)
        mask = np.hstack([mask, ok])
    count = mask.sum(axis=1)
    centre = np.broadcast_to(np.arange(mask.shape[1]) == 0, mask.shape)[mask]
    e = np.zeros((0,), F)
    return SampleTables(pts[mask], nrms[mask], np.repeat(arr["confidence"], count),
                        np.repeat(arr["error"] / count, count), np.repeat(np.arange(n), count), centre, e, e, e)


def _existing_azimuths(st: SampleTables, targets: np.ndarray) -> np.ndarray:
    sel = st.centre & np.isin(st.target, targets)
    hu = st.hu[sel][st.hq[sel] > 0]
    return np.degrees(np.arctan2(hu[:, 0], hu[:, 1])) % 360.0 if len(hu) else np.zeros(0)


def coverage_items(st: SampleTables, arr: dict[str, np.ndarray], target_task: np.ndarray, families: list[Family],
                   cfg: ReacqConfig) -> tuple[CoverageState, dict[int, FamilyItems]]:
    """Items (target × principal direction), their region–direction groups, and what each family scores."""
    need = principal_directions(arr["normal"], cfg.oblique_pitch_deg, cfg.principal_max_deg)  # (n, 5)
    it_target, it_dir = np.nonzero(need)
    centre = np.full(len(arr["pos"]), -1)
    centre[st.target[st.centre]] = np.flatnonzero(st.centre)
    group = target_task[it_target] * N_DIRECTIONS + it_dir
    fam_items = {}
    for fam in families:
        ft = st.families[fam.index]
        d = direction_index(fam.rows[0].look_az_deg, fam.rows[0].pitch_deg)
        cand = np.flatnonzero(it_dir == d)
        pos, cols = ft.local(centre[it_target[cand]])
        fam_items[fam.index] = FamilyItems(cand[pos], cols)
    cs = coverage_state(st.families, fam_items, arr["error"][it_target], group, it_target, cfg.coverage_fraction,
                        cfg.group_weight_fraction)
    return cs, fam_items


def prepare(targets: TargetSet, captures: CaptureManifest | None, surface: SurfaceSamples, camera: Camera,
            limits: ReacqLimits, cfg: ReacqConfig, occluder: Occluder | None, interval_mode: bool,
            progress: Progress | None = None, five_only: bool = False) -> PlanState:
    """Steps 1–3 and the view tables: merge, select, group, candidates, qualities (one global H)."""
    kept, merged = merge_duplicates(targets.regions, cfg.merge_radius_m, cfg.merge_normal_deg)
    chosen = select_targets(kept, limits.n_targets)
    if not chosen:
        raise ReacquisitionError("the targets file has no regions")
    arr = region_arrays(chosen)
    tasks = group_targets(arr["pos"], cfg.group_radius_m, cfg.max_task_extent_m, cfg.area_task_extent_m,
                          cfg.area_task_min_targets)
    target_task = np.zeros(len(chosen), int)
    for t in tasks:
        target_task[t.targets] = t.index
    existing = existing_views(captures, targets.origin)
    tree = cKDTree(surface.points) if len(surface.points) else None
    st = target_samples(arr, tree, surface, cfg)
    init_history(st, existing, cfg, occluder)
    if progress:
        progress("existing views", 1, 1)
    families = generate_candidates(tasks, arr["pos"], arr["normal"], camera, cfg, limits, interval_mode,
                                   [_existing_azimuths(st, t.targets) for t in tasks], five_only=five_only)
    tan_w, tan_h = camera_tan_halves(camera.sensor_width_mm, camera.effective_sensor_height_mm, camera.focal_length_mm)
    sample_tree = cKDTree(st.pts)
    for k, fam in enumerate(families):
        st.families[fam.index] = build_family_table(fam, st, tan_w, tan_h, cfg, occluder, sample_tree)
        if progress:
            progress("candidate views", k + 1, len(families))
    coverage, fam_items = coverage_items(st, arr, target_task, families, cfg)
    model = FlightModel.from_camera(camera)
    return PlanState(len(targets.regions), merged, arr, [r.id for r in chosen], tasks, families, st, coverage,
                     fam_items, Selection(np.zeros(2), model, battery_s=camera.flight_time_s * (1.0 - cfg.reserve)),
                     target_task=target_task, support_before=sample_support(st).copy(),
                     history_before=(st.hq.copy(), st.hu.copy()))


def candidates_of(state: PlanState) -> list[Candidate]:
    """Every package (contiguous row range) of every family."""
    return [Candidate(f.task, f.index, lo, hi) for f in state.families for lo, hi in family_packages(f)]


def select(state: PlanState, limits: ReacqLimits, cfg: ReacqConfig, stages: tuple[str, ...] = ("coverage", "support"),
           ) -> None:
    """Steps 4–5: coverage greedy, then support greedy, both on the same selection and the global H."""
    cands = candidates_of(state)
    st, cs = state.tables, state.coverage
    scores = {f.index: strip_scores(st.families[f.index])[:, state.fam_items[f.index].cols] for f in state.families}
    group_fams: dict[int, set[int]] = {}
    for f, fi in state.fam_items.items():
        for g in np.unique(cs.group[fi.items]):
            group_fams.setdefault(int(g), set()).add(f)

    def cov_gain(c: Candidate, eff: list[int]) -> float:
        fi = state.fam_items[c.family]
        return cs.gain(fi.items, scores[c.family][eff].max(axis=0)) if len(fi.items) else 0.0

    def cov_accept(c: Candidate, eff: list[int]) -> set[int]:
        fi = state.fam_items[c.family]
        changed: np.ndarray = cs.add(fi.items, scores[c.family][eff].max(axis=0), len(state.selection.log) - 1) \
            if len(fi.items) else np.zeros(0, int)
        accept_rows(st, st.families[c.family], eff, cfg)
        return set().union(*(group_fams.get(int(g), set()) for g in changed))

    def sup_gain(c: Candidate, eff: list[int]) -> float:
        ft = st.families[c.family]
        return float(st.w[ft.cols] @ added_support(ft, eff)) if len(ft.cols) else 0.0

    def sup_accept(c: Candidate, eff: list[int]) -> list[int]:
        return accept_rows(st, st.families[c.family], eff, cfg)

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

    def build(order: list) -> Mission:
        return build_reacq_mission(order, targets.origin.frame(), home, camera, cfg, interval_mode,
                                   state.targets["pos"][:, :2])

    mission, state.order, trimmed = trim_to_limits(state.order, state.selection.log, build, limits)
    log.info("reacquisition: %d strips, %d images", len(mission.legs), mission.summary.image_count)
    report = build_report(state, mission, limits, cfg)
    report["selection"]["trimmed_packages"] = trimmed  # > 0: support_after is an upper bound
    return mission, report


def trim_to_limits(order: list, accepted: list[dict], build: Callable[[list], Mission], limits: ReacqLimits,
                   ) -> tuple[Mission, list, int]:
    """Build the mission; while the built one breaks a limit, drop the last accepted package's strips.

    The tour estimate the selection checks is conservative, so this rarely trims; the first accepted
    package is never dropped. Returns (mission, order, packages trimmed).
    """
    mission, trimmed = build(order), 0
    while not _within(mission, limits) and len(accepted) > trimmed + 1:
        last = accepted[-1 - trimmed]
        order = [(r, rev) for r, rev in order if not (r.family == last["family"] and r.row in last["rows"])]
        trimmed += 1
        mission = build(order)
    return mission, order, trimmed


def _within(mission: Mission, limits: ReacqLimits) -> bool:
    s = mission.summary
    return s.image_count <= limits.max_images and s.path_length_m <= limits.max_path_m and \
        s.flight_time_s <= limits.max_time_s
