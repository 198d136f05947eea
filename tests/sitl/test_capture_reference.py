"""A seeded 640×480 capture against the image the renderer made before its speed work (tests/data).

The rendered images feed the bundled quality model and every synthetic benchmark, so a faster
renderer must keep their look: same seeds, same pixels up to rounding (today: identical). The
reference is every 4th pixel of each 4th row of the developed (exposure, white balance, sensor
noise, sRGB) image of an oblique view over a seeded block that shows every material but water,
rendered at commit 3fd1611.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from ofs_mission.sitl.capture.sensor import SensorModel, develop
from ofs_mission.sitl.render.camera import CameraPose, PinholeCamera
from ofs_mission.sitl.render.raycast import Lighting, Renderer
from ofs_mission.sitl.scene.world import generate_scene

REFERENCE = Path(__file__).resolve().parents[1] / "data" / "capture_reference_640.png"
CAMERA = PinholeCamera(width_px=640, height_px=480, fx_px=460.0, fy_px=460.0, cx_px=320.0, cy_px=240.0)
POSE = CameraPose(position_m=(-30.0, -50.0, 70.0), heading_deg=30.0, pitch_deg=-45.0)


def render_reference_view(detail: bool = True) -> np.ndarray:
    """The developed 640×480 image of the reference view, subsampled ×4 (what the PNG stores).

    ``detail`` False leaves out the procedural albedo modulation (to show the check would see it)."""
    scene = generate_scene(3, (120.0, 120.0), "block", max_height_m=45.0)
    renderer = Renderer(scene.mesh, scene.textures)
    rays = renderer.primary_rays(CAMERA.unit_rays_camera(), POSE)
    radiance = renderer.shade(rays, CAMERA.pixel_angle_rad, Lighting(), detail=detail)[0]
    image, _ = develop(radiance.reshape(CAMERA.height_px, CAMERA.width_px, 3), np.random.default_rng(7), SensorModel())
    return image[::4, ::4]


def _diff(image: np.ndarray) -> tuple[float, float, float, int]:
    """Mean, 99th percentile and largest absolute difference to the reference (grey levels), and the share of
    equal values."""
    diff = np.abs(image.astype(np.int16) - np.asarray(Image.open(REFERENCE)).astype(np.int16))
    return float(diff.mean()), float(np.percentile(diff, 99)), float(np.mean(diff == 0)), int(diff.max())


def test_capture_matches_the_reference_render_within_a_grey_level():
    got = render_reference_view()
    assert got.shape == (120, 160, 3)
    _, _, equal, worst = _diff(got)
    # the block-wise noise kernels reproduce the old renderer bit for bit here (equal = 1.0); another CPU's
    # float rounding may move a few values (≤ 0.1 %), by a grey level or so (≤ 4)
    assert equal >= 0.999 and worst <= 4


def test_capture_reference_check_sees_the_albedo_noise():
    mean, p99, _, _ = _diff(render_reference_view(detail=False))  # without the modulation: 5.6 and 22 grey levels
    assert mean > 3.0 and p99 > 10
