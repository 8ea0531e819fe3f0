"""The compiled matcher and mapper kernels against plain references."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from maslam.slam import _kernels
from maslam.slam.mapping import LogOddsGrid
from maslam.slam.registration import PointMap


def _walls(rng: np.random.Generator) -> np.ndarray:
    t = np.linspace(0.0, 1.0, 150)[:, None]
    segs = [((0, 0), (8, 0)), ((8, 0), (8, 5)), ((8, 5), (0, 5)), ((3, 0), (3, 2.5))]
    pts = np.vstack([np.array(a) + (np.array(b) - np.array(a)) * t for a, b in segs])
    return pts + rng.normal(0.0, 0.004, pts.shape)


@pytest.mark.parametrize("gate", [0.05, 0.15, 0.6, 2.5])
def test_grid_nearest_matches_kdtree(gate: float) -> None:
    rng = np.random.default_rng(3)
    pts = _walls(rng)
    q = np.vstack([pts[::3] + rng.normal(0, 0.08, (200, 2)), rng.uniform(-4, 12, (150, 2))])
    d_ref, _ = cKDTree(pts).query(q, k=1, distance_upper_bound=gate)
    d, i = PointMap(pts).nearest(q, gate)
    assert np.array_equal(np.isfinite(d), np.isfinite(d_ref))
    hit = np.isfinite(d_ref)
    assert hit.any() and (~hit).any()  # both cases are exercised
    np.testing.assert_allclose(d[hit], d_ref[hit], rtol=0, atol=1e-12)
    assert np.all(i[~hit] == len(pts))


def test_grid_knn_matches_kdtree() -> None:
    rng = np.random.default_rng(4)
    pts = np.vstack([_walls(rng), rng.uniform(0, 8, (60, 2))])
    x0, y0, nx, ny, start, order = _kernels.grid_build(pts, 0.25)
    nn = _kernels.grid_knn(pts, x0, y0, 0.25, nx, ny, start, order, 8)
    d_ref, _ = cKDTree(pts).query(pts, k=8)
    d = np.hypot(*(pts[nn] - pts[:, None, :]).transpose(2, 0, 1))
    np.testing.assert_allclose(d, d_ref, rtol=0, atol=1e-12)  # same distances, in order


def test_empty_and_tiny_point_maps() -> None:
    empty = PointMap(np.zeros((0, 2)))
    d, _ = empty.nearest(np.zeros((3, 2)), 1.0)
    assert np.all(np.isinf(d))
    tiny = PointMap(np.array([[1.0, 1.0], [1.2, 1.0]]))  # fewer points than normal_k
    assert not tiny.linear.any()
    d, i = tiny.nearest(np.array([[1.0, 1.05]]), 0.1)
    assert i[0] == 0 and d[0] == pytest.approx(0.05)


def _reference_integrate(res: float, pose, ranges, angles, hit) -> dict:
    """Cell -> (log-odds, count) by the documented rule, one beam sample at a time."""
    free, occ = set(), set()
    ox, oy = pose[0] / res, pose[1] / res
    for r, a, h in zip(ranges / res, angles + pose[2], hit, strict=True):
        c, s = np.cos(a), np.sin(a)
        for k in range(max(int(np.floor((r - 1.0) * 2.0)), 0)):
            free.add((int(np.floor(ox + k * 0.5 * c)), int(np.floor(oy + k * 0.5 * s))))
        if h:
            occ.add((int(np.floor(ox + r * c)), int(np.floor(oy + r * s))))
    out = {cell: (-0.4, 1) for cell in free - occ}
    out.update({cell: (0.85, 1) for cell in occ})
    return out


def test_integrate_matches_the_reference_rule_and_undoes() -> None:
    rng = np.random.default_rng(5)
    g = LogOddsGrid(0.1)
    pose = np.array([1.23, -0.47, 0.3])
    angles = np.linspace(-np.pi, np.pi, 90, endpoint=False)
    ranges = rng.uniform(0.05, 4.0, 90)
    hit = rng.random(90) < 0.7
    g.integrate(pose, ranges, angles, hit)
    jj, ii = np.nonzero(g.seen)
    got = {(g.i0 + i, g.j0 + j): (g.L[j, i], g.seen[j, i]) for j, i in zip(jj, ii, strict=True)}
    ref = _reference_integrate(0.1, pose, ranges, angles, hit)
    assert got.keys() == ref.keys()
    for cell, (lo, n) in ref.items():
        assert got[cell][0] == pytest.approx(lo) and got[cell][1] == n
    g.integrate(pose, ranges, angles, hit, sign=-1)
    assert not g.seen.any() and np.allclose(g.L, 0.0)
