"""M_d, boundary ROIs, M_p and the ROI lattice on hand-made grids (answers worked by hand)."""

import numpy as np
import pytest

from maslam.slam.grid import OccupancyGrid
from maslam.structure import StructuredMap, StructureParams
from maslam.structure.partition import (
    boundary_mask,
    chebyshev_mask,
    classify,
    make_lattice,
    roi_counts,
)

U, F, W = -1, 0, 100


def one_roi(n_occ: int, n_free: int, n: int = 4) -> OccupancyGrid:
    """A single n x n ROI with ``n_occ`` occupied, then ``n_free`` free cells, rest unknown."""
    cells = [W] * n_occ + [F] * n_free + [U] * (n * n - n_occ - n_free)
    return OccupancyGrid(np.array(cells, dtype=np.int8).reshape(n, n), 0.1)


def md_of(grid: OccupancyGrid, **kw) -> np.ndarray:
    p = StructureParams(**kw)
    lat = make_lattice(grid, p.roi_size)
    return classify(*roi_counts(grid, lat), p.roi_size, p.alpha, p.beta)


@pytest.mark.parametrize(
    "n_occ,n_free,expected",
    [
        (3, 0, 1),  # 3 >= 0.18 * 16 = 2.88
        (2, 14, 0),  # 2 < 2.88, C_f 14 >= C_u 0
        (2, 7, 0),  # C_f 7 >= C_u 7
        (2, 6, -1),  # C_f 6 < C_u 8
        (0, 8, 0),  # C_f 8 >= C_u 8 (beta = 1)
        (0, 7, -1),
        (0, 0, -1),  # all unknown
        (16, 0, 1),  # all occupied
    ],
)
def test_md_equation(n_occ, n_free, expected):
    assert md_of(one_roi(n_occ, n_free))[0, 0] == expected


def test_alpha_flips_an_occupied_roi():
    g = one_roi(3, 13)
    assert md_of(g, alpha=0.18)[0, 0] == 1  # 3 >= 2.88
    assert md_of(g, alpha=0.2)[0, 0] == 0  # 3 < 3.2, C_f 13 >= C_u 0


def test_beta_flips_a_free_roi():
    g = one_roi(0, 8)  # C_f = C_u = 8
    assert md_of(g, beta=1.0)[0, 0] == 0
    assert md_of(g, beta=1.01)[0, 0] == -1
    g6 = one_roi(0, 6)  # C_f 6, C_u 10
    assert md_of(g6, beta=0.6)[0, 0] == 0 and md_of(g6, beta=0.61)[0, 0] == -1


def test_n_changes_the_partition():
    # 4x4 grid: left half free, right half unknown, one wall cell at (0, 0)
    d = np.full((4, 4), U, np.int8)
    d[:, :2] = F
    d[0, 0] = W
    g = OccupancyGrid(d, 0.1)
    # n = 4: one ROI, C_o 1 < 2.88, C_f 7 < C_u 8 -> -1
    assert md_of(g, roi_size=4).tolist() == [[-1]]
    # n = 2: ROI (0,0) has C_o 1 >= 0.72 -> 1; (1,0) free 4 -> 0; right column unknown
    assert md_of(g, roi_size=2).tolist() == [[1, -1], [0, -1]]


def test_counts_and_boundary_rois():
    # 8x8, n=4: ROI(q=0,p=0) free+unknown -> boundary; ROI(0,1) has a wall cell
    d = np.full((8, 8), U, np.int8)
    d[0:4, 0:2] = F  # ROI (0,0): 8 free, 8 unknown
    d[0:4, 4:6] = F  # ROI (0,1): 8 free, 1 wall, 7 unknown
    d[3, 7] = W
    d[4:8, 0:4] = F  # ROI (1,0): all free -> not boundary (no unknown)
    g = OccupancyGrid(d, 0.1)
    co, cf, cu = roi_counts(g, make_lattice(g, 4))
    assert co.tolist() == [[0, 1], [0, 0]]
    assert cf.tolist() == [[8, 8], [16, 0]]
    assert cu.tolist() == [[8, 7], [0, 16]]
    assert boundary_mask(co, cf, cu).tolist() == [[True, False], [False, False]]


