"""Tiny synthetic scenes for the quality tests: a wall with a box in front of it, and views of it."""

import numpy as np
import pytest

from ofs_mission.quality.views import View

WALL_X = 0.0
BOX_MIN, BOX_MAX = np.array([3.0, -2.0, 0.0]), np.array([6.0, 2.0, 6.0])


def grid_wall(spacing: float = 0.5) -> np.ndarray:
    """Points on the wall x = 0, y ∈ [−10, 10], z ∈ [0.25, 9.75] (its face looks along +x)."""
    y, z = np.meshgrid(np.arange(-10, 10 + 1e-9, spacing), np.arange(0.25, 9.75 + 1e-9, spacing))
    return np.column_stack([np.full(y.size, WALL_X), y.ravel(), z.ravel()])


def box_mesh() -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangles of the wall quad plus the closed occluding box."""
    import open3d as o3d

    box = o3d.geometry.TriangleMesh.create_box(*(BOX_MAX - BOX_MIN)).translate(BOX_MIN)
    wall_v = np.array([[WALL_X, -10, 0], [WALL_X, 10, 0], [WALL_X, 10, 10], [WALL_X, -10, 10]], float)
    wall_t = np.array([[0, 1, 2], [0, 2, 3]])
    v = np.concatenate([wall_v, np.asarray(box.vertices)])
    t = np.concatenate([wall_t, np.asarray(box.triangles) + 4])
    return v, t


@pytest.fixture
def scene_mesh() -> tuple[np.ndarray, np.ndarray]:
    """The wall + box truth mesh (vertices, triangles)."""
    return box_mesh()


@pytest.fixture
def box_bounds() -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corners of the occluding box."""
    return BOX_MIN.copy(), BOX_MAX.copy()


@pytest.fixture
def wall_points() -> np.ndarray:
    return grid_wall()


@pytest.fixture
def behind_box_view() -> View:
    """A camera on the far side of the box from the wall, level, looking west at the wall."""
    return View.from_angles("behind", (30.0, 0.0, 3.0), 270.0, 0.0, width_px=160, height_px=120, fx_px=200.0)


@pytest.fixture
def side_view() -> View:
    """A camera well to the side, looking at the hidden part of the wall past the box."""
    return View.from_angles("side", (20.0, 20.0, 3.0), 225.0, 0.0, width_px=160, height_px=120, fx_px=150.0)


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """A complete run directory made by the real CLIs: a 60 × 60 m block, 45 photos (nadir, NE, SW at 50 m)
    rendered at 320 × 240, COLMAP geometry, and a 30-iteration splat at 80 × 60 (error maps 4× smaller
    than the images). RUN/captures, RUN/geometry, RUN/splat, as ``ofs quality dataset`` expects."""
    from ofs_mission.cli import main

    root = tmp_path_factory.mktemp("quality-run")
    run = root / "run"
    steps = [
        ["sim", "scene", "--seed", "1", "--size", "60x60", "--preset", "block", "-o", str(root / "scene")],
        ["plan", str(root / "scene" / "area.geojson"), "--altitude", "50", "--front-overlap", "0.6",
         "--side-overlap", "0.5", "--directions", "nadir,NE,SW", "-o", str(root / "plan")],
        ["sim", "capture", str(root / "plan" / "mission.json"), "--scene", str(root / "scene"), "--width", "320",
         "--no-truth-maps", "-o", str(run / "captures")],
        ["recon", "geometry", str(run / "captures"), "-o", str(run / "geometry")],
        ["recon", "splat", str(run / "geometry"), "--captures", str(run / "captures"), "-o", str(run / "splat"),
         "--iterations", "30", "--resolution", "80x60"],
    ]
    for args in steps:
        assert main(args) == 0, args
    return run


@pytest.fixture(scope="session")
def tiny_ds(tiny_run, tmp_path_factory):
    """``ofs quality dataset`` of the tiny run (Base + Sparse samples and baseline cues)."""
    from ofs_mission.cli import main

    ds = tmp_path_factory.mktemp("quality-ds") / "ds"
    assert main(["quality", "dataset", str(tiny_run), "-o", str(ds)]) == 0
    return ds
