"""The compiled loops of the explorers give what the numpy code they replace gives."""

from __future__ import annotations

import numpy as np
import pytest

from maslam.decision.aou import _near_reachable
from maslam.decision.candidates import _beam_cells, _stand_ins, visible_unknown_m2
from maslam.sim.raycast import GridRaycaster
from maslam.slam.grid import OccupancyGrid


def _random_grid(rng: np.random.Generator) -> OccupancyGrid:
    """A grid of random unknown / free / occupied cells, rotated and offset."""
    h, w = int(rng.integers(15, 70)), int(rng.integers(15, 70))
    d = rng.choice(np.array([-1, 0, 100], dtype=np.int8), size=(h, w), p=[0.4, 0.5, 0.1])
    res = float(rng.choice([0.05, 0.1, 0.13]))
    return OccupancyGrid(d, res, np.array([rng.normal(), rng.normal(), rng.uniform(-3, 3)]))


def _sampled_view_m2(grid: OccupancyGrid, pts: np.ndarray, range_m: float, rays: int):
    """The unknown area the half-cell beam samples cross, counted with ``np.unique``."""
    rc = GridRaycaster(grid, pad_m=range_m + 0.5)
    angles = np.linspace(-np.pi, np.pi, rays, endpoint=False)
    unknown = grid.unknown_mask().ravel()
    out = np.zeros(len(pts))
    for k, p in enumerate(pts):
        cells = np.unique(_beam_cells(rc, grid, p, angles, range_m)[0])
        out[k] = float(np.count_nonzero(unknown[cells])) * grid.cell_area_m2
    return out


@pytest.mark.parametrize(("range_m", "rays"), [(8.0, 120), (2.7, 37)])
def test_compiled_view_counts_the_cells_the_beam_samples_cross(range_m, rays) -> None:
    rng = np.random.default_rng(int(range_m * 10) + rays)
    seen = 0.0
    for _ in range(12):
        g = _random_grid(rng)
        pts = rng.uniform(-3.0, 9.0, size=(15, 2))  # some outside the grid
        want = _sampled_view_m2(g, pts, range_m, rays)
        np.testing.assert_array_equal(visible_unknown_m2(g, pts, range_m=range_m, rays=rays), want)
        seen += want.sum()
    assert seen > 0  # the grids do show unknown cells


def test_near_reachable_matches_every_cell_centre_within_the_radius() -> None:
    rng = np.random.default_rng(4)
    hits = 0
    for _ in range(20):
        g = _random_grid(rng)
        reachable = rng.random(g.shape) < 0.03
        xy = rng.uniform(-2.0, 8.0, size=(40, 2))
        radius = float(rng.uniform(0.05, 1.2))
        jj, ii = np.nonzero(reachable)
        centres = g.cell_to_world(np.column_stack([ii, jj]))
        d2 = ((xy[:, None, :] - centres[None, :, :]) ** 2).sum(axis=2)
        want = (d2 <= radius**2 + 1e-12).any(axis=1) if len(centres) else np.zeros(40, bool)
        got = _near_reachable(g, reachable, xy, radius)
        np.testing.assert_array_equal(got, want)
        hits += int(want.sum())
    assert 0 < hits < 20 * 40  # both outcomes occur
    assert _near_reachable(g, reachable, np.zeros((0, 2)), 1.0).shape == (0,)


def test_stand_ins_are_the_nearest_feasible_point_of_each_infeasible_one() -> None:
    rng = np.random.default_rng(7)
    for _ in range(30):
        infeasible = rng.uniform(0, 10, size=(int(rng.integers(1, 6)), 2))
        full = rng.uniform(0, 10, size=(int(rng.integers(1, 60)), 2))
        ok = rng.random(len(full)) < 0.4

        def feasible(p: np.ndarray, full=full, ok=ok) -> np.ndarray:
            return np.array([ok[np.flatnonzero((full == q).all(axis=1))[0]] for q in p])

        want = set()
        for q in infeasible:  # nearest first, one per infeasible point
            d = np.hypot(*(full - q).T)
            for m in np.argsort(d, kind="stable"):
                if d[m] > 2.5:
                    break
                if ok[m]:
                    want.add(int(m))
                    break
        got = _stand_ins(infeasible, full, feasible, 2.5)
        np.testing.assert_array_equal(got, full[sorted(want)])
