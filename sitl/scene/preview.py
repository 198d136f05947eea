"""Top-down orthographic preview of a scene (the picture a person looks at first)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ofs_mission.fileio import atomic_write_bytes
from ofs_mission.sitl.scene.world import Scene

TOP_Z_M = 1000.0


def render_top_down(scene: Scene, max_px: int = 800) -> np.ndarray:
    """(H, W, 3) uint8 sRGB orthographic view of the scene square from above, north up."""
    from ofs_mission.sitl.render.raycast import Lighting, Renderer
    from ofs_mission.sitl.scene.io import to_srgb8

    x0, y0, x1, y1 = scene.extent_m
    px_m = max(x1 - x0, y1 - y0) / max_px
    w, h = int(round((x1 - x0) / px_m)), int(round((y1 - y0) / px_m))
    v, u = np.mgrid[0:h, 0:w].astype(np.float32) + 0.5
    rays = np.zeros((h * w, 6), np.float32)
    rays[:, 0] = x0 + u.ravel() * px_m
    rays[:, 1] = y1 - v.ravel() * px_m
    rays[:, 2] = TOP_Z_M
    rays[:, 5] = -1.0
    renderer = Renderer(scene.mesh, scene.textures)
    # every ray starts TOP_Z_M above the ground: a fine footprint estimate for the mip levels
    radiance, _t, _tri, _lit = renderer.shade(rays, np.float32(px_m) / np.float32(TOP_Z_M), Lighting())
    gain = 0.2 / max(float(radiance.mean()), 1e-4)  # the capture simulator's auto-exposure target
    return to_srgb8(radiance * gain).reshape(h, w, 3)


def write_preview(scene: Scene, path: Path, max_px: int = 800) -> Path:
    """Write ``preview.png`` atomically; returns its path."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(render_top_down(scene, max_px)).save(buf, format="PNG")
    atomic_write_bytes(path, buf.getvalue())
    return path
