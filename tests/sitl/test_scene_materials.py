"""Materials: aperiodic modulation (no repeat at any lag), its statistics and clamping, seeded variation, hard set."""

from __future__ import annotations

import numpy as np
import pytest

from ofs_mission.sitl.render import noise, noise_kernels
from ofs_mission.sitl.render.camera import CameraPose, PinholeCamera
from ofs_mission.sitl.render.raycast import Lighting, Renderer
from ofs_mission.sitl.scene.materials import BY_NAME, make_textures, material_id
from ofs_mission.sitl.scene.mesh import MeshBuilder

CAMERA = PinholeCamera(width_px=256, height_px=256, fx_px=256.0, fy_px=256.0, cx_px=128.0, cy_px=128.0)
NADIR = CameraPose(position_m=(0.0, 0.0, 64.0), heading_deg=0.0, pitch_deg=-90.0)  # 0.25 m pixels, 64 m wide


def _plane(name: str, seed: int = 5) -> np.ndarray:
    """Luminance of a nadir view of a 600 m ground plane of material ``name`` (no shadows)."""
    mb = MeshBuilder(np.random.default_rng(seed))
    mb.ground_rect(-300.0, -300.0, 300.0, 300.0, material_id(name))
    frame = Renderer(mb.build(), make_textures(0)).render(CAMERA, NADIR, Lighting(shadows=False, reflections=False))
    return frame.radiance.mean(axis=-1).astype(np.float64)


def _highpass_autocorrelation(img: np.ndarray) -> np.ndarray:
    """Normalised circular autocorrelation of ``img`` minus its 3×3… Gaussian blur (σ = 2 px)."""
    f = np.fft.fftfreq(img.shape[0])
    gauss = np.exp(-2.0 * (np.pi * 2.0) ** 2 * (f[:, None] ** 2 + f[None, :] ** 2))
    spec = np.fft.fft2(img - img.mean())
    high = spec * (1.0 - gauss)
    ac = np.real(np.fft.ifft2(np.abs(high) ** 2))
    return ac / ac[0, 0]


def _peak_beyond(ac: np.ndarray, min_lag_px: int) -> float:
    n = ac.shape[0]
    lag = np.minimum(np.arange(n), n - np.arange(n))
    r = np.hypot(lag[:, None], lag[None, :])
    return float(ac[r >= min_lag_px].max())


def test_materials_metric_detects_a_repeating_texture():
    rng = np.random.default_rng(0)
    tile = rng.standard_normal((32, 32))
    assert _peak_beyond(_highpass_autocorrelation(np.tile(tile, (8, 8))), 4) > 0.9  # a 32 px period is caught
    assert _peak_beyond(_highpass_autocorrelation(rng.standard_normal((256, 256))), 4) < 0.1


@pytest.mark.parametrize("name", ["grass", "asphalt", "roof_gravel", "concrete", "field", "foliage"])
def test_materials_rendered_surface_has_no_repeat_at_any_lag(name):
    img = _plane(name)
    assert img.std() / img.mean() > 0.02  # there is texture to match on
    # 1 m … 45 m lags: the old 1–4 m tiles (and 24 m field tile) gave peaks near 1 here
    assert _peak_beyond(_highpass_autocorrelation(img), 4) < 0.25


def test_materials_hard_set_stays_weakly_textured():
    contrast = {n: float(np.std(img - _blur(img)) / img.mean()) for n in ("grass", "roof_gravel", "plaster", "water")
                for img in [_plane(n)]}
    assert contrast["plaster"] < 0.3 * contrast["grass"] and contrast["water"] < 0.3 * contrast["roof_gravel"]
    assert BY_NAME["glass"].specular > 0 and BY_NAME["water"].specular > 0 and BY_NAME["glass"].noise_amp < 0.05


def _blur(img: np.ndarray) -> np.ndarray:
    f = np.fft.fftfreq(img.shape[0])
    gauss = np.exp(-2.0 * (np.pi * 2.0) ** 2 * (f[:, None] ** 2 + f[None, :] ** 2))
    return np.real(np.fft.ifft2(np.fft.fft2(img) * gauss))


def test_materials_modulation_has_the_stated_spread_and_fades_below_a_pixel():
    rng = np.random.default_rng(3)
    n = 200_000
    u, v = rng.uniform(0, 2000, n), rng.uniform(0, 2000, n)
    grass = np.full(n, material_id("grass"))
    table, octaves = noise.material_table(), noise.octave_table()
    tile = np.full(n, BY_NAME["grass"].texture_m)
    sharp = noise.modulation(u, v, tile, np.full(n, 1e-4), grass, table, octaves)
    # green carries no hue drift: its log is the octave sum, std = noise_amp (VALUE_STD measured here too)
    assert np.log(sharp[:, 1]).std() == pytest.approx(BY_NAME["grass"].noise_amp, rel=0.15)
    assert noise.value_noise(u * 7.3, v * 7.3, 1).std() == pytest.approx(noise.VALUE_STD, rel=0.03)
    blurred = noise.modulation(u, v, tile, np.full(n, 200.0), grass, table, octaves)
    assert np.log(blurred[:, 1]).std() < 0.01  # every octave is finer than the pixel: averaged away


def test_materials_numba_hash_and_constants_match_the_numpy_reference():
    ix = np.array([0, 1, -1, 123456, -98765, 2**20])
    iy = np.array([0, -7, 5, 42, 31337, -(2**19)])
    ref = noise.lattice(ix, iy, 37)
    fast = np.array([noise_kernels._lattice(int(a), int(b), 37) for a, b in zip(ix, iy, strict=True)])
    assert np.array_equal(ref, fast) and np.all(np.abs(ref) <= 1.0)
    assert (noise_kernels._CELL_SEED, noise_kernels._HUE_SEED, noise_kernels._HUE_M,
            noise_kernels._VALUE_STD) == (
        noise.CELL_SEED, noise.HUE_SEED, noise.HUE_WAVELENGTH_M, noise.VALUE_STD)


def test_materials_face_offsets_and_tints_are_seeded():
    a, b, c = _plane("grass", 5), _plane("grass", 5), _plane("grass", 6)
    assert np.array_equal(a, b)
    assert np.corrcoef(a.ravel(), c.ravel())[0, 1] < 0.2  # another seed: another stretch of noise
    mb = MeshBuilder()
    mb.ground_rect(0, 0, 1, 1, material_id("grass"))
    assert np.array_equal(mb.build().tints(), np.ones((2, 3), np.float32))  # hand-built meshes stay plain
