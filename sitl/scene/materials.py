"""Surface materials of the synthetic world and their seeded, tileable procedural textures.

Each material says how hard it is to reconstruct (``difficulty``), because that is what the quality
model must learn: rich texture (brick, grass, gravel), weak texture (paint, asphalt), repetitive
patterns (window grids, paving, seams) and view-dependent surfaces (glass, water). Textures are
periodic (built in the Fourier domain or from modular patterns) so UVs can repeat without seams.
Id 0 means "no surface" (sky) in every per-pixel ground-truth map.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

TEXTURE_PX = 128


@dataclass(frozen=True, kw_only=True)
class Material:
    """One surface kind: id, albedo, texture tile size in metres, specular reflectance, difficulty."""

    id: int
    name: str
    albedo_rgb: tuple[float, float, float]  # linear RGB mean
    texture_m: float  # metres covered by one texture tile
    specular: float  # Fresnel reflectance at normal incidence (0 = matte)
    difficulty: str  # "rich" | "weak" | "repetitive" | "view_dependent"

    def to_dict(self) -> dict:
        """JSON form (scene.json ``materials``)."""
        return asdict(self)


MATERIALS: tuple[Material, ...] = (
    Material(id=1, name="asphalt", albedo_rgb=(0.10, 0.10, 0.11), texture_m=4.0, specular=0.0, difficulty="weak"),
    Material(id=2, name="paving", albedo_rgb=(0.42, 0.40, 0.37), texture_m=2.0, specular=0.0,
             difficulty="repetitive"),
    Material(id=3, name="grass", albedo_rgb=(0.10, 0.22, 0.06), texture_m=3.0, specular=0.0, difficulty="rich"),
    Material(id=4, name="water", albedo_rgb=(0.02, 0.06, 0.07), texture_m=8.0, specular=0.35,
             difficulty="view_dependent"),
    Material(id=5, name="brick", albedo_rgb=(0.38, 0.16, 0.10), texture_m=2.0, specular=0.0, difficulty="rich"),
    Material(id=6, name="plaster", albedo_rgb=(0.70, 0.66, 0.58), texture_m=4.0, specular=0.0, difficulty="weak"),
    Material(id=7, name="glass", albedo_rgb=(0.04, 0.07, 0.09), texture_m=3.0, specular=0.30,
             difficulty="view_dependent"),
    Material(id=8, name="window_grid", albedo_rgb=(0.55, 0.55, 0.52), texture_m=3.2, specular=0.05,
             difficulty="repetitive"),
    Material(id=9, name="roof_gravel", albedo_rgb=(0.32, 0.31, 0.29), texture_m=2.0, specular=0.0,
             difficulty="rich"),
    Material(id=10, name="roof_metal", albedo_rgb=(0.45, 0.47, 0.50), texture_m=2.4, specular=0.08,
             difficulty="repetitive"),
    Material(id=11, name="foliage", albedo_rgb=(0.05, 0.13, 0.03), texture_m=2.5, specular=0.0, difficulty="rich"),
    Material(id=12, name="bark", albedo_rgb=(0.12, 0.08, 0.05), texture_m=1.0, specular=0.0, difficulty="rich"),
    Material(id=13, name="field", albedo_rgb=(0.20, 0.22, 0.10), texture_m=24.0, specular=0.0, difficulty="rich"),
    Material(id=14, name="concrete", albedo_rgb=(0.50, 0.49, 0.47), texture_m=3.0, specular=0.0,
             difficulty="weak"),
    Material(id=15, name="marking", albedo_rgb=(0.80, 0.80, 0.78), texture_m=1.0, specular=0.0,
             difficulty="weak"),
)
BY_NAME: dict[str, Material] = {m.name: m for m in MATERIALS}
MATERIAL_COUNT = len(MATERIALS) + 1  # ids 0 … 15


def material_id(name: str) -> int:
    """The id of the material called ``name``."""
    return BY_NAME[name].id


def make_textures(seed: int, size_px: int = TEXTURE_PX) -> np.ndarray:
    """(MATERIAL_COUNT, size, size, 3) float32 linear-RGB albedo tiles; tile 0 (sky) is black."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x7E47]))
    tiles = np.zeros((MATERIAL_COUNT, size_px, size_px, 3), np.float32)
    for mat in MATERIALS:
        pattern = _PATTERNS[mat.name](rng, size_px)  # (n, n) or (n, n, 3) brightness factors around 1
        if pattern.ndim == 2:
            pattern = pattern[..., None]
        tiles[mat.id] = np.clip(np.asarray(mat.albedo_rgb, np.float32) * pattern, 0.0, 1.0)
    return tiles


def periodic_noise(rng: np.random.Generator, n: int, wavelength_px: float) -> np.ndarray:
    """Tileable band-limited noise with unit standard deviation (Gaussian low-pass of white noise)."""
    white = rng.standard_normal((n, n))
    f = np.fft.fftfreq(n)
    k2 = f[:, None] ** 2 + f[None, :] ** 2
    smooth = np.real(np.fft.ifft2(np.fft.fft2(white) * np.exp(-k2 * (np.pi * wavelength_px) ** 2 / 2)))
    return (smooth - smooth.mean()) / (smooth.std() + 1e-9)


def _fbm(rng: np.random.Generator, n: int, wavelengths: tuple[float, ...], gain: float = 0.6) -> np.ndarray:
    out = np.zeros((n, n))
    for i, w in enumerate(wavelengths):
        out += gain**i * periodic_noise(rng, n, w)
    return out / np.sqrt(sum(gain ** (2 * i) for i in range(len(wavelengths))))


