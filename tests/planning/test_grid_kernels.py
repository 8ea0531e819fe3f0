"""The compiled grid search and segment walk against plain references."""

import math

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from maslam.planning import _kernels
from maslam.planning.costmap import Costmap
from maslam.planning.grid_search import grid_shortest_path, path_cost_field
from maslam.slam.grid import OccupancyGrid


def _costmap(seed: int = 0) -> Costmap:
    rng = np.random.default_rng(seed)
    data = np.zeros((60, 90), dtype=np.int8)
    data[[0, -1], :] = 100
    data[:, [0, -1]] = 100
    data[20, 10:70] = 100  # a wall with a gap at its end
    data[20:50, 45] = 100
    blobs = rng.integers(1, 59, (40, 2))
    data[blobs[:, 0], blobs[:, 1] * 3 // 2] = 100
    data[50:, 70:] = -1  # unknown corner
    return Costmap.from_grid(OccupancyGrid(data, 0.1), robot_radius_m=0.1, margin_m=0.0)


def _scipy_field(t: np.ndarray, res: float, start: tuple[int, int]) -> np.ndarray:
    """The 8-connected cost field by scipy's Dijkstra on an explicit graph."""
    h, w = t.shape
    node = np.full(t.shape, -1)
    node[t] = np.arange(int(t.sum()))
    rows, cols, costs = [], [], []
    for (dj, di), c in (((0, 1), res), ((1, 0), res)):
        m = t[: h - dj, : w - di] & t[dj:, di:]
        rows.append(node[: h - dj, : w - di][m])
        cols.append(node[dj:, di:][m])
        costs.append(np.full(int(m.sum()), c))
    ur = t[:-1, :-1] & t[1:, 1:] & t[:-1, 1:] & t[1:, :-1]
    d = res * math.sqrt(2.0)
    for a, b in ((node[:-1, :-1], node[1:, 1:]), (node[:-1, 1:], node[1:, :-1])):
        rows.append(a[ur])
        cols.append(b[ur])
        costs.append(np.full(int(ur.sum()), d))
    n = int(t.sum())
    g = coo_matrix((np.concatenate(costs), (np.concatenate(rows), np.concatenate(cols))), (n, n))
    out = np.full(t.shape, np.inf)
    out[t] = dijkstra(g.tocsr(), directed=False, indices=int(node[start[1], start[0]]))
    return out


def test_cost_field_matches_scipy_dijkstra() -> None:
    cm = _costmap()
    jj, ii = np.nonzero(cm.traversable)
    start = (int(ii[100]), int(jj[100]))
    got = path_cost_field(cm, np.array(start))
    ref = _scipy_field(cm.traversable, cm.resolution, start)
    assert np.array_equal(np.isfinite(got), np.isfinite(ref))
    assert np.isinf(ref).any() and np.isfinite(ref).sum() > 1000  # walls and reach both
    np.testing.assert_allclose(got[np.isfinite(ref)], ref[np.isfinite(ref)], rtol=1e-12)


def test_shortest_path_is_connected_and_optimal() -> None:
    cm = _costmap(1)
    jj, ii = np.nonzero(cm.traversable)
    s, g = np.array([ii[5], jj[5]]), np.array([ii[-5], jj[-5]])
    path = grid_shortest_path(cm, s, g)
    assert path is not None
    assert np.array_equal(path[0], s) and np.array_equal(path[-1], g)
    steps = np.abs(np.diff(path, axis=0))
    assert steps.max() == 1 and np.all(steps.sum(1) >= 1)  # 8-connected, no repeats
    assert cm.traversable[path[:, 1], path[:, 0]].all()
    length = cm.resolution * np.hypot(*np.diff(path, axis=0).T).sum()
    ref = _scipy_field(cm.traversable, cm.resolution, (int(s[0]), int(s[1])))
    assert length == pytest.approx(ref[g[1], g[0]], rel=1e-12)


def test_unreachable_and_blocked_queries() -> None:
    t = np.ones((10, 10), dtype=bool)
    t[:, 5] = False  # a full wall
    d, p = _kernels.grid_dijkstra(t, 1, 1, 0.1, 8, 8, np.inf)
    assert np.isinf(d[8, 8]) and p[8, 8] == -1 and d[1, 1] == 0.0
    d, _ = _kernels.grid_dijkstra(t, 5, 1, 0.1, -1, -1, np.inf)  # start on the wall
    assert np.isinf(d).all()
    d, _ = _kernels.grid_dijkstra(t, 1, 1, 0.1, -1, -1, 0.25)  # bounded sweep
    assert np.isfinite(d[1, 3]) and np.isinf(d[1, 4])


def test_walk_matches_the_cell_list() -> None:
    cm = _costmap(2)
    rng = np.random.default_rng(3)
    h, w = cm.shape
    ext = np.array([w, h]) * cm.resolution
    n_ok = 0
    for _ in range(3000):
        a, b = rng.uniform(0, ext), rng.uniform(0, ext)
        if rng.random() < 0.2:  # axis-aligned and through-corner cases
            b = a + np.round(rng.uniform(-2, 2, 2) / cm.resolution) * cm.resolution
        cells = cm.segment_cells_local(a, b)
        ref = bool(cm.cells_traversable(cells).all())
        assert cm.segment_valid_local(a, b) == ref
        n_ok += ref
    assert 50 < n_ok < 2950  # both answers are exercised
