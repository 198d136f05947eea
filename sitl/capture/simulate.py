"""``simulate_captures``: render every capture of a mission in a scene and write what the app uploads.

CAPTURE_DIR gets the images (``DJI_0001.JPG`` …) and ``captures.json`` (``ofs.captures/1``, noisy
poses as the drone reports them); ``CAPTURE_DIR/truth/`` gets ``poses.json`` (exact poses, exposure
applied) and per image ``<stem>.npz`` (depth, normals, triangle and material ids per pixel) plus a
contact sheet. No production code path may read ``truth/``. Images are rendered and written one at a
time (in one process, or streamed through a small pool), so memory stays bounded for any image count.
"""

from __future__ import annotations

import hashlib
import io
import logging
import os
import sys
import zipfile
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ofs_mission.captures import CaptureManifest, CaptureOrigin, CaptureRecord, save_captures
from ofs_mission.errors import SceneError
from ofs_mission.fileio import atomic_write_bytes, atomic_write_text, strict_json_dumps
from ofs_mission.mission import Mission
from ofs_mission.sitl.capture.sensor import GnssError, PoseNoise, SensorModel, develop, image_motion_px
from ofs_mission.sitl.capture.shots import Shot
from ofs_mission.sitl.render.camera import CameraPose, PinholeCamera
from ofs_mission.sitl.render.raycast import Frame, Lighting, Renderer
from ofs_mission.sitl.scene.world import Scene

log = logging.getLogger(__name__)
TRUTH_SCHEMA = "ofs.capture-truth/1"
MAX_PENDING_WRITES = 3  # frames rendered but not yet written (memory stays bounded)
FAR_OUTSIDE_M = 500.0  # beyond the modelled margin by this much, a capture cannot be meant for this scene
DEFAULT_START_S = 1781949600.0  # 2026-06-20T10:00:00Z: fixed, so runs are reproducible


@dataclass(frozen=True, kw_only=True)
class CaptureOptions:
    """How to render and report: image size, sensor, noise, light, truth output, seed."""

    scale: float = 0.25
    width_px: int | None = None
    sensor: SensorModel = field(default_factory=SensorModel)
    noise: PoseNoise = field(default_factory=PoseNoise)
    lighting: Lighting = field(default_factory=Lighting)
    truth_maps: bool = True
    seed: int = 0
    start_time_s: float = DEFAULT_START_S
    threads: int = 0
    workers: int = 1  # >1: forked render processes (spawned once this process rendered: callers need a main guard)


@dataclass(frozen=True)
class CaptureResult:
    manifest: CaptureManifest
    out_dir: Path
    hit_fractions: tuple[float, ...]


