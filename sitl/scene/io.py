"""Scene directory on disk: write it (``ofs sim scene``) and read it back for rendering.

Layout of SCENE_DIR::

    scene.json            ofs.scene/1 metadata: anchor, materials, buildings, trees, water, hash
    area.geojson          the scene square, ready for ``ofs plan``
    mesh.npz              authoritative mesh (vertices, triangles, per-corner UVs, material ids, tints) + tiles
    scene.obj, scene.mtl  the same mesh for viewers (one material per texture, repeating UVs)
    textures/<name>.png   one structure tile per material (sRGB; the renderer's aperiodic noise is not in it)
    surface_samples.ply   area-uniform visible-surface points with normals (colour = material albedo)
    surface_samples.npz   the same points with material and triangle ids
    preview.png           top-down render
"""

from __future__ import annotations

import io
import json
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ofs_mission.errors import SceneError
from ofs_mission.fileio import atomic_write_bytes, atomic_write_text
from ofs_mission.sitl.scene.materials import MATERIALS
from ofs_mission.sitl.scene.mesh import TriMesh
from ofs_mission.sitl.scene.world import SCENE_SCHEMA, Scene, scene_hash, surface_samples

Progress = Callable[[str], None]


def write_scene(scene: Scene, out_dir: Path, sample_spacing_m: float = 1.0, preview: bool = True,
                progress: Progress | None = None) -> dict[str, Path]:
    """Write every scene file into ``out_dir``; returns name → path."""
    step = progress or (lambda _msg: None)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {name: out_dir / name for name in ("scene.json", "area.geojson", "mesh.npz", "scene.obj",
                                                "surface_samples.ply", "surface_samples.npz")}
    step("mesh")
    atomic_write_bytes(paths["mesh.npz"], _npz(vertices=scene.mesh.vertices, triangles=scene.mesh.triangles,
                                                uvs=scene.mesh.uvs, material=scene.mesh.material,
                                                tint=scene.mesh.tints(), textures=scene.textures))
    step("textures + OBJ")
    _write_obj(scene, out_dir)
    step("surface samples")
    samples = surface_samples(scene, sample_spacing_m, seed=int(scene.meta["seed"]))
    _write_samples_ply(samples, paths["surface_samples.ply"])
    atomic_write_bytes(paths["surface_samples.npz"], _npz(**samples))
    meta = {**scene.meta, "files": {k: k for k in paths}, "surface_sample_spacing_m": sample_spacing_m,
            "surface_sample_count": int(len(samples["points"]))}
    atomic_write_text(paths["area.geojson"], json.dumps(scene.area_geojson(), indent=1) + "\n")
    if preview:
        step("preview")
        from ofs_mission.sitl.scene.preview import write_preview

        paths["preview.png"] = write_preview(scene, out_dir / "preview.png")
        meta["files"]["preview.png"] = "preview.png"
    atomic_write_text(paths["scene.json"], json.dumps(meta, indent=1) + "\n")
    return paths


