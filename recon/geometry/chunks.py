"""Overlapping chunks by capture footprint (the paper's SLRF layout).

Footprint centres are split by recursive bisection along the longer axis into disjoint *cores* of at
most ``chunk_images`` / (1 + ``overlap``) images. Each chunk is its core plus the nearest outside images
whose footprint centres lie within ``margin_m`` of the core's box, at most ``overlap`` × the core (at
least ``min_shared``), so neighbouring chunks share images (what the Sim(3) alignment stands on) while
the images solved over all chunks stay a fixed multiple of the survey (filling every chunk up to the cap
made that 1.5–1.9 × at 384–668 images, and the chunk stage superlinear).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ofs_mission.errors import ReconstructionError


@dataclass(frozen=True, kw_only=True)
class Chunk:
    """One chunk: its id, all image indices (core first), and the core it owns in the merged model."""

    id: int
    images: tuple[int, ...]
    core: tuple[int, ...]

    def to_dict(self) -> dict:
        """JSON form (indices are positions in the manifest)."""
        return {"id": self.id, "images": list(self.images), "core": list(self.core)}


def split_chunks(centres_xy: np.ndarray, chunk_images: int, margin_m: float,
                 overlap: float = 0.3, min_shared: int = 12) -> list[Chunk]:
    """Chunks over the footprint centres ``centres_xy`` (N, 2); one chunk when everything fits."""
    n = len(centres_xy)
    if chunk_images < 3:
        raise ReconstructionError(f"--chunk-images must be at least 3, got {chunk_images}")
    if n <= chunk_images:
        return [Chunk(id=0, images=tuple(range(n)), core=tuple(range(n)))]
    cap = max(2, min(int(chunk_images / (1.0 + overlap)), chunk_images - min_shared))
    cores = _bisect(np.arange(n), centres_xy, cap)
    chunks = []
    for cid, core in enumerate(cores):
        lo, hi = centres_xy[core].min(axis=0), centres_xy[core].max(axis=0)
        gap = np.linalg.norm(np.maximum(0.0, np.maximum(lo - centres_xy, centres_xy - hi)), axis=1)
        gap[core] = np.inf
        extra = [int(i) for i in np.argsort(gap, kind="stable") if gap[i] <= margin_m]
        extra = extra[:min(chunk_images - len(core), max(min_shared, int(round(overlap * len(core)))))]
        chunks.append(Chunk(id=cid, images=tuple(int(i) for i in core) + tuple(extra),
                            core=tuple(int(i) for i in core)))
    return chunks


def _bisect(idx: np.ndarray, xy: np.ndarray, cap: int) -> list[np.ndarray]:
    if len(idx) <= cap:
        return [np.sort(idx)]
    pts = xy[idx]
    axis = int(np.argmax(pts.max(axis=0) - pts.min(axis=0)))
    parts = -(-len(idx) // cap)  # split so both halves fill their caps evenly
    left_n = (parts // 2) * len(idx) // parts
    order = idx[np.argsort(pts[:, axis], kind="stable")]
    return _bisect(order[:left_n], xy, cap) + _bisect(order[left_n:], xy, cap)


def shared_images(a: Chunk, b: Chunk) -> list[int]:
    """Image indices two chunks have in common."""
    return sorted(set(a.images) & set(b.images))
