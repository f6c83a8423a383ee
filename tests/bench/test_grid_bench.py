"""bench/grid.py: the adaptive grid's benchmark times what it benchmarks."""

from __future__ import annotations

from bench.grid import bench_grid


def test_the_grid_benchmark_times_grid_renders():
    """``bench_grid``'s render() walls time renders of the grid it benchmarks (they once timed
    per-pixel renders: the settings lacked method="grid"): the timed render traced the
    benchmarked grid's rays, not one a pixel."""
    report = bench_grid("cpu", 64, 32, repeat=1)
    for name, row in report["scenes"].items():
        assert row["render_rays"] == row["rays_grid"] != row["rays_pixel"], name
