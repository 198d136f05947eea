"""Closed-loop evaluation, held-out truth: views the survey never flew, rendered from the scene itself.

Per building (largest footprints first) and facade side: a *low oblique* (pitch −25°, 15 m or more out,
aimed at the facade's middle) and a *street-side* view (2 m above the street, 10 m out, pitch −5°); per
roof, four *diagonal* obliques (pitch −40°, 25 m above it, from NE/SE/SW/NW: the survey flies N/E/S/W). A pose
is kept when the camera lies inside the scene, outside every solid, and the ray to its aim point reaches
the facade unblocked. Truth images are rendered noise-free (no exposure jitter, no vignetting); sky pixels
are masked out of every error. The estimated model lives in the geometry's frame, off the truth by the
survey's GNSS bias: a Sim(3) fitted on the registered camera centres maps truth poses into it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from reacq_measures import MeshRays  # benchmarks/ is on sys.path (the scripts' directory)

from ofs_mission.recon.geometry.align import Sim3

LOW_PITCH_DEG = -25.0
LOW_MIN_DISTANCE_M = 15.0
STREET_HEIGHT_M = 2.0
STREET_DISTANCE_M = 10.0
STREET_PITCH_DEG = -5.0
DIAGONAL_PITCH_DEG = -40.0
DIAGONAL_ABOVE_M = 25.0  # above the roof, looking at its centre from a diagonal azimuth the survey never flew
DIAGONALS = {"NE": 45.0, "SE": 135.0, "SW": 225.0, "NW": 315.0}  # where the camera stands, seen from the building
SIDES = {"S": (0.0, -1.0), "E": (1.0, 0.0), "N": (0.0, 1.0), "W": (-1.0, 0.0)}  # outward facade normals


@dataclass(frozen=True, kw_only=True)
class TruthPose:
    """One held-out view: scene-frame camera centre, compass heading, gimbal pitch, and what it looks at."""

    name: str
    kind: str  # "low-oblique" or "street"
    building: int
    side: str
    position_m: tuple[float, float, float]
    heading_deg: float
    pitch_deg: float
    aim_m: tuple[float, float, float]


def heading_towards(dx: float, dy: float) -> float:
    """Compass heading (0 = north, 90 = east) of the horizontal direction (dx east, dy north)."""
    return math.degrees(math.atan2(dx, dy)) % 360.0


def building_boxes(meta: dict) -> list[tuple[int, tuple[float, float, float, float], float]]:
    """(id, bounding box x0 y0 x1 y1, height) of every building, largest footprint first."""
    out = []
    for b in meta["buildings"]:
        boxes = np.asarray(b["boxes"], float)
        lo, hi = boxes[:, :2].min(0), boxes[:, 2:4].max(0)
        bbox = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
        out.append((int(b["id"]), bbox, float(b["height_m"])))
    return sorted(out, key=lambda t: -(t[1][2] - t[1][0]) * (t[1][3] - t[1][1]))


def candidate_poses(meta: dict, n_buildings: int) -> list[TruthPose]:
    """A low oblique and a street-side view at every facade side of the ``n_buildings`` largest buildings,
    and a diagonal oblique of each roof from the four azimuths between the survey's four."""
    poses = []
    for bid, (x0, y0, x1, y1), h in building_boxes(meta)[:n_buildings]:
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        for side, (nx, ny) in SIDES.items():
            fx = x1 if nx > 0 else x0 if nx < 0 else cx  # the facade's middle, on the bounding box
            fy = y1 if ny > 0 else y0 if ny < 0 else cy
            heading = heading_towards(-nx, -ny)
            aim_low = (fx, fy, h / 2)
            d = max(LOW_MIN_DISTANCE_M, 0.8 * h)
            z = h / 2 + d * math.tan(math.radians(-LOW_PITCH_DEG))
            poses.append(TruthPose(name=f"b{bid}_{side}_low", kind="low-oblique", building=bid, side=side,
                                   position_m=(fx + nx * d, fy + ny * d, z), heading_deg=heading,
                                   pitch_deg=LOW_PITCH_DEG, aim_m=aim_low))
            d = STREET_DISTANCE_M
            aim = (fx, fy, max(0.5, STREET_HEIGHT_M - d * math.tan(math.radians(-STREET_PITCH_DEG))))
            poses.append(TruthPose(name=f"b{bid}_{side}_street", kind="street", building=bid, side=side,
                                   position_m=(fx + nx * d, fy + ny * d, STREET_HEIGHT_M), heading_deg=heading,
                                   pitch_deg=STREET_PITCH_DEG, aim_m=aim))
        d = DIAGONAL_ABOVE_M / math.tan(math.radians(-DIAGONAL_PITCH_DEG))
        for side, az in DIAGONALS.items():
            ux, uy = math.sin(math.radians(az)), math.cos(math.radians(az))
            poses.append(TruthPose(name=f"b{bid}_{side}_diagonal", kind="diagonal", building=bid, side=side,
                                   position_m=(cx + ux * d, cy + uy * d, h + DIAGONAL_ABOVE_M),
                                   heading_deg=(az + 180.0) % 360.0, pitch_deg=DIAGONAL_PITCH_DEG, aim_m=(cx, cy, h)))
    return poses


