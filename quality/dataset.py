"""One scene's training samples on disk: ``<scene>.npz`` (arrays) with the regions in ``ofs.regions/1``.

What ``ofs quality dataset`` will write per completed run and ``ofs quality train`` will read: region
descriptors, padded view features and mask, the observation rows, Base labels, and optional Sparse
targets, plus the feature column names so a file built with other columns is refused, not misread.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from ofs_mission.fileio import atomic_write_bytes
from ofs_mission.quality import regions_io
from ofs_mission.quality.errors import QualityError
from ofs_mission.quality.model_io import current_columns
from ofs_mission.quality.regions import RegionSet
from ofs_mission.quality.samples import SceneSamples

SCHEMA = "ofs.quality-samples/1"


@dataclass(frozen=True)
class StoredSparse:
    """Sparse samples of one scene: reduced-view regions' arrays, their g_sparse (log10-MSE, NaN where no
    Base region matched), r_drop, withholding variant and matched Base region index (−1: none)."""

    descriptors: np.ndarray  # (S, R)
    geometry: np.ndarray  # (S, V, G)
    image: np.ndarray  # (S, V, I)
    valid: np.ndarray  # (S, V)
    target_log10_mse: np.ndarray  # (S,)
    view_log10_mse: np.ndarray  # (S, V)
    r_drop: np.ndarray  # (S,)
    variant: np.ndarray  # (S,) int
    base_index: np.ndarray  # (S,) int


SPARSE_PREFIX, CUE_PREFIX = "sparse_", "cue_"


@dataclass(frozen=True)
class StoredScene:
    """The arrays of one scene as the trainer reads them."""

    name: str
    regions: RegionSet
    descriptors: np.ndarray  # (N, R)
    geometry: np.ndarray  # (N, V, G)
    image: np.ndarray  # (N, V, I)
    valid: np.ndarray  # (N, V)
    region_log10_mse: np.ndarray  # (N,), NaN where unobserved
    view_log10_mse: np.ndarray  # (N, V), NaN in padding
    sparse: StoredSparse | None = None
    cues: dict[str, np.ndarray] | None = None  # per-region baseline cues (baselines.RegionCueTable fields)
    info: dict | None = None  # provenance (run directory, withholding settings, …)


def packed_view_labels(samples: SceneSamples) -> np.ndarray:
    """(N, V) view log10-MSE of each packed slot, NaN in padding (needs Base labels)."""
    assert samples.labels is not None
    rows = samples.packed.rows
    view = np.full(rows.shape, np.nan, np.float32)
    view[rows >= 0] = samples.labels.view_log10_mse[rows[rows >= 0]]
    return view


def save_scene(path: str | Path, name: str, samples: SceneSamples, *, sparse: StoredSparse | None = None,
               cues: dict[str, np.ndarray] | None = None, info: dict | None = None) -> None:
    """Write one scene's samples (needs Base labels), optional Sparse samples and baseline cues, atomically."""
    if samples.labels is None:
        raise QualityError(f"scene {name}: no Base labels (error maps) to store")
    meta = {"schema": SCHEMA, "name": name, "columns": current_columns(samples.image.shape[1]),
            "regions": regions_io.to_dict(samples.regions), "info": info or {}}
    extra = {SPARSE_PREFIX + f.name: getattr(sparse, f.name) for f in fields(StoredSparse)} if sparse else {}
    extra.update({CUE_PREFIX + k: np.asarray(v) for k, v in (cues or {}).items()})
    buf = io.BytesIO()
    np.savez_compressed(buf, meta=np.array(json.dumps(meta, allow_nan=False)), descriptors=samples.descriptors,
                        geometry=samples.packed.geometry, image=samples.packed.image, valid=samples.packed.valid,
                        region_log10_mse=samples.labels.region_log10_mse.astype(np.float32),
                        view_log10_mse=packed_view_labels(samples), **extra)
    atomic_write_bytes(Path(path), buf.getvalue())


def load_scene(path: str | Path) -> StoredScene:
    """Read a file written by ``save_scene``; a file with other feature columns is refused."""
    try:
        with np.load(Path(path), allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
        meta = json.loads(str(arrays.pop("meta")))
    except (OSError, KeyError, ValueError) as exc:
        raise QualityError(f"{path}: not a quality samples file ({exc})") from None
    if meta.get("schema") != SCHEMA:
        raise QualityError(f"{path}: not an {SCHEMA} file")
    if meta.get("columns") != current_columns(arrays["image"].shape[-1]):
        raise QualityError(f"{path}: built with other feature columns; rebuild it with this version")
    sparse_keys = [k for k in arrays if k.startswith(SPARSE_PREFIX)]
    sparse = StoredSparse(**{k[len(SPARSE_PREFIX):]: arrays.pop(k) for k in sparse_keys}) if sparse_keys else None
    cue_keys = [k for k in arrays if k.startswith(CUE_PREFIX)]
    cues = {k[len(CUE_PREFIX):]: arrays.pop(k) for k in cue_keys} or None
    return StoredScene(name=meta["name"], regions=regions_io.from_dict(meta["regions"]), sparse=sparse, cues=cues,
                       info=meta.get("info") or {}, **arrays)