def _grid(n: int, cells_x: int, cells_y: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Cell indices and in-cell fractions (0…1) of an axis grid over the tile."""
    v, u = np.mgrid[0:n, 0:n] + 0.5
    cu, cv = u * cells_x / n, v * cells_y / n
    return np.floor(cu).astype(int), np.floor(cv).astype(int), cu % 1.0, cv % 1.0


def _asphalt(rng: np.random.Generator, n: int) -> np.ndarray:
    return 1.0 + 0.12 * _fbm(rng, n, (1.0, 3.0))


def _paving(rng: np.random.Generator, n: int) -> np.ndarray:
    iu, iv, fu, fv = _grid(n, 4, 4)
    tone = 1.0 + 0.06 * rng.standard_normal((4, 4))[iv % 4, iu % 4]
    joint = (np.minimum(np.minimum(fu, 1 - fu), np.minimum(fv, 1 - fv)) < 0.05)
    return tone * np.where(joint, 0.55, 1.0) + 0.05 * periodic_noise(rng, n, 1.0)


def _grass(rng: np.random.Generator, n: int) -> np.ndarray:
    base = 1.0 + 0.35 * _fbm(rng, n, (0.7, 2.0, 8.0))
    tint = 1.0 + 0.15 * periodic_noise(rng, n, 12.0)
    return np.stack([base * tint, base, base / tint], axis=-1)


def _water(rng: np.random.Generator, n: int) -> np.ndarray:
    return 1.0 + 0.05 * _fbm(rng, n, (4.0, 10.0))


def _brick(rng: np.random.Generator, n: int) -> np.ndarray:
    rows, cols = 32, 8  # 2 m tile: 6.25 cm courses, 25 cm bricks
    v, u = np.mgrid[0:n, 0:n] + 0.5
    cv = v * rows / n
    iv = np.floor(cv).astype(int)
    cu = u * cols / n + 0.5 * (iv % 2)
    iu = np.floor(cu).astype(int) % cols
    tone = 1.0 + 0.18 * rng.standard_normal((rows, cols))[iv % rows, iu]
    mortar = (np.minimum(cv % 1, 1 - cv % 1) < 0.12) | (np.minimum(cu % 1, 1 - cu % 1) < 0.04)
    return np.where(mortar, 1.9, tone) + 0.08 * periodic_noise(rng, n, 0.8)


def _plaster(rng: np.random.Generator, n: int) -> np.ndarray:
    return 1.0 + 0.02 * _fbm(rng, n, (2.0, 16.0))


def _glass(rng: np.random.Generator, n: int) -> np.ndarray:
    _, _, fu, fv = _grid(n, 2, 2)
    frame = (np.minimum(fu, 1 - fu) < 0.04) | (np.minimum(fv, 1 - fv) < 0.04)
    return np.where(frame, 3.5, 1.0 + 0.03 * periodic_noise(rng, n, 6.0))


def _window_grid(rng: np.random.Generator, n: int) -> np.ndarray:
    _, _, fu, fv = _grid(n, 1, 1)
    window = (np.abs(fu - 0.5) < 0.3) & (np.abs(fv - 0.55) < 0.28)
    sill = (np.abs(fu - 0.5) < 0.34) & (np.abs(fv - 0.25) < 0.03)
    return np.where(window, 0.15, np.where(sill, 1.3, 1.0)) + 0.03 * periodic_noise(rng, n, 2.0)


def _roof_gravel(rng: np.random.Generator, n: int) -> np.ndarray:
    return 1.0 + 0.3 * _fbm(rng, n, (0.5, 1.5, 6.0))


def _roof_metal(rng: np.random.Generator, n: int) -> np.ndarray:
    _, _, fu, _ = _grid(n, 4, 1)
    seam = np.minimum(fu, 1 - fu) < 0.06
    return np.where(seam, 1.35, 1.0) + 0.03 * periodic_noise(rng, n, 8.0)


def _foliage(rng: np.random.Generator, n: int) -> np.ndarray:
    base = np.exp(0.45 * _fbm(rng, n, (0.8, 2.5, 6.0)))
    return np.stack([base * 0.9, base, base * 0.8], axis=-1)


def _bark(rng: np.random.Generator, n: int) -> np.ndarray:
    return 1.0 + 0.3 * _fbm(rng, n, (1.0, 3.0))


def _field(rng: np.random.Generator, n: int) -> np.ndarray:
    base = 1.0 + 0.25 * _fbm(rng, n, (1.0, 5.0, 20.0))
    tint = 1.0 + 0.2 * periodic_noise(rng, n, 25.0)
    return np.stack([base * tint, base, base], axis=-1)


def _concrete(rng: np.random.Generator, n: int) -> np.ndarray:
    return 1.0 + 0.07 * _fbm(rng, n, (0.8, 4.0))


def _marking(rng: np.random.Generator, n: int) -> np.ndarray:
    return 1.0 + 0.04 * periodic_noise(rng, n, 1.5)


_PATTERNS = {
    "asphalt": _asphalt, "paving": _paving, "grass": _grass, "water": _water, "brick": _brick,
    "plaster": _plaster, "glass": _glass, "window_grid": _window_grid, "roof_gravel": _roof_gravel,
    "roof_metal": _roof_metal, "foliage": _foliage, "bark": _bark, "field": _field, "concrete": _concrete,
    "marking": _marking,
}
