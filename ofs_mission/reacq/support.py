"""Step 5: complementary directional support of candidate packages, planned jointly across targets.

``H`` (one state for the whole plan) holds, for every surface sample p of every target, the views that
already see it — the strongest initial-survey views, then the views of accepted strips — with each
view's quality ``Hq``, direction
``Hu`` (p → camera) and its best paired support inside H ``Hs``. For a candidate view v:

* best paired support ``bp(v) = max_u √(q_v q_u) R(∠(v, u))`` over u in H and the package's other views;
* existing nearby-direction support ``E(v) = max_u Hs_u · G₃₅(∠(v, u))`` (35° Gaussian kernel);
* the sample's added support ``g_p(A|H) = max(0, max_v∈A bp(v) − E(v))``.

A strip's views count for a sample only when at least ``min_new_positions`` of them see it. Every
candidate family is scored against every sample within ``candidate_reach_m`` of its photos, so a strip
planned for one capture task is credited with the targets of neighbouring tasks it also sees.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_matrix
from scipy.spatial import cKDTree

from ofs_mission.reacq.candidates import Family
from ofs_mission.reacq.config import ReacqConfig
from ofs_mission.reacq.view_quality import (
    Occluder,
    Views,
    directions,
    kernel_of_cos,
    pair_support_cos,
    view_quality_q,
)

F = np.float32


@dataclass
class FamilyTable:
    """One family's views (rows × photos, zero-padded) against the samples it sees, of any target."""

    family: int
    cols: np.ndarray  # (m_f,) sorted global sample indices the family's photos see (after the strip rule)
    q: np.ndarray  # (R, K, m_f) view quality after the strip rule
    u: np.ndarray  # (R, K, m_f, 3) unit directions sample → camera
    m_pair: np.ndarray  # (R, R, K, m_f): best pair support of (row r, photo k) with any photo of row r2
    bh: np.ndarray = field(default_factory=lambda: np.zeros(0, F))  # (R, K, m_f) best pair with H
    e: np.ndarray = field(default_factory=lambda: np.zeros(0, F))  # (R, K, m_f) existing nearby support
    seen: np.ndarray = field(init=False)  # local indices of the samples any photo of the family sees

    def __post_init__(self) -> None:
        self.seen = np.flatnonzero(self.q.max(axis=(0, 1)) > 0) if self.q.size else np.zeros(0, int)

    def local(self, global_idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(positions in ``global_idx``, local columns) of the given global samples this family sees."""
        pos = np.searchsorted(self.cols, global_idx)
        ok = pos < len(self.cols)
        ok[ok] = self.cols[pos[ok]] == global_idx[ok]
        return np.flatnonzero(ok), pos[ok]


@dataclass
class SampleTables:
    """All target samples of the plan (every task's), the global history H, and every family's table.

    H is one state for the whole plan: a strip accepted for one capture task adds its views to every
    sample it sees, whichever target or task the sample belongs to.
    """

    pts: np.ndarray  # (M, 3)
    normals: np.ndarray  # (M, 3)
    conf: np.ndarray  # (M,)
    w: np.ndarray  # (M,) support weight: the target's error shared among its samples
    target: np.ndarray  # (M,) index of the target a sample belongs to
    centre: np.ndarray  # (M,) True for the target centre samples (coverage works on these)
    hq: np.ndarray  # (M, N)
    hu: np.ndarray  # (M, N, 3)
    hs: np.ndarray  # (M, N)
    families: dict[int, FamilyTable] = field(default_factory=dict)

    _incidence: tuple[int, csr_matrix, list[int]] | None = field(default=None, repr=False)

    def families_seeing(self, global_idx: np.ndarray) -> list[FamilyTable]:
        """Family tables whose columns include any of the given samples (a sample × family incidence matrix)."""
        if self._incidence is None or self._incidence[0] != len(self.families):
            fams = list(self.families)
            rows = np.concatenate([self.families[f].cols for f in fams] + [np.zeros(0, int)])
            cols = np.repeat(np.arange(len(fams)), [len(self.families[f].cols) for f in fams])
            mat = csr_matrix((np.ones(len(rows), bool), (rows, cols)), shape=(len(self.pts), len(fams)))
            self._incidence = (len(fams), mat, fams)
        _, mat, keys = self._incidence
        return [self.families[keys[k]] for k in np.unique(mat[np.asarray(global_idx)].indices)]


def strip_rule(q: np.ndarray, min_quality: float, min_positions: int) -> np.ndarray:
    """Zero a row's qualities at samples it sees from fewer than ``min_positions`` photos (q: (R, K, m))."""
    seen = q >= min_quality
    ok = seen.sum(axis=1) >= min_positions  # (R, m)
    return np.where(seen & ok[:, None, :], q, 0.0).astype(F)


def row_pair_max(q: np.ndarray, u: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """(R, R, K, m): for each photo of row r, its best pair support with the photos of row r2."""
    r_n, k_n, m = q.shape
    qm = q.reshape(r_n * k_n, m).T  # (m, RK)
    um = np.ascontiguousarray(u.reshape(r_n * k_n, m, 3).transpose(1, 0, 2))  # (m, RK, 3)
    cos = um @ um.transpose(0, 2, 1)  # (m, RK, RK), batched BLAS
    s = pair_support_cos(qm[:, :, None] * qm[:, None, :], cos, lo, hi).reshape(m, r_n * k_n, r_n, k_n)
    return np.ascontiguousarray(s.max(axis=3).transpose(2, 1, 0).reshape(r_n, r_n, k_n, m)).astype(F)


def h_terms(q: np.ndarray, u: np.ndarray, hq: np.ndarray, hu: np.ndarray, hs: np.ndarray,
            cfg: ReacqConfig) -> tuple[np.ndarray, np.ndarray]:
    """Best pair with H and existing nearby-direction support of views q (V, m), u (V, m, 3); each (V, m).

    ``bh = max_u √(q q_u) R(∠)`` and ``e = max_u Hs_u G₃₅(∠)``, sharing one batched cosine product.
    """
    v_n, m = q.shape
    if hq.shape[1] == 0:
        return np.zeros((v_n, m), F), np.zeros((v_n, m), F)
    um = np.ascontiguousarray(u.transpose(1, 0, 2))  # (m, V, 3)
    cos = um @ hu.transpose(0, 2, 1)  # (m, V, N)
    bh = pair_support_cos(q.T[:, :, None] * hq[:, None, :], cos, cfg.stereo_min_deg, cfg.stereo_max_deg).max(-1)
    e = (hs[:, None, :] * kernel_of_cos(cos, cfg.kernel_sigma_deg)).max(-1)
    return bh.T.astype(F), e.T.astype(F)


def family_views(fam: Family, tan_w: float, tan_h: float) -> tuple[Views, np.ndarray]:
    """All photos of a family as Views, and their (row, photo) validity mask (R, K)."""
    k_n = max(r.n_images for r in fam.rows)
    pos, head, pitch, valid = [], [], [], np.zeros((len(fam.rows), k_n), bool)
    for j, row in enumerate(fam.rows):
        xy = np.vstack([row.photos_xy, np.repeat(row.photos_xy[-1:], k_n - row.n_images, axis=0)])
        pos.append(np.column_stack([xy, np.full(k_n, row.alt_m)]))
        head.append(np.full(k_n, row.heading_deg))
        pitch.append(np.full(k_n, row.pitch_deg))
        valid[j, : row.n_images] = True
    return Views.from_poses(np.vstack(pos), np.concatenate(head), np.concatenate(pitch), tan_w, tan_h), valid


def candidate_columns(views: Views, st: SampleTables, tree: cKDTree | None, reach_m: float) -> np.ndarray:
    """Sorted global samples within ``reach_m`` of any of the views (all samples when no tree)."""
    if tree is None:
        return np.arange(len(st.pts))
    if len(views) == 0:
        return np.zeros(0, int)
    centre = 0.5 * (views.pos.min(axis=0) + views.pos.max(axis=0))
    spread = float(np.linalg.norm(views.pos - centre, axis=1).max())
    near = np.asarray(tree.query_ball_point(centre, spread + reach_m), int)  # one ball around all photos
    d2 = np.min(np.sum((st.pts[near][:, None, :] - views.pos[None, :, :]) ** 2, axis=2), axis=1)
    return np.sort(near[d2 <= reach_m * reach_m])


def build_family_table(fam: Family, st: SampleTables, tan_w: float, tan_h: float, cfg: ReacqConfig,
                       occluder: Occluder | None, tree: cKDTree | None = None) -> FamilyTable:
    """Quality, strip rule and row-pair table of a family against every sample it sees; H terms by ``refresh``."""
    views, valid = family_views(fam, tan_w, tan_h)
    r_n, k_n = valid.shape
    cols = candidate_columns(views, st, tree, cfg.candidate_reach_m)
    q = view_quality_q(views, st.pts[cols], st.normals[cols], st.conf[cols], cfg.standoff_m, cfg.max_range_m,
                       occluder)
    q = strip_rule(q.reshape(r_n, k_n, -1) * valid[:, :, None], cfg.min_view_quality, cfg.min_new_positions)
    keep = np.flatnonzero(q.max(axis=(0, 1)) > 0)
    q = np.ascontiguousarray(q[:, :, keep])
    u = directions(views, st.pts[cols[keep]]).reshape(r_n, k_n, -1, 3).astype(F)
    ft = FamilyTable(fam.index, cols[keep], q, u, row_pair_max(q, u, cfg.stereo_min_deg, cfg.stereo_max_deg))
    refresh(ft, st, cfg)
    return ft


def refresh(ft: FamilyTable, st: SampleTables, cfg: ReacqConfig, idx: np.ndarray | None = None) -> None:
    """Recompute a family's best-pair-with-H and existing-support terms (at global samples ``idx``, default all)."""
    if idx is None:
        ft.bh, ft.e = np.zeros(ft.q.shape, F), np.zeros(ft.q.shape, F)
        loc = ft.seen
    else:
        loc = ft.local(np.asarray(idx))[1]
    if len(loc) == 0:
        return
    g = ft.cols[loc]
    r_n, k_n, _ = ft.q.shape
    q = ft.q[:, :, loc].reshape(r_n * k_n, len(loc))
    u = ft.u[:, :, loc].reshape(r_n * k_n, len(loc), 3)
    hq = st.hq[g]
    n = int((hq > 0).sum(axis=1).max()) if hq.size else 0  # H is sorted strongest first: zeros trail
    bh, e = h_terms(q, u, hq[:, :n], st.hu[g, :n], st.hs[g, :n], cfg)
    ft.bh[:, :, loc] = bh.reshape(r_n, k_n, len(loc))
    ft.e[:, :, loc] = e.reshape(r_n, k_n, len(loc))


def added_support(ft: FamilyTable, rows: list[int]) -> np.ndarray:
    """(m_f,): g_p(A|H) at the family's columns for the package made of ``rows`` of this family."""
    idx = np.asarray(rows)
    if ft.q.shape[-1] == 0:
        return np.zeros(0, F)
    within = ft.m_pair[np.ix_(idx, idx)].max(axis=1)  # (a, K, m)
    bp = np.maximum(ft.bh[idx], within)
    diff = np.where(ft.q[idx] > 0, bp - ft.e[idx], 0.0)
    return np.maximum(diff.max(axis=(0, 1)), 0.0)


def history_pairs(hq: np.ndarray, hu: np.ndarray, cfg: ReacqConfig) -> np.ndarray:
    """(m, N): each H view's best paired support with another view of H."""
    if hq.shape[1] == 0:
        return np.zeros(hq.shape, F)
    cos = hu @ hu.transpose(0, 2, 1)
    s = pair_support_cos(hq[:, :, None] * hq[:, None, :], cos, cfg.stereo_min_deg, cfg.stereo_max_deg)
    return s.max(axis=2).astype(F)


def accept_rows(st: SampleTables, ft: FamilyTable, rows: list[int], cfg: ReacqConfig) -> list[int]:
    """Add the rows' views to the global H (expected support); refresh every family where H changed.

    Only samples the new views see change, whichever target or task they belong to. Each touched
    sample's H is re-sorted (views that see it first, strongest first) and capped at
    ``max_history_views``. Returns the indices of the families that were refreshed.
    """
    idx = np.asarray(rows)
    if ft.q.shape[-1] == 0:
        return []
    nq = ft.q[idx].reshape(-1, ft.q.shape[-1]).T  # (m_f, aK)
    nu = np.moveaxis(ft.u[idx].reshape(-1, ft.u.shape[2], 3), 0, 1)  # (m_f, aK, 3)
    loc = np.flatnonzero(nq.max(axis=1) > 0)
    if len(loc) == 0:
        return []
    g = ft.cols[loc]
    hq = np.concatenate([st.hq[g], nq[loc]], axis=1).astype(F)
    hu = np.concatenate([st.hu[g], nu[loc]], axis=1).astype(F)
    order = np.argsort(-hq, axis=1, kind="stable")
    n_keep = min(cfg.max_history_views, max(1, int((hq > 0).sum(axis=1).max())))
    order = order[:, :n_keep]
    ix = np.arange(len(g))[:, None]
    hq, hu = hq[ix, order], hu[ix, order]
    width = st.hq.shape[1]
    if n_keep > width:  # grow H's width for everyone (zero columns are inert)
        pad = max(n_keep, width + width // 2) - width
        st.hq = np.pad(st.hq, ((0, 0), (0, pad)))
        st.hu = np.pad(st.hu, ((0, 0), (0, pad), (0, 0)))
        st.hs = np.pad(st.hs, ((0, 0), (0, pad)))
        width += pad
    st.hq[g], st.hu[g], st.hs[g] = 0.0, 0.0, 0.0
    st.hq[g, :n_keep], st.hu[g, :n_keep] = hq, hu
    st.hs[g, :n_keep] = history_pairs(hq, hu, cfg)
    refreshed = st.families_seeing(g)
    for other in refreshed:
        refresh(other, st, cfg, g)
    return [f.family for f in refreshed]


def sample_support(st: SampleTables) -> np.ndarray:
    """(M,): the best pair support each sample has in H."""
    return st.hs.max(axis=1) if st.hs.shape[1] else np.zeros(len(st.pts), F)


def init_history(tt: SampleTables, existing: Views | None, cfg: ReacqConfig, occluder: Occluder | None) -> None:
    """Fill H with the ``max_existing_views`` strongest initial-survey views of each sample."""
    m = len(tt.pts)
    if existing is None or len(existing) == 0:
        tt.hq, tt.hu, tt.hs = np.zeros((m, 0), F), np.zeros((m, 0, 3), F), np.zeros((m, 0), F)
        return
    reach = cfg.max_range_m
    lo, hi = tt.pts.min(axis=0) - reach, tt.pts.max(axis=0) + reach
    near = np.flatnonzero(np.all((existing.pos >= lo) & (existing.pos <= hi), axis=1))
    q = view_quality_q(existing.subset(near), tt.pts, tt.normals, tt.conf, cfg.standoff_m, reach, occluder)
    pi, vi = np.nonzero(q.T >= cfg.min_view_quality)  # sorted by sample
    val = q[vi, pi]
    order = np.lexsort((-val, pi))  # by sample, strongest first
    pi, vi, val = pi[order], vi[order], val[order]
    first = np.searchsorted(pi, pi)  # index of each sample's first pair
    rank = np.arange(len(pi)) - first
    keep = rank < cfg.max_existing_views
    n = int(rank[keep].max()) + 1 if keep.any() else 0  # as wide as the best-seen sample needs
    tt.hq = np.zeros((m, n), F)
    tt.hq[pi[keep], rank[keep]] = val[keep]
    vec = existing.pos[near][vi[keep]] - tt.pts[pi[keep]]
    tt.hu = np.zeros((m, n, 3), F)
    tt.hu[pi[keep], rank[keep]] = vec / np.maximum(np.linalg.norm(vec, axis=1, keepdims=True), 1e-9)
    tt.hs = history_pairs(tt.hq, tt.hu, cfg)