def usable(poses: Sequence[TruthPose], extent: tuple[float, float, float, float],
           inside_solid: Callable[[np.ndarray], np.ndarray],
           free: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> list[TruthPose]:
    """The poses inside ``extent``, outside every solid, whose line of sight to the aim point is free.

    ``inside_solid`` (N, 3) → (N,) bool; ``free(origins, targets)`` → (N,) bool (nothing in between)."""
    if not poses:
        return []
    pos = np.array([p.position_m for p in poses], float)
    aim = np.array([p.aim_m for p in poses], float)
    x0, y0, x1, y1 = extent
    ok = (pos[:, 0] >= x0) & (pos[:, 0] <= x1) & (pos[:, 1] >= y0) & (pos[:, 1] <= y1)
    ok &= ~inside_solid(pos)
    # stop short of the facade by 0.3 m: the aim point itself lies on it
    direction = aim - pos
    short = aim - 0.3 * direction / np.maximum(np.linalg.norm(direction, axis=1, keepdims=True), 1e-9)
    ok &= free(pos, short)
    return [p for p, k in zip(poses, ok, strict=True) if k]


def masked_corrected_error(render: np.ndarray, target: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, float]:
    """Per-pixel squared error (H, W) after the best affine colour fit over the masked pixels, and its PSNR.

    The exposure correction of ``recon.splat.losses.corrected_error``, restricted to pixels that see the scene."""
    m = mask.reshape(-1)
    x = render.reshape(-1, 3).astype(np.float64)
    y = target.reshape(-1, 3).astype(np.float64)
    if m.sum() < 4:
        return np.zeros(mask.shape, np.float32), float("nan")
    a = np.column_stack([x[m], np.ones(int(m.sum()))])
    sol, *_ = np.linalg.lstsq(a, y[m], rcond=None)
    corrected = np.clip(np.column_stack([x, np.ones(len(x))]) @ sol, 0, 1)
    err = ((corrected - y) ** 2).mean(1)
    err[~m] = 0.0
    mse = float(err[m].mean())
    return err.reshape(mask.shape).astype(np.float32), 10 * math.log10(1.0 / max(mse, 1e-12))


def region_log10_mse(region: np.ndarray, view: np.ndarray, box: np.ndarray, n_regions: int,
                     errors: Sequence[np.ndarray], masks: Sequence[np.ndarray]) -> np.ndarray:
    """Per region: log10 of the mean squared error over its patches' scene pixels in every view (NaN unseen).

    ``region``, ``view``, ``box`` are an association's rows (``quality.association.Association``)."""
    sums, count = np.zeros(n_regions), np.zeros(n_regions)
    for r, j, (u0, v0, u1, v1) in zip(region, view, box, strict=True):
        m = masks[j][v0:v1, u0:u1]
        sums[r] += float(errors[j][v0:v1, u0:u1][m].sum())
        count[r] += int(m.sum())
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, np.log10(np.maximum(sums / np.maximum(count, 1), 1e-8)), np.nan)


def weak_subset(psnr_before: Sequence[float], fraction: float, minimum: int = 3) -> list[int]:
    """Indices of the truth views that were worst before reacquisition (lowest PSNR first; NaN never chosen)."""
    p = np.asarray(psnr_before, float)
    valid = np.flatnonzero(np.isfinite(p))
    k = min(len(valid), max(minimum, int(math.ceil(fraction * len(valid)))))
    return [int(i) for i in valid[np.argsort(p[valid], kind="stable")][:k]]


def pose_in_model(world_to_camera: np.ndarray, sim: Sim3) -> np.ndarray:
    """The 4×4 world→camera matrix of a truth pose (truth frame) in the model frame (x_model = s R x + t)."""
    r = np.asarray(sim.rotation, float)
    rot = np.asarray(world_to_camera, float)[:3, :3]
    centre = -rot.T @ np.asarray(world_to_camera, float)[:3, 3]
    c_est = sim.apply(centre[None])[0]
    out = np.eye(4)
    out[:3, :3] = rot @ r.T
    out[:3, 3] = -out[:3, :3] @ c_est
    return out


