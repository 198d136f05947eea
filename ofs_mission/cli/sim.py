"""``ofs sim``: synthetic worlds with ground truth — ``scene`` builds one, ``capture`` photographs it."""

from __future__ import annotations

import math
from pathlib import Path

import click

from ofs_mission.cli.options import FINITE_FLOAT, ceiling_option, force_option, output_dir_option
from ofs_mission.errors import SceneError


def parse_size(text: str) -> tuple[float, float]:
    """``400x300`` (metres east × north) or ``400``."""
    parts = text.lower().replace("×", "x").split("x")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise SceneError(f"--size must be WIDTHxHEIGHT in metres, e.g. 200x200, got {text!r}") from None
    if len(values) == 1:
        values *= 2
    if len(values) != 2:
        raise SceneError(f"--size must be WIDTHxHEIGHT in metres, e.g. 200x200, got {text!r}")
    return values[0], values[1]


def parse_floats(text: str, name: str, count: tuple[int, ...]) -> list[float]:
    """``A,B[,C]`` → floats, with a one-line error naming the option."""
    try:
        values = [float(p) for p in text.split(",")]
    except ValueError:
        raise SceneError(f"{name} must be comma-separated numbers, got {text!r}") from None
    if len(values) not in count:
        raise SceneError(f"{name} needs {' or '.join(map(str, count))} numbers, got {text!r}")
    return values


@click.group("sim")
def command() -> None:
    """Synthetic urban scenes and a capture simulator with ground truth (CPU only)."""


@command.command("scene")
@click.option("--seed", type=int, default=0, show_default=True, help="Same seed, same scene.")
@click.option("--size", default="200x200", show_default=True, help="Scene square WIDTHxHEIGHT [m].")
@click.option("--preset", type=click.Choice(["block", "campus", "lakeside"]), default="block", show_default=True)
@click.option("--max-height", type=FINITE_FLOAT, default=100.0, show_default=True, help="Tallest building allowed [m].")
@click.option("--anchor", default=None, help="LAT,LON[,GROUND_AMSL] of the scene centre (default: Zürich).")
@click.option("--sample-spacing", type=FINITE_FLOAT, default=1.0, show_default=True,
              help="Mean spacing of surface_samples.ply [m].")
@output_dir_option
def scene_cmd(seed: int, size: str, preset: str, max_height: float, anchor: str | None, sample_spacing: float,
              output_dir: str) -> None:
    """Generate a seeded procedural city block into OUTPUT (mesh, textures, scene.json, area.geojson)."""
    from rich.progress import Progress

    from ofs_mission.sitl.scene.io import write_scene
    from ofs_mission.sitl.scene.world import DEFAULT_ANCHOR, generate_scene

    anchor_t = DEFAULT_ANCHOR
    if anchor:
        a = parse_floats(anchor, "--anchor", (2, 3))
        if not (-90 <= a[0] <= 90 and -180 <= a[1] <= 180):
            raise SceneError(f"--anchor must be LAT,LON[,ALT] in degrees, got {anchor!r}")
        anchor_t = (a[0], a[1], a[2] if len(a) == 3 else 0.0)
    if not 0.05 <= sample_spacing <= 20:
        raise SceneError(f"--sample-spacing must be 0.05 … 20 m, got {sample_spacing:g}")
    with Progress(transient=True) as bar:
        task = bar.add_task("scene: layout", total=5)
        scene = generate_scene(seed, parse_size(size), preset, anchor_t, max_height)

        def step(msg: str) -> None:
            bar.update(task, advance=1, description=f"scene: {msg}")

        paths = write_scene(scene, Path(output_dir), sample_spacing, progress=step)
    meta = scene.meta
    click.echo(f"scene {preset} seed {seed}: {len(meta['buildings'])} buildings (tallest {meta['tallest_m']:.0f} m), "
               f"{len(meta['trees'])} trees, {meta['triangle_count']} triangles, hash {meta['hash'][:12]}")
    click.echo(f"wrote {Path(output_dir)}/ ({', '.join(sorted(p.name for p in paths.values()))})")
    click.echo(f"next: ofs plan {Path(output_dir) / 'area.geojson'} --altitude "
               f"{max(60, int(meta['tallest_m'] + 20))} -o MISSION_DIR")


@command.command("capture")
@click.argument("mission_file", type=click.Path(dir_okay=False))
@click.option("--scene", "scene_dir", required=True, type=click.Path(file_okay=False), help="SCENE_DIR.")
@click.option("--flight", type=click.Path(dir_okay=False), default=None,
              help="Dry-run flight log CSV: render its photo events instead of the planned photos.")