def test_partial_border_rois_are_padded_with_unknown():
    """A 6 x 6 grid with n = 4 has 2 x 2 ROIs; the missing cells count as unknown."""
    g = OccupancyGrid(np.zeros((6, 6), np.int8), 0.1)  # all free
    lat = make_lattice(g, 4)
    assert lat.shape == (2, 2)
    co, cf, cu = roi_counts(g, lat)
    assert cf.tolist() == [[16, 8], [8, 4]]
    assert cu.tolist() == [[0, 8], [8, 12]]
    md = classify(co, cf, cu, 4, 0.18, 1.0)
    assert md.tolist() == [[0, 0], [0, -1]]  # 4 free < 12 unknown in the corner ROI
    assert boundary_mask(co, cf, cu).tolist() == [[False, True], [True, True]]


def test_chebyshev_pose_mask():
    m = chebyshev_mask((10, 12), (5, 4), 3)  # centre p = 5, q = 4
    assert m.sum() == 49 and m[4, 5] and m[1, 2] and m[7, 8] and not m[0, 5] and not m[4, 9]
    assert chebyshev_mask((10, 12), (5, 4), 1).sum() == 9
    corner = chebyshev_mask((10, 12), (0, 0), 3)
    assert corner.sum() == 16  # clipped to 4 x 4
    assert chebyshev_mask((10, 12), (-10, -10), 3).sum() == 0


def test_pose_radius_in_the_structured_map():
    g = OccupancyGrid(np.zeros((80, 80), np.int8), 0.1)  # 20 x 20 ROIs
    sm = StructuredMap.from_grid(g, [4.1, 2.1, 0.0])  # cell (41, 21) -> ROI (10, 5)
    assert sm.robot_roi == (10, 5)
    assert sm.roi_mp.sum() == 49 and sm.roi_mp[5, 10] and sm.roi_mp[2, 13] and not sm.roi_mp[1, 10]
    sm1 = StructuredMap.from_grid(g, [4.1, 2.1, 0.0], StructureParams(pose_radius=1))
    assert sm1.roi_mp.sum() == 9
    # the tensor channel: scale 1, so identical to the ROI mask inside the canvas
    assert sm.mp.sum() == 49 and sm.mp[5, 10] == 1


@pytest.mark.parametrize("anchor,expected", [("corner", [1.8, -0.4]), ("centre", [2.0, -0.2])])
def test_boundary_point_coordinates(anchor, expected):
    # one boundary ROI at p = 2, q = 1 (n = 4, r = 0.1 -> 0.4 m ROIs), origin (1, -0.8)
    d = np.zeros((12, 16), np.int8)
    d[4:8, 8:12] = U
    d[4:6, 8:12] = F  # ROI (q=1, p=2): 8 free, 8 unknown
    g = OccupancyGrid(d, 0.1, np.array([1.0, -0.8, 0.0]))
    p = StructureParams(boundary_anchor=anchor, min_neighbours=1)
    sm = StructuredMap.from_grid(g, [1.1, -0.7, 0.0], p)
    assert sm.roi_boundary.sum() == 1 and sm.roi_boundary[1, 2]
    np.testing.assert_allclose(sm.candidates, [expected])
    np.testing.assert_allclose(sm.boundary_points, [expected])  # a single point is L


def test_all_unknown_and_all_occupied_maps_have_no_boundary():
    for value, md in ((U, -1), (W, 1)):
        g = OccupancyGrid(np.full((20, 24), value, np.int8), 0.1)
        sm = StructuredMap.from_grid(g, [1.0, 1.0, 0.0])
        assert np.all(sm.roi_md == md)
        assert len(sm.candidates) == 0 and sm.boundary_points.shape == (0, 2)
        assert np.all(sm.roi_mv == (md != -1))
