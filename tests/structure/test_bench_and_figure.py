"""The benchmark's helpers (synthetic office, lidar exploration) and the boundary figure."""

import numpy as np

from maslam.eval.bench_structure import explore_snapshots, synthetic_office
from maslam.structure.figures import demo_grid, render_boundary_figure


def test_synthetic_office_is_520_m2():
    grid, start = synthetic_office()
    inside = grid.data >= 0
    assert abs(inside.sum() * grid.resolution**2 - 520.0) < 1.0
    i, j = grid.world_to_cell(start[:2])[0]
    assert grid.data[j, i] == 0


def test_exploration_reveals_more_and_stays_consistent():
    grid, start = synthetic_office()
    snaps, area = explore_snapshots(grid, start, [0.2, 0.6], spacing_m=3.0, beams=180)
    fr = [f for f, _, _ in snaps]
    assert fr == sorted(fr) and fr[0] >= 0.2 and fr[-1] > 0.6 and 300 < area < 520
    known = [int((g.data >= 0).sum()) for _, g, _ in snaps]
    assert known == sorted(known) and known[0] > 0
    # observed free cells are free in the ground truth (up to the 2 cm noise at walls)
    g = snaps[-1][1]
    wrong = np.count_nonzero((g.data == 0) & (grid.data == 100))
    assert wrong < 0.01 * np.count_nonzero(g.data == 0)


def test_boundary_figure_is_written(tmp_path):
    grid, pose = demo_grid()
    out = render_boundary_figure(grid, pose, tmp_path / "fig.png")
    assert out.is_file() and out.stat().st_size > 10_000
