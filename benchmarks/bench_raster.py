"""CPU rasteriser speed: one training iteration (SH3 colour, forward + backward + Adam) on one view.

Issue 13 targets on 2 cores: 100 k Gaussians at 320×240 ≤ 0.2 s / iteration, at 640×480 ≤ 0.45 s;
anchors of an earlier numba rasteriser: 0.27 / 0.46 / 0.90 s at 160×120 / 320×240 / 640×480. The scene is
what training starts from: Gaussians on a gently undulating 120×90 m surface seen from 60 m with an oblique
camera, isotropic with the mean 3-NN distance as scale, opacity 0.1 (the densest state: later in training
opacities grow and the per-pixel walk stops earlier). ``overlaps`` are Gaussian–tile pairs, ``covered px``
pixels with alpha > 0, ``blends`` the (pixel, Gaussian) pairs composited (the rasteriser's work: covered
pixels × Gaussians per pixel); ``CPU s`` is process CPU time (all threads), which is steadier than wall time
on a shared machine, and the header prints the load average the run saw. The loop runs as the trainer's CPU
loop does: torch at one thread (``backend_cpu.torch_threads``: its OpenMP workers spin after each op and
took the numba workers' cores) and ``optim.SplatAdam``. ``main + busiest thread CPU s`` (Linux schedstat)
is the main thread's CPU time plus that of the busiest other thread: about the wall time on two idle cores
when the two numba workers are equally loaded in every parallel region (tiles drawn from a counter or dealt
round robin keep them so); an estimate, not a measurement, for a machine whose wall time is set by the other jobs.
Measured 2026-12-15 11:00–11:07 (load average 15–22 on 2 cores, three rounds alternating with the code
before, run from a copy): 0.15–0.18 / 0.20–0.23 / 0.39–0.42 CPU s and 0.08–0.10 / 0.11–0.13 / 0.21–0.22 s
main + busiest thread at 160×120 / 320×240 / 640×480, 1.3–1.4× less CPU than before (README table).

    .venv/bin/python benchmarks/bench_raster.py [--gaussians 100000] [--sizes 160x120,320x240,640x480] [--reps 5]
"""

from __future__ import annotations

import argparse
import math
import resource
import statistics
import time

import numpy as np


def scene(n: int, seed: int = 0, color: str = "sh3"):  # type: ignore[no-untyped-def]
    from ofs_mission.recon.splat.model import GaussianModel

    rng = np.random.default_rng(seed)
    xy = rng.uniform([-60, -45], [60, 45], (n, 2))
    z = 2.0 * np.sin(xy[:, 0] / 9.0) * np.cos(xy[:, 1] / 7.0) + rng.normal(0, 0.3, n)
    return GaussianModel.from_points(np.column_stack([xy, z]), rng.uniform(0, 1, (n, 3)), color, 1)


def camera(width: int, height: int):  # type: ignore[no-untyped-def]
    from ofs_mission.recon.splat.rasterizer import Camera

    pitch = math.radians(60.0)  # looking down 60° below the horizon, from 60 m, south of the centre
    rot = np.array([[1, 0, 0], [0, -math.sin(pitch), -math.cos(pitch)], [0, math.cos(pitch), -math.sin(pitch)]])
    centre = np.array([0.0, -60.0 / math.tan(pitch), 60.0])
    f = 0.75 * width
    return Camera.from_matrices([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1]],
                                np.hstack([rot, (-rot @ centre)[:, None]]), width, height)


def iteration(model, opt, cam, target):  # type: ignore[no-untyped-def]
    from ofs_mission.recon.splat.losses import photometric_loss
    from ofs_mission.recon.splat.rasterizer import render

    res = render(cam, model.means, model.quats, model.log_scales, model.opacities(), model.colors(cam.centre, 3))
    photometric_loss(res.image, target).backward()
    opt.step()
    opt.zero_grad(set_to_none=True)
    return res


def thread_cpu() -> dict[int, float]:
    """CPU seconds so far of each thread of this process (Linux ``schedstat``; empty elsewhere)."""
    import os

    out = {}
    try:
        for tid in os.listdir("/proc/self/task"):
            with open(f"/proc/self/task/{tid}/schedstat") as f:
                out[int(tid)] = int(f.read().split()[0]) / 1e9
    except OSError:
        return {}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gaussians", type=int, default=100_000)
    parser.add_argument("--sizes", default="160x120,320x240,640x480")
    parser.add_argument("--reps", type=int, default=5)
    parser.add_argument("--color", choices=["sh3", "compact"], default="sh3")
    args = parser.parse_args()
    from ofs_mission.recon.splat.backend_cpu import torch_threads
    from ofs_mission.recon.splat.optim import SplatAdam

    model = scene(args.gaussians, color=args.color)
    opt = SplatAdam(model.parameters(), lr=1e-4, eps=1e-15)  # the trainer's CPU optimizer
    import os

    with torch_threads(1):  # as the trainer's CPU loop
        table(args, model, opt)
    print(f"load average {os.getloadavg()[0]:.1f} at the end")
    print(f"peak RSS {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")


def table(args: argparse.Namespace, model, opt) -> None:  # type: ignore[no-untyped-def]
    """One row per size: median wall and CPU seconds per iteration, overlaps, covered pixels, blends."""
    import os

    import torch
    from numba import get_num_threads

    print(f"{args.gaussians:,} Gaussians, SH degree 3 ({args.color}), forward + backward + Adam, median of {args.reps} "
          f"after one warm-up; torch {torch.get_num_threads()} / numba {get_num_threads()} threads; "
          f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs")
    print("| size | s / iteration (wall) | CPU s | main + busiest thread CPU s | overlaps | covered px | blends "
          "| blends / covered px | CPU µs / 1 k blends |")
    print("|---|---|---|---|---|---|---|---|---|")
    import threading

    main_tid = threading.get_native_id()
    for size in args.sizes.split(","):
        w, h = (int(v) for v in size.split("x"))
        cam = camera(w, h)
        target = torch.rand(h, w, 3)
        iteration(model, opt, cam, target)
        walls, cpus, paths = [], [], []
        for _ in range(args.reps):
            t0, c0, th0 = time.perf_counter(), time.process_time(), thread_cpu()
            res = iteration(model, opt, cam, target)
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
            used = {k: v - th0.get(k, 0.0) for k, v in thread_cpu().items()}
            paths.append(used.pop(main_tid, math.nan) + max(used.values(), default=0.0))
        blends = res.stats.get("blends", 0)
        cpu = statistics.median(cpus)
        print(f"| {w}×{h} | {statistics.median(walls):.3f} | {cpu:.3f} | {statistics.median(paths):.3f} | "
              f"{res.overlaps:,} | {res.covered_px:,} | {blends:,} | {blends / max(res.covered_px, 1):.1f} | "
              f"{1e9 * cpu / max(blends, 1):.0f} |")


if __name__ == "__main__":
    main()
