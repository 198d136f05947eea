"""Surface materials of the synthetic world: tileable structure tiles plus aperiodic procedural noise.

Each material says how hard it is to reconstruct (``difficulty``), because that is what the quality
model must learn: rich texture (brick, grass, gravel), weak texture (paint, asphalt), repetitive
patterns (window grids, paving, seams) and view-dependent surfaces (glass, water). A material's
look has two parts. Its *tile* (``make_textures``) holds only the man-made structure that really
repeats (joints, courses, window bays, seams) and repeats every ``texture_m``. On top, the renderer
multiplies an aperiodic *modulation* evaluated per pixel from the surface's metric coordinates
(``ofs_mission.sitl.render.noise``): hashed value noise over five octaves from ``noise_fine_m`` up
to 81 × that, each octave rotated, so no period exists at any scale; a per-cell tone for the
cells of repetitive tiles (every window, slab or sheet differs); and a slow hue drift. Per-building
and per-facade tints and noise offsets come from the mesh (``MeshBuilder``). Glass, water and the
weak materials keep a faint modulation, so those regions stay hard, as in real cities.
Id 0 means "no surface" (sky) in every per-pixel ground-truth map.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

TEXTURE_PX = 128


@dataclass(frozen=True, kw_only=True)
class Material:
    """One surface kind: albedo, structure tile size, aperiodic modulation, specular reflectance, difficulty."""

    id: int
    name: str
    albedo_rgb: tuple[float, float, float]  # linear RGB mean
    texture_m: float  # metres covered by one structure tile
    specular: float  # Fresnel reflectance at normal incidence (0 = matte)
    difficulty: str  # "rich" | "weak" | "repetitive" | "view_dependent"
    noise_amp: float = 0.0  # standard deviation of the log-brightness noise (all octaves resolved)
    noise_fine_m: float = 0.1  # wavelength of the finest octave [m]
    noise_gain: float = 1.0  # amplitude ratio of each octave to the next finer one (> 1: blotchy)
    hue_amp: float = 0.0  # red/blue drift over tens of metres
    cells: tuple[float, float] = (0.0, 0.0)  # cells per tile along u, v with their own tone (0 = none)
    cell_amp: float = 0.0  # relative spread of the per-cell tone

    def to_dict(self) -> dict:
        """JSON form (scene.json ``materials``)."""
        return asdict(self)


MATERIALS: tuple[Material, ...] = (
    Material(id=1, name="asphalt", albedo_rgb=(0.10, 0.10, 0.11), texture_m=4.0, specular=0.0, difficulty="weak",
       noise_amp=0.22, noise_fine_m=0.05, noise_gain=1.05),
    Material(id=2, name="paving", albedo_rgb=(0.42, 0.40, 0.37), texture_m=2.0, specular=0.0, difficulty="repetitive",
       noise_amp=0.12, noise_fine_m=0.06, noise_gain=1.0, cells=(4.0, 4.0), cell_amp=0.18),
    Material(id=3, name="grass", albedo_rgb=(0.10, 0.22, 0.06), texture_m=3.0, specular=0.0, difficulty="rich",
       noise_amp=0.35, noise_fine_m=0.05, noise_gain=1.05, hue_amp=0.15),
    Material(id=4, name="water", albedo_rgb=(0.02, 0.06, 0.07), texture_m=8.0, specular=0.35,
       difficulty="view_dependent", noise_amp=0.04, noise_fine_m=0.5, noise_gain=1.1),
    Material(id=5, name="brick", albedo_rgb=(0.38, 0.16, 0.10), texture_m=2.0, specular=0.0, difficulty="rich",
       noise_amp=0.22, noise_fine_m=0.08, noise_gain=1.0, hue_amp=0.06),
    Material(id=6, name="plaster", albedo_rgb=(0.70, 0.66, 0.58), texture_m=4.0, specular=0.0, difficulty="weak",
       noise_amp=0.07, noise_fine_m=0.15, noise_gain=1.15),
    Material(id=7, name="glass", albedo_rgb=(0.04, 0.07, 0.09), texture_m=3.0, specular=0.30,
       difficulty="view_dependent", noise_amp=0.03, noise_fine_m=0.5, cells=(2.0, 2.0), cell_amp=0.08),
    Material(id=8, name="window_grid", albedo_rgb=(0.55, 0.55, 0.52), texture_m=3.2, specular=0.05,
       difficulty="repetitive", noise_amp=0.14, noise_fine_m=0.08, noise_gain=1.0,
       cells=(1.0, 1.0), cell_amp=0.30),
    Material(id=9, name="roof_gravel", albedo_rgb=(0.32, 0.31, 0.29), texture_m=2.0, specular=0.0, difficulty="rich",
       noise_amp=0.30, noise_fine_m=0.05, noise_gain=1.0),
    Material(id=10, name="roof_metal", albedo_rgb=(0.45, 0.47, 0.50), texture_m=2.4, specular=0.08,
       difficulty="repetitive", noise_amp=0.10, noise_fine_m=0.1, noise_gain=1.1, cells=(4.0, 0.25), cell_amp=0.12),
    Material(id=11, name="foliage", albedo_rgb=(0.05, 0.13, 0.03), texture_m=2.5, specular=0.0, difficulty="rich",
       noise_amp=0.40, noise_fine_m=0.06, noise_gain=1.0, hue_amp=0.10),
    Material(id=12, name="bark", albedo_rgb=(0.12, 0.08, 0.05), texture_m=1.0, specular=0.0, difficulty="rich",
       noise_amp=0.30, noise_fine_m=0.04, noise_gain=1.0),
    Material(id=13, name="field", albedo_rgb=(0.20, 0.22, 0.10), texture_m=24.0, specular=0.0, difficulty="rich",
       noise_amp=0.32, noise_fine_m=0.05, noise_gain=1.1, hue_amp=0.18),
    Material(id=14, name="concrete", albedo_rgb=(0.50, 0.49, 0.47), texture_m=3.0, specular=0.0, difficulty="weak",
       noise_amp=0.16, noise_fine_m=0.05, noise_gain=1.05),
    Material(id=15, name="marking", albedo_rgb=(0.80, 0.80, 0.78), texture_m=1.0, specular=0.0, difficulty="weak",
       noise_amp=0.05, noise_fine_m=0.05),
)
BY_NAME: dict[str, Material] = {m.name: m for m in MATERIALS}
MATERIAL_COUNT = len(MATERIALS) + 1  # ids 0 … 15


def material_id(name: str) -> int:
    """The id of the material called ``name``."""
    return BY_NAME[name].id


def make_textures(seed: int, size_px: int = TEXTURE_PX) -> np.ndarray:
    """(MATERIAL_COUNT, size, size, 3) float32 linear-RGB structure tiles; tile 0 (sky) is black.

    Only structure lives here (noise-only materials are flat): everything that must not repeat is
    the renderer's procedural modulation."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x7E47]))
    tiles = np.zeros((MATERIAL_COUNT, size_px, size_px, 3), np.float32)
    for mat in MATERIALS:
        pattern = _PATTERNS[mat.name](rng, size_px)  # (n, n) or (n, n, 3) brightness factors around 1
        if pattern.ndim == 2:
            pattern = pattern[..., None]
        tiles[mat.id] = np.clip(np.asarray(mat.albedo_rgb, np.float32) * pattern, 0.0, 1.0)
    return tiles