@dataclass(frozen=True)
class TruthViews:
    """Rendered truth: poses, 8-bit images (H, W, 3), scene masks (H, W) and the pinhole intrinsics K."""

    poses: tuple[TruthPose, ...]
    images: tuple[np.ndarray, ...]
    masks: tuple[np.ndarray, ...]
    K: np.ndarray
    size: tuple[int, int]


def truth_poses_for(scene, n_buildings: int) -> list[TruthPose]:  # type: ignore[no-untyped-def]
    """The usable truth poses of an ``ofs_mission.sitl.scene.world.Scene``."""
    rays = MeshRays(scene.mesh.vertices, scene.mesh.triangles)
    solids = scene.solids()

    def inside(p: np.ndarray) -> np.ndarray:
        return np.any([b.contains(p, 0.5) for b in solids], axis=0) if solids else np.zeros(len(p), bool)

    return usable(candidate_poses(scene.meta, n_buildings), scene.extent_m, inside, rays.free)


def render_truth(scene, poses: Sequence[TruthPose], camera, width_px: int) -> TruthViews:  # type: ignore[no-untyped-def]
    """Noise-free renders of the poses in the scene, with the survey's lighting; sky masked out."""
    from ofs_mission.sitl.capture.sensor import SensorModel, develop
    from ofs_mission.sitl.render.camera import CameraPose, PinholeCamera
    from ofs_mission.sitl.render.raycast import Lighting, Renderer

    pin = PinholeCamera.from_profile(camera, width_px=width_px)
    renderer = Renderer(scene.mesh, scene.textures)
    rays = pin.unit_rays_camera()
    sensor = SensorModel(exposure_jitter_ev=0.0, white_balance_jitter=0.0, vignetting=0.0, read_noise=0.0,
                         full_well_e=1e12)
    images, masks = [], []
    for k, p in enumerate(poses):
        frame = renderer.render(pin, CameraPose(position_m=p.position_m, heading_deg=p.heading_deg,
                                                pitch_deg=p.pitch_deg), Lighting(), rays, truth=False)
        image, _ = develop(frame.radiance, np.random.default_rng(k), sensor)
        images.append(image)
        masks.append(frame.triangle >= 0)
    return TruthViews(tuple(poses), tuple(images), tuple(masks), pin.matrix, (pin.width_px, pin.height_px))


def world_to_camera(p: TruthPose) -> np.ndarray:
    """4×4 world→camera (OpenCV) of a truth pose in the scene frame."""
    from ofs_mission.sitl.render.camera import CameraPose

    return CameraPose(position_m=p.position_m, heading_deg=p.heading_deg, pitch_deg=p.pitch_deg).world_to_camera()


def scene_to_model(scene, captures_dir, rec) -> tuple[Sim3, Callable[[np.ndarray], np.ndarray]]:  # type: ignore[no-untyped-def]
    """The Sim(3) truth → model frame (fitted on registered camera centres) and a scene-frame → truth-frame map.

    The truth frame is the captures' ENU frame (``recon.geometry.evaluate.truth_poses``); the scene's own
    frame is centred on its anchor."""
    from ofs_mission.captures import load_captures
    from ofs_mission.recon.geometry.align import estimate_sim3
    from ofs_mission.recon.geometry.evaluate import to_frame, truth_poses

    frame = load_captures(captures_dir).frame()
    truth = truth_poses(captures_dir, frame)
    images = {rec.image(i).name: rec.image(i) for i in rec.reg_image_ids()}
    names = [n for n in images if n in truth]
    true_c = np.array([truth[n][0] for n in names])
    est_c = np.array([images[n].projection_center() for n in names])
    sim = estimate_sim3(true_c, est_c, max_error_m=3.0) or Sim3.identity()
    return sim, lambda pts: to_frame(np.asarray(pts, float), scene.frame, frame)


def model_cameras(views: TruthViews, sim: Sim3, to_truth: Callable[[np.ndarray], np.ndarray]) -> list[np.ndarray]:
    """4×4 world→camera of every truth view in the model frame."""
    out = []
    for p in views.poses:
        m = world_to_camera(p)
        centre = to_truth(np.array([p.position_m]))[0]
        shifted = np.eye(4)
        shifted[:3, :3] = m[:3, :3]
        shifted[:3, 3] = -m[:3, :3] @ centre
        out.append(pose_in_model(shifted, sim))
    return out