def load_scene(scene_dir: str | Path, verify: bool = False) -> Scene:
    """Read SCENE_DIR (scene.json + mesh.npz); ``verify`` re-checks the hash."""
    scene_dir = Path(scene_dir)
    try:
        meta = json.loads((scene_dir / "scene.json").read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SceneError(f"{scene_dir}: not a scene directory (no scene.json; make one with `ofs sim scene`)") from None
    except json.JSONDecodeError as exc:
        raise SceneError(f"{scene_dir / 'scene.json'}: not valid JSON ({exc})") from None
    if not isinstance(meta, dict) or meta.get("schema") != SCENE_SCHEMA:
        raise SceneError(f"{scene_dir / 'scene.json'}: not an {SCENE_SCHEMA} scene")
    try:
        with np.load(scene_dir / "mesh.npz") as z:
            mesh = TriMesh(vertices=z["vertices"], triangles=z["triangles"], uvs=z["uvs"], material=z["material"],
                           tint=z["tint"] if "tint" in z.files else None)
            textures = z["textures"]
    except (FileNotFoundError, KeyError, ValueError, OSError) as exc:
        raise SceneError(f"{scene_dir / 'mesh.npz'}: missing or unreadable ({exc})") from None
    if verify and scene_hash(mesh, textures) != meta.get("hash"):
        raise SceneError(f"{scene_dir}: mesh.npz does not match the hash in scene.json")
    return Scene(mesh=mesh, textures=textures, meta=meta)


def load_surface_samples(scene_dir: str | Path) -> dict[str, np.ndarray]:
    """Points, normals, material and triangle ids of ``surface_samples.npz``."""
    path = Path(scene_dir) / "surface_samples.npz"
    if not path.exists():
        raise SceneError(f"{path}: no such file")
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


def to_srgb8(linear: np.ndarray) -> np.ndarray:
    """Linear [0, 1] → 8-bit sRGB."""
    x = np.clip(linear, 0.0, 1.0)
    srgb = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return (srgb * 255.0 + 0.5).astype(np.uint8)


def _npz(**arrays: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def _write_obj(scene: Scene, out_dir: Path) -> None:
    from PIL import Image

    names = {m.id: m.name for m in MATERIALS}
    mtl = []
    for m in MATERIALS:
        buf = io.BytesIO()
        Image.fromarray(to_srgb8(_viewer_tile(scene.textures, m.id, m.texture_m))[::-1]).save(buf, format="PNG")
        atomic_write_bytes(out_dir / "textures" / f"{m.name}.png", buf.getvalue())
        mtl.append(f"newmtl {m.name}\nKd 1 1 1\nKs {m.specular} {m.specular} {m.specular}\n"
                   f"map_Kd textures/{m.name}.png\n")
    atomic_write_text(out_dir / "scene.mtl", "\n".join(mtl))
    mesh = scene.mesh
    lines = ["# ofs sim scene: x east, y north, z up (metres from the anchor)", "mtllib scene.mtl"]
    lines += [f"v {x:.4f} {y:.4f} {z:.4f}" for x, y, z in mesh.vertices]
    lines += [f"vt {u:.5f} {v:.5f}" for u, v in mesh.uvs.reshape(-1, 2)]
    order = np.argsort(mesh.material, kind="stable")
    current = -1
    for t in order:
        if mesh.material[t] != current:
            current = int(mesh.material[t])
            lines.append(f"usemtl {names[current]}")
        a, b, c = mesh.triangles[t] + 1
        k = 3 * t + 1
        lines.append(f"f {a}/{k} {b}/{k + 1} {c}/{k + 2}")
    atomic_write_text(out_dir / "scene.obj", "\n".join(lines) + "\n")


def _viewer_tile(textures: np.ndarray, material: int, tile_m: float) -> np.ndarray:
    """The structure tile × one tile's worth of the renderer's modulation (viewers of the OBJ see texture;
    in the OBJ it repeats, in renders it does not)."""
    from ofs_mission.sitl.render import noise

    n = textures.shape[1]
    v, u = (np.mgrid[0:n, 0:n].reshape(2, -1) + 0.5) / n
    m = np.full(u.size, material)
    factor = noise.modulation(u, v, np.full(u.size, tile_m), np.full(u.size, tile_m / n), m, noise.material_table(),
                              noise.octave_table())
    return np.clip(textures[material] * factor.reshape(n, n, 3), 0.0, 1.0)


def _write_samples_ply(samples: dict[str, np.ndarray], path: Path) -> None:
    """PLY written by open3d (points, normals, colours), moved into place atomically."""
    import open3d as o3d

    albedo = np.zeros((256, 3))
    for m in MATERIALS:
        albedo[m.id] = np.clip(np.asarray(m.albedo_rgb) * 1.6, 0, 1) ** (1 / 2.2)
    pcd = o3d.geometry.PointCloud()
    pcd.points = o3d.utility.Vector3dVector(samples["points"])
    pcd.normals = o3d.utility.Vector3dVector(samples["normals"])
    pcd.colors = o3d.utility.Vector3dVector(albedo[samples["material"]])
    with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
        tmp_path = Path(tmp) / path.name
        if not o3d.io.write_point_cloud(str(tmp_path), pcd, write_ascii=False):
            raise SceneError(f"{path}: open3d could not write the point cloud")
        atomic_write_bytes(path, tmp_path.read_bytes())