@click.option("--scale", type=FINITE_FLOAT, default=0.25, show_default=True, help="Image size / camera resolution.")
@click.option("--width", type=int, default=None, help="Image width [px] (overrides --scale).")
@click.option("--gps-sigma", type=FINITE_FLOAT, default=1.5, show_default=True,
              help="Horizontal GNSS error 1-sigma [m].")
@click.option("--gps-correlation", type=FINITE_FLOAT, default=20.0, show_default=True,
              help="GNSS error correlation time [s] (0 = white).")
@click.option("--sun", default="150,45", show_default=True, help="Sun AZIMUTH,ELEVATION [deg].")
@click.option("--shadows/--no-shadows", default=True, show_default=True)
@click.option("--motion-blur", is_flag=True, help="Blur by speed × shutter time.")
@click.option("--truth-maps/--no-truth-maps", default=True, show_default=True,
              help="Per-pixel depth/normal/id maps in truth/ (poses are always written).")
@click.option("--seed", type=int, default=0, show_default=True, help="Noise seed.")
@click.option("--limit", type=int, default=None, help="Render only the first N captures.")
@click.option("--workers", type=int, default=1, show_default=True,
              help="Render processes (1 = this process, already multi-threaded).")
@ceiling_option
@output_dir_option
@force_option
def capture_cmd(mission_file: str, scene_dir: str, flight: str | None, scale: float, width: int | None,
                gps_sigma: float, gps_correlation: float, sun: str, shadows: bool, motion_blur: bool,
                truth_maps: bool, seed: int, limit: int | None, workers: int, ceiling_m: float, output_dir: str,
                force: bool) -> None:
    """Render every capture of MISSION_FILE in SCENE_DIR into OUTPUT (images, captures.json, truth/)."""
    from dataclasses import replace

    from rich.progress import Progress

    from ofs_mission.fileio import check_output_dir, staged_directory
    from ofs_mission.mission import load_mission
    from ofs_mission.sitl.capture.sensor import PoseNoise, SensorModel
    from ofs_mission.sitl.capture.shots import shots_from_flight, shots_from_mission
    from ofs_mission.sitl.capture.simulate import CaptureOptions, simulate_captures
    from ofs_mission.sitl.render.raycast import Lighting
    from ofs_mission.sitl.scene.io import load_scene

    if not (0.005 <= scale <= 1.0) or (width is not None and not 16 <= width <= 8192):
        raise SceneError("--scale must be 0.005 … 1 and --width 16 … 8192 px")
    if not (0 <= gps_sigma <= 1000 and 0 <= gps_correlation <= 1e6):  # also refuses nan
        raise SceneError("--gps-sigma must be 0 … 1000 m and --gps-correlation 0 … 1e6 s")
    az, el = parse_floats(sun, "--sun", (2,))
    if not (1 <= el <= 90 and math.isfinite(az)):
        raise SceneError(f"--sun must be a finite azimuth and an elevation of 1 … 90°, got {sun!r}")
    out = Path(output_dir)
    check_output_dir(out, ("captures.json",), force)  # before any rendering
    mission = load_mission(mission_file, ceiling_m)
    scene = load_scene(scene_dir)
    shots = shots_from_flight(flight, mission) if flight else shots_from_mission(mission)
    if limit is not None:
        shots = shots[:max(0, limit)]
    options = CaptureOptions(
        scale=scale, width_px=width, seed=seed, truth_maps=truth_maps, workers=max(1, workers),
        sensor=replace(SensorModel(), motion_blur=motion_blur),
        noise=replace(PoseNoise(), horizontal_sigma_m=gps_sigma, vertical_sigma_m=2 * gps_sigma,
                      correlation_s=gps_correlation),
        lighting=Lighting(sun_azimuth_deg=az, sun_elevation_deg=el, shadows=shadows),
    )
    if not shots:
        raise SceneError("nothing to render: the mission (or --limit) leaves no captures")
    with Progress() as bar, staged_directory(out, last=("captures.json",)) as staging:
        task = bar.add_task("rendering captures", total=len(shots))
        result = simulate_captures(mission, scene, shots, staging, options,
                                   progress=lambda n: bar.update(task, advance=n))
    m = result.manifest
    empty = sum(1 for h in result.hit_fractions if h == 0.0)
    click.echo(f"{len(m.records)} images {m.camera.width_px}x{m.camera.height_px} → {output_dir}/ "
               f"(captures.json, truth/); mean scene coverage {sum(result.hit_fractions) / len(m.records):.0%}"
               + (f"; {empty} images see only sky" if empty else ""))
