"""Step 5: complementary directional support of candidate packages, per capture task.

``H`` (per task) holds, for every surface sample p, the views that already see it — the strongest
initial-survey views, then the views of accepted strips — with each view's quality ``Hq``, direction
``Hu`` (p → camera) and its best paired support inside H ``Hs``. For a candidate view v:

* best paired support ``bp(v) = max_u √(q_v q_u) R(∠(v, u))`` over u in H and the package's other views;
* existing nearby-direction support ``E(v) = max_u Hs_u · G₃₅(∠(v, u))`` (35° Gaussian kernel);
* the sample's added support ``g_p(A|H) = max(0, max_v∈A bp(v) − E(v))``.

A strip's views count for a sample only when at least ``min_new_positions`` of them see it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ofs_mission.reacq.candidates import Family
from ofs_mission.reacq.config import ReacqConfig
from ofs_mission.reacq.view_quality import Occluder, Views, kernel_of_cos, pair_support_cos, view_quality

F = np.float32


@dataclass
class FamilyTable:
    """One family's views (rows × photos, zero-padded) against its task's samples."""

    family: int
    q: np.ndarray  # (R, K, m) view quality after the strip rule
    u: np.ndarray  # (R, K, m, 3) unit directions sample → camera
    m_pair: np.ndarray  # (R, R, K, m): best pair support of (row r, photo k) with any photo of row r2
    bh: np.ndarray = field(default_factory=lambda: np.zeros(0, F))  # (R, K, m) best pair with H
    e: np.ndarray = field(default_factory=lambda: np.zeros(0, F))  # (R, K, m) existing nearby support
    seen: np.ndarray = field(init=False)  # samples any photo of the family sees

    def __post_init__(self) -> None:
        self.seen = np.flatnonzero(self.q.max(axis=(0, 1)) > 0)


@dataclass
class TaskTables:
    """A task's samples, their history H and its families' tables."""

    task: int
    pts: np.ndarray  # (m, 3)
    normals: np.ndarray  # (m, 3)
    conf: np.ndarray  # (m,)
    w: np.ndarray  # (m,) support weight: the target's error shared among its samples
    target: np.ndarray  # (m,) index of the target a sample belongs to
    centre: np.ndarray  # (m,) True for the target centre samples (coverage works on these)
    hq: np.ndarray  # (m, N)
    hu: np.ndarray  # (m, N, 3)
    hs: np.ndarray  # (m, N)
    families: dict[int, FamilyTable] = field(default_factory=dict)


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


def build_family_table(fam: Family, tt: TaskTables, tan_w: float, tan_h: float, cfg: ReacqConfig,
                       occluder: Occluder | None) -> FamilyTable:
    """Quality, strip rule and row-pair table of a family; H-derived terms filled by ``refresh``."""
    views, valid = family_views(fam, tan_w, tan_h)
    r_n, k_n = valid.shape
    q, u = view_quality(views, tt.pts, tt.normals, tt.conf, cfg.standoff_m, cfg.max_range_m, occluder)
    q = strip_rule(q.reshape(r_n, k_n, -1) * valid[:, :, None], cfg.min_view_quality, cfg.min_new_positions)
    u = u.reshape(r_n, k_n, -1, 3).astype(F)
    ft = FamilyTable(fam.index, q, u, row_pair_max(q, u, cfg.stereo_min_deg, cfg.stereo_max_deg))
    refresh(ft, tt, cfg)
    return ft


def refresh(ft: FamilyTable, tt: TaskTables, cfg: ReacqConfig, idx: np.ndarray | None = None) -> None:
    """Recompute a family's best-pair-with-H and existing-support terms (at samples ``idx``, default all)."""
    if idx is None:
        ft.bh, ft.e = np.zeros(ft.q.shape, F), np.zeros(ft.q.shape, F)
        idx = ft.seen
    else:
        idx = np.intersect1d(idx, ft.seen, assume_unique=True)
    if len(idx) == 0:
        return
    r_n, k_n, _ = ft.q.shape
    q = ft.q[:, :, idx].reshape(r_n * k_n, len(idx))
    u = ft.u[:, :, idx].reshape(r_n * k_n, len(idx), 3)
    bh, e = h_terms(q, u, tt.hq[idx], tt.hu[idx], tt.hs[idx], cfg)
    ft.bh[:, :, idx] = bh.reshape(r_n, k_n, len(idx))
    ft.e[:, :, idx] = e.reshape(r_n, k_n, len(idx))


