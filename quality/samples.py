"""Training/prediction samples of one scene: regions, their views, features, packed tensors and labels.

This is the glue a ``quality dataset`` / ``quality predict`` stage calls once the geometry (points,
confidence cues, poses) and, for training, the splatting stage's per-view error maps exist.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ofs_mission.quality.association import Association, AssociationOptions, DepthSource, associate
from ofs_mission.quality.batching import PackedViews, pack_views, region_descriptors
from ofs_mission.quality.encoder import PatchEncoder, encoder_features
from ofs_mission.quality.features_geometry import RegionCues, geometry_features
from ofs_mission.quality.features_image import IMAGE_COLUMNS, image_features
from ofs_mission.quality.labels import BaseLabels, base_labels
from ofs_mission.quality.regions import RegionSet
from ofs_mission.quality.views import View


@dataclass(frozen=True)
class SceneSamples:
    """Everything the predictor needs for one scene's regions (labels only when error maps were given)."""

    regions: RegionSet
    association: Association
    geometry: np.ndarray  # (M, G) per observation row
    image: np.ndarray  # (M, I)
    descriptors: np.ndarray  # (N, R)
    packed: PackedViews
    labels: BaseLabels | None


def scene_samples(regions: RegionSet, views: Sequence[View], depth: DepthSource,
                  load_image: Callable[[int], np.ndarray], *, cues: RegionCues | None = None,
                  error_map: Callable[[int], np.ndarray] | None = None, max_views: int = 32,
                  options: AssociationOptions | None = None, encoder: PatchEncoder | None = None,
                  stage_done: Callable[[str], None] | None = None) -> SceneSamples:
    """Associate, extract both branches' features, pack them, and aggregate Base labels if error maps exist.

    With an ``encoder`` its embeddings follow the ``IMAGE_COLUMNS`` in each image row. ``stage_done(name)``
    is called after each step ("association", "image features", "geometry features", "packing", "labels").
    """
    done = stage_done or (lambda stage: None)
    assoc = associate(regions, views, depth, options)
    done("association")
    image = image_features(assoc, load_image)
    colour = image[:, [IMAGE_COLUMNS.index(c) for c in ("mean_r", "mean_g", "mean_b")]]
    if encoder is not None:
        image = np.hstack([image, encoder_features(assoc, load_image, encoder)])
    done("image features")
    geometry = geometry_features(regions, views, assoc, cues, patch_colour=colour)
    done("geometry features")
    descriptors = region_descriptors(regions, assoc, geometry)
    packed = pack_views(assoc, geometry, image, max_views)
    done("packing")
    labels = None
    if error_map is not None:
        labels = base_labels(assoc, error_map)
        done("labels")
    return SceneSamples(regions=regions, association=assoc, geometry=geometry, image=image,
                        descriptors=descriptors, packed=packed, labels=labels)