def _grid(n: int, cells_x: int, cells_y: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cell indices and in-cell fractions (0…1) of an axis grid over the tile."""
    v, u = np.mgrid[0:n, 0:n] + 0.5
    cu, cv = u * cells_x / n, v * cells_y / n
    return np.floor(cu).astype(int), np.floor(cv).astype(int), cu % 1.0, cv % 1.0


def _flat(_rng: np.random.Generator, n: int) -> np.ndarray:
    return np.ones((n, n))


def _paving(_rng: np.random.Generator, n: int) -> np.ndarray:
    _, _, fu, fv = _grid(n, 4, 4)
    joint = np.minimum(np.minimum(fu, 1 - fu), np.minimum(fv, 1 - fv)) < 0.05
    return np.where(joint, 0.55, 1.0)


def _brick(rng: np.random.Generator, n: int) -> np.ndarray:
    rows, cols = 32, 8  # 2 m tile: 6.25 cm courses, 25 cm bricks; faint tones (they would repeat every 2 m)
    v, u = np.mgrid[0:n, 0:n] + 0.5
    cv = v * rows / n
    iv = np.floor(cv).astype(int)
    cu = u * cols / n + 0.5 * (iv % 2)
    iu = np.floor(cu).astype(int) % cols
    tone = 1.0 + 0.05 * rng.standard_normal((rows, cols))[iv % rows, iu]
    mortar = (np.minimum(cv % 1, 1 - cv % 1) < 0.12) | (np.minimum(cu % 1, 1 - cu % 1) < 0.04)
    return np.where(mortar, 1.9, tone)


def _glass(_rng: np.random.Generator, n: int) -> np.ndarray:
    _, _, fu, fv = _grid(n, 2, 2)
    frame = (np.minimum(fu, 1 - fu) < 0.04) | (np.minimum(fv, 1 - fv) < 0.04)
    return np.where(frame, 3.5, 1.0)


def _window_grid(_rng: np.random.Generator, n: int) -> np.ndarray:
    _, _, fu, fv = _grid(n, 1, 1)
    window = (np.abs(fu - 0.5) < 0.3) & (np.abs(fv - 0.55) < 0.28)
    sill = (np.abs(fu - 0.5) < 0.34) & (np.abs(fv - 0.25) < 0.03)
    return np.where(window, 0.15, np.where(sill, 1.3, 1.0))


def _roof_metal(_rng: np.random.Generator, n: int) -> np.ndarray:
    _, _, fu, _ = _grid(n, 4, 1)
    seam = np.minimum(fu, 1 - fu) < 0.06
    return np.where(seam, 1.35, 1.0)


_PATTERNS = {
    "asphalt": _flat, "paving": _paving, "grass": _flat, "water": _flat, "brick": _brick, "plaster": _flat,
    "glass": _glass, "window_grid": _window_grid, "roof_gravel": _flat, "roof_metal": _roof_metal,
    "foliage": _flat, "bark": _flat, "field": _flat, "concrete": _flat, "marking": _flat,
}