def added_support(ft: FamilyTable, rows: list[int]) -> np.ndarray:
    """(m,): g_p(A|H) for the package made of ``rows`` of this family."""
    idx = np.asarray(rows)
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


def accept_rows(tt: TaskTables, ft: FamilyTable, rows: list[int], cfg: ReacqConfig) -> None:
    """Add the rows' views to H (expected support), then refresh the task's families where H changed.

    Only samples the new views see change. Each sample's H columns are then compacted (views that see
    it first, strongest first) and capped at ``max_history_views``.
    """
    idx = np.asarray(rows)
    nq = ft.q[idx].reshape(-1, ft.q.shape[-1]).T  # (m, aK)
    nu = np.moveaxis(ft.u[idx].reshape(-1, ft.u.shape[2], 3), 0, 1)  # (m, aK, 3)
    touched = np.flatnonzero(nq.max(axis=1) > 0)
    if len(touched) == 0:
        return
    keep = nq.max(axis=0) > 0
    hq = np.concatenate([tt.hq, nq[:, keep]], axis=1).astype(F)
    hu = np.concatenate([tt.hu, nu[:, keep]], axis=1).astype(F)
    hs = np.concatenate([tt.hs, np.zeros((len(hq), int(keep.sum())), F)], axis=1)
    hs[touched] = history_pairs(hq[touched], hu[touched], cfg)
    order = np.argsort(-hq, axis=1, kind="stable")
    n_keep = min(cfg.max_history_views, max(1, int((hq > 0).sum(axis=1).max())))
    order = order[:, :n_keep]
    rows_ix = np.arange(len(hq))[:, None]
    tt.hq, tt.hu, tt.hs = hq[rows_ix, order], hu[rows_ix, order], hs[rows_ix, order]
    for other in tt.families.values():
        refresh(other, tt, cfg, touched)


def sample_support(tt: TaskTables) -> np.ndarray:
    """(m,): the best pair support each sample has in H."""
    return tt.hs.max(axis=1) if tt.hs.shape[1] else np.zeros(len(tt.pts), F)


def init_history(tt: TaskTables, existing: Views | None, cfg: ReacqConfig, occluder: Occluder | None) -> None:
    """Fill H with the ``max_existing_views`` strongest initial-survey views of each sample."""
    m = len(tt.pts)
    if existing is None or len(existing) == 0:
        tt.hq, tt.hu, tt.hs = np.zeros((m, 0), F), np.zeros((m, 0, 3), F), np.zeros((m, 0), F)
        return
    reach = cfg.max_range_m
    lo, hi = tt.pts.min(axis=0) - reach, tt.pts.max(axis=0) + reach
    near = np.flatnonzero(np.all((existing.pos >= lo) & (existing.pos <= hi), axis=1))
    q, u = view_quality(existing.subset(near), tt.pts, tt.normals, tt.conf, cfg.standoff_m, reach, occluder)
    q = np.where(q >= cfg.min_view_quality, q, 0.0)
    n = min(cfg.max_existing_views, len(near))
    top = np.argsort(-q, axis=0)[:n].T if len(near) else np.zeros((m, 0), int)  # (m, n)
    cols = np.arange(m)[:, None]
    tt.hq = q.T[cols, top].astype(F)
    tt.hu = np.moveaxis(u, 0, 1)[cols, top].astype(F)
    tt.hs = history_pairs(tt.hq, tt.hu, cfg)