def simulate_captures(mission: Mission, scene: Scene, shots: list[Shot], out_dir: Path,
                      options: CaptureOptions = CaptureOptions(),
                      progress: Callable[[int], None] | None = None) -> CaptureResult:
    """Render ``shots`` of ``mission`` in ``scene`` into ``out_dir``; returns the manifest written."""
    if not shots:
        raise SceneError("no captures to render (the mission has no photos)")
    camera = PinholeCamera.from_profile(mission.camera, options.scale, options.width_px)
    capture_camera = camera.to_capture_camera(mission.camera.name)
    camera_fields = capture_camera.record_fields()
    _check_inside(scene, shots)
    (out_dir / "truth").mkdir(parents=True, exist_ok=True)
    gnss = GnssError(options.noise, np.random.default_rng(np.random.SeedSequence([options.seed, 0x6175])))
    names = [f"DJI_{i + 1:04d}.JPG" if len(shots) < 10000 else f"DJI_{i + 1:05d}.JPG" for i in range(len(shots))]
    poses = [_true_pose(scene, shot) for shot in shots]
    step = max(1, len(shots) // 16)
    jobs = [(i, names[i], shots[i], poses[i], i % step == 0) for i in range(len(shots))]
    workers = max(1, min(options.workers, len(os.sched_getaffinity(0))))
    records: list[CaptureRecord] = []
    truths: list[dict[str, Any]] = []
    hits: list[float] = []
    sheet: list[np.ndarray] = []
    for i, (sha, hit, exposure, thumb) in enumerate(_render_all(jobs, scene, camera, options, out_dir, workers)):
        shot, pose = shots[i], poses[i]
        hits.append(hit)
        rng = np.random.default_rng(np.random.SeedSequence([options.seed, i, 0x9E55]))
        records.append(_record(i, names[i], shot, pose, scene, camera_fields, gnss, rng, options, sha))
        truths.append(_truth_entry(names[i], shot, pose, scene, camera, exposure, hit, options.truth_maps))
        if thumb is not None and len(sheet) < 16:
            sheet.append(thumb)
        if progress:
            progress(1)
    manifest = CaptureManifest(
        origin=CaptureOrigin(lat_deg=mission.home.lat_deg, lon_deg=mission.home.lon_deg,
                             alt_amsl_m=scene.ground_alt_amsl_m),
        camera=capture_camera, records=tuple(records), mission=mission.name,
    )
    _write_truth(out_dir / "truth", scene, camera, options, truths, sheet)
    save_captures(manifest, out_dir / "captures.json")
    return CaptureResult(manifest=manifest, out_dir=out_dir, hit_fractions=tuple(hits))


def _render_all(jobs: list[tuple], scene: Scene, camera: PinholeCamera, options: CaptureOptions, out_dir: Path,
                workers: int) -> Iterator[tuple[str, float, dict, np.ndarray | None]]:
    """Render jobs in order, in this process or in ``workers`` spawned processes (bounded in flight)."""
    init = (scene.mesh, scene.textures, camera, options, out_dir, 1 if workers > 1 else options.threads)
    if workers <= 1:
        _init_worker(*init)
        pending: deque[Future] = deque()
        try:
            # one thread develops, encodes and writes frame k while this one casts frame k + 1
            with ThreadPoolExecutor(max_workers=1) as writer:
                _WORKER["writer"] = writer
                for job in jobs:
                    pending.append(_render_job(job))
                    while len(pending) > MAX_PENDING_WRITES:
                        yield pending.popleft().result()
                while pending:
                    yield pending.popleft().result()
        finally:
            _WORKER.clear()
        return
    with pool_context().Pool(workers, initializer=_init_worker, initargs=init) as pool:
        yield from pool.imap(_render_job, jobs, chunksize=2)


def pool_context() -> Any:
    """``fork`` while this process has started no ray-casting scene and no numba thread pool, else ``spawn``.

    Forked workers inherit open3d and the kernels already imported (spawned ones import them again,
    about 1 CPU-s each, which a 2-core run of a few dozen images never wins back); forking a process
    whose Embree/TBB or numba threads are running could deadlock the children, so then it spawns."""
    import multiprocessing as mp

    from ofs_mission.sitl.render.raycast import import_open3d, scenes_created

    parallel = sys.modules.get("numba.np.ufunc.parallel")
    busy = scenes_created() > 0 or bool(parallel is not None and getattr(parallel, "_is_initialized", False))
    if busy or "fork" not in mp.get_all_start_methods():
        return mp.get_context("spawn")
    import_open3d()  # imported once here, inherited by every worker

    try:
        from ofs_mission.sitl.render import kernels
    except ImportError:
        pass
    else:  # numba's first call anywhere loads its typing registries (and scipy.linalg), ~0.3 CPU-s per
        kernels.encode_normals(np.zeros((1, 3), np.float32))  # process: pay it once; serial, no threads
    return mp.get_context("fork")


_WORKER: dict[str, Any] = {}


def _init_worker(mesh: Any, textures: np.ndarray, camera: PinholeCamera, options: CaptureOptions, out_dir: Path,
                 threads: int) -> None:
    if threads == 1:
        try:
            from ofs_mission.sitl.render import kernels

            kernels.set_threads(1)
        except ImportError:
            pass
    _WORKER.update(renderer=Renderer(mesh, textures, threads=threads), camera=camera, options=options,
                   out_dir=out_dir, rays=camera.unit_rays_camera())


def _render_job(job: tuple) -> Any:
    """Render one image; develop and write it here, or hand that to the writer thread (then a Future)."""
    i, name, shot, pose, want_thumb = job
    w = _WORKER
    options: CaptureOptions = w["options"]
    frame = w["renderer"].render(w["camera"], pose, options.lighting, w["rays"], truth=options.truth_maps)
    blur = _blur(pose, shot, w["camera"], frame, options.sensor)
    args = (i, name, frame, blur, want_thumb, options, w["out_dir"])
    if "writer" in w:
        return w["writer"].submit(_develop_and_write, *args)
    return _develop_and_write(*args)


def _develop_and_write(i: int, name: str, frame: Frame, blur: tuple[float, float], want_thumb: bool,
                       options: CaptureOptions, out_dir: Path) -> tuple[str, float, dict, np.ndarray | None]:
    """Develop, encode and write one image and its truth maps: (sha256, hit fraction, exposure, thumb)."""
    rng = np.random.default_rng(np.random.SeedSequence([options.seed, i, 0x1A6E]))
    image, exposure = develop(frame.radiance, rng, options.sensor, blur)
    jpeg = _encode_jpeg(image, options.sensor.jpeg_quality)
    _write_image(out_dir, name, jpeg, frame, options.truth_maps)
    thumb = image[::2, ::2].copy() if want_thumb else None
    return hashlib.sha256(jpeg).hexdigest(), float(np.count_nonzero(frame.triangle >= 0) / frame.triangle.size), \
        exposure, thumb


def _check_inside(scene: Scene, shots: list[Shot]) -> None:
    """Refuse a mission that is not over this scene (a wrong anchor renders nothing useful)."""
    x0, y0, x1, y1 = scene.extent_m
    m = float(scene.meta.get("margin_m", 0.0)) + FAR_OUTSIDE_M
    lonlat = np.array([[s.lon_deg, s.lat_deg] for s in shots])
    xy = scene.frame.to_local_array(lonlat)
    outside = (xy[:, 0] < x0 - m) | (xy[:, 0] > x1 + m) | (xy[:, 1] < y0 - m) | (xy[:, 1] > y1 + m)
    if outside.any():
        far = float(np.max(np.abs(xy[outside])))
        raise SceneError(
            f"{int(outside.sum())} of {len(shots)} captures lie outside the scene (up to {far:.0f} m from its "
            "anchor): plan the mission on the scene's area.geojson")


def _true_pose(scene: Scene, shot: Shot) -> CameraPose:
    x, y = scene.frame.to_local(shot.lon_deg, shot.lat_deg)
    return CameraPose(position_m=(float(x), float(y), shot.alt_rel_m), heading_deg=shot.heading_deg,
                      pitch_deg=shot.gimbal_pitch_deg)


def _blur(pose: CameraPose, shot: Shot, camera: PinholeCamera, frame: Frame,
          sensor: SensorModel) -> tuple[float, float]:
    if not sensor.motion_blur:
        return (0.0, 0.0)
    h, w = camera.height_px, camera.width_px
    centre_t = pose.position_m[2] / max(-np.sin(np.radians(pose.pitch_deg)), 0.2)
    if frame.depth_m.size:
        d = frame.depth_m[h // 2, w // 2]
        centre_t = float(d) if np.isfinite(d) else centre_t
    return image_motion_px(pose.rotation_wc, np.asarray(shot.velocity_m_s), sensor.shutter_s, camera.fx_px, centre_t)


def _record(i: int, name: str, shot: Shot, pose: CameraPose, scene: Scene, camera_fields: dict[str, Any],
            gnss: GnssError, rng: np.random.Generator, options: CaptureOptions, sha256: str) -> CaptureRecord:
    """What the drone reports: the true pose plus GNSS, barometer and attitude noise."""
    n = options.noise
    err = gnss.sample(shot.time_s)
    x, y, z = pose.position_m
    lon, lat = scene.frame.to_wgs84(x + err[0], y + err[1])
    heading = (shot.heading_deg + rng.normal(0.0, n.heading_sigma_deg)) % 360.0
    yaw = (shot.heading_deg + rng.normal(0.0, n.gimbal_sigma_deg)) % 360.0
    pitch = float(np.clip(shot.gimbal_pitch_deg + rng.normal(0.0, n.gimbal_sigma_deg), -90.0, 30.0))
    photo = shot.photo_index if shot.photo_index is not None else i
    return CaptureRecord(
        id=f"S{shot.sortie:02d}-L{shot.leg:03d}-P{photo:04d}", file_name=name,
        timestamp_s=round(options.start_time_s + shot.time_s, 3), sortie=shot.sortie, leg=shot.leg,
        photo_index=shot.photo_index, lat_deg=round(float(lat), 9), lon_deg=round(float(lon), 9),
        alt_m=round(scene.ground_alt_amsl_m + z + float(err[2]), 3),
        alt_rel_m=round(z + float(rng.normal(0.0, n.baro_sigma_m)), 3),
        heading_deg=round(float(heading), 3), gimbal_pitch_deg=round(pitch, 3), gimbal_yaw_deg=round(float(yaw), 3),
        sha256=sha256, **camera_fields,
    )


def _truth_entry(name: str, shot: Shot, pose: CameraPose, scene: Scene, camera: PinholeCamera,
                 exposure: dict, hit_fraction: float, maps: bool) -> dict[str, Any]:
    lon, lat = scene.frame.to_wgs84(pose.position_m[0], pose.position_m[1])
    return {
        "file_name": name, "time_s": shot.time_s, "sortie": shot.sortie, "leg": shot.leg,
        "photo_index": shot.photo_index, "position_m": list(pose.position_m),
        "lat_deg": float(lat), "lon_deg": float(lon), "alt_amsl_m": scene.ground_alt_amsl_m + pose.position_m[2],
        "heading_deg": pose.heading_deg, "pitch_deg": pose.pitch_deg, "roll_deg": 0.0,
        "world_to_camera": pose.world_to_camera().round(12).tolist(), "K": camera.matrix.tolist(),
        "exposure": exposure, "hit_fraction": hit_fraction,
        "maps": f"{Path(name).stem}.npz" if maps else None,
    }


def _encode_jpeg(image: np.ndarray, quality: int) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(image).save(buf, format="JPEG", quality=quality)
    return buf.getvalue()


def _write_image(out_dir: Path, name: str, jpeg: bytes, frame: Frame, maps: bool) -> None:
    atomic_write_bytes(out_dir / name, jpeg)
    if maps:
        arrays = {"depth_m": frame.depth_m, "triangle": frame.triangle, "material": frame.material,
                  "normal": _normals_int8(frame.normal), "sunlit": frame.sunlit}
        atomic_write_bytes(out_dir / "truth" / f"{Path(name).stem}.npz", npz_bytes(arrays))


def _normals_int8(normal: np.ndarray) -> np.ndarray:
    try:
        from ofs_mission.sitl.render.kernels import encode_normals
    except ImportError:
        return np.round(normal * 127).astype(np.int8)
    return encode_normals(np.ascontiguousarray(normal, np.float32))


def npz_bytes(arrays: dict[str, np.ndarray], level: int = 1) -> bytes:
    """An ``.npz`` (readable by ``np.load``) deflated at a fast level: truth maps are written per image."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED, compresslevel=level) as zf:
        for key, arr in arrays.items():
            arr = np.ascontiguousarray(arr)
            header = io.BytesIO()
            np.lib.format.write_array_header_1_0(header, np.lib.format.header_data_from_array_1_0(arr))
            with zf.open(f"{key}.npy", "w") as fh:  # header, then the array's own buffer: no copy
                fh.write(header.getvalue())
                fh.write(arr.reshape(-1).view(np.uint8).data)
    return buf.getvalue()


def _write_truth(truth_dir: Path, scene: Scene, camera: PinholeCamera, options: CaptureOptions,
                 truths: list[dict], sheet: list[np.ndarray]) -> None:
    doc = {
        "schema": TRUTH_SCHEMA, "scene_hash": scene.meta.get("hash"), "scene_seed": scene.meta.get("seed"),
        "anchor": scene.meta["anchor"], "frame": "scene local ENU (x east, y north, z up from the anchor)",
        "camera_convention": "OpenCV: x right, y down, z forward; world_to_camera = [R | -R C]",
        "camera": {"width_px": camera.width_px, "height_px": camera.height_px, "K": camera.matrix.tolist()},
        "sensor": options.sensor.to_dict(), "noise": options.noise.to_dict(),
        "lighting": {"sun_azimuth_deg": options.lighting.sun_azimuth_deg,
                     "sun_elevation_deg": options.lighting.sun_elevation_deg, "shadows": options.lighting.shadows},
        "maps_encoding": {"depth_m": "float32 z-depth, inf = sky", "triangle": "int32 mesh triangle, -1 = sky",
                          "material": "uint8 material id, 0 = sky", "normal": "int8 outward normal x 127",
                          "sunlit": "bool"},
        "images": truths,
    }
    atomic_write_text(truth_dir / "poses.json", strict_json_dumps(doc, indent=1) + "\n")
    if sheet:
        from PIL import Image

        cols = min(4, len(sheet))
        rows = -(-len(sheet) // cols)
        h, w = sheet[0].shape[:2]
        canvas = np.zeros((rows * h, cols * w, 3), np.uint8)
        for k, img in enumerate(sheet):
            canvas[(k // cols) * h:(k // cols + 1) * h, (k % cols) * w:(k % cols + 1) * w] = img
        buf = io.BytesIO()
        Image.fromarray(canvas).save(buf, format="PNG")
        atomic_write_bytes(truth_dir / "contact_sheet.png", buf.getvalue())
