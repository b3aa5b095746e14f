"""Benchmarks of the hot paths; prints figures (``make bench`` or ``python -m segfly.bench``).

Wall-clock numbers belong here, never in unit tests.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from .camera import Pose, project
from .synth.generate import SynthConfig
from .taxonomy import Taxonomy

REPO_TAXONOMY = Path(__file__).resolve().parents[2] / "config" / "taxonomy.yaml"
CAMERAS = SynthConfig(thermal=True).cameras()  # the synthetic survey's default RGB and thermal cameras
RGB, THERMAL = CAMERAS["rgb"], CAMERAS["thermal"]


def _best_of(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def bench_projection(repeats: int) -> None:
    rng = np.random.default_rng(0)
    pose = Pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 40.0])
    for n in (100_000, 1_000_000, 4_000_000):
        points = np.c_[rng.uniform(-30, 30, (n, 2)), rng.uniform(-2, 5, n)]
        t = _best_of(lambda: project(points, pose, RGB), repeats)
        print(f"project          {n:>9,d} points  {t * 1e3:8.1f} ms  {n / t / 1e6:6.1f} Mpts/s  "
              f"{n * 24 * 2 / t / 1e9:5.2f} GB/s in+out")
    grid = RGB.pixel_grid().reshape(-1, 2)
    t = _best_of(lambda: RGB.pixels_to_normalized(grid), repeats)
    print(f"undistort        {len(grid):>9,d} pixels  {t * 1e3:8.1f} ms  {len(grid) / t / 1e6:6.1f} Mpx/s")


def bench_render(repeats: int) -> None:
    from .synth.flight import nadir_rotation
    from .synth.render import Renderer
    from .synth.world import generate_world

    taxonomy = Taxonomy.load(REPO_TAXONOMY)
    start = time.perf_counter()
    world = generate_world(1, taxonomy)
    print(f"world generation (150 m, seed 1)        {time.perf_counter() - start:8.2f} s")
    renderer = Renderer(world, taxonomy, threads=1)
    pose = Pose.from_center(nadir_rotation(0.0, 10.0), [75.0, 75.0, 40.0])
    rng = np.random.default_rng(0)
    for name, cam, shade in (("rgb", RGB, renderer.rgb), ("thermal", THERMAL, renderer.thermal)):
        renderer.cast(cam, pose)  # ray directions cached, numba compiled
        t = _best_of(lambda: shade(renderer.cast(cam, pose), rng), repeats)
        print(f"render {name:<8} {cam.width}x{cam.height}, 1 thread  {t * 1e3:8.1f} ms  "
              f"{cam.width * cam.height / t / 1e6:6.2f} Mrays/s (plus sun-map shadows)")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    bench_projection(args.repeats)
    bench_render(args.repeats)


if __name__ == "__main__":
    main()
