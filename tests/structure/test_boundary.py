"""Density screening, the exclusion set Q, MeanShift and the direct frontier baseline."""

import numpy as np
import pytest

from maslam.slam.grid import OccupancyGrid
from maslam.structure import (
    StructuredMap,
    StructureParams,
    StructureState,
    direct_boundary_cells,
    direct_boundary_points,
    direct_boundary_sets,
    frontier_mask,
    frontier_points,
    process_boundary_points,
    screened_points,
)
from maslam.structure.meanshift import bin_seeds, estimate_bandwidth, mean_shift

U, F, W = -1, 0, 100


def line(x0: float, y0: float, k: int, step: float = 0.4) -> np.ndarray:
    return np.column_stack([x0 + step * np.arange(k), np.full(k, y0)])


def test_density_screening_counts_the_point_itself():
    pts = np.vstack([line(0, 0, 3), [[10.0, 10.0]]])  # 3 points 0.4 m apart + an isolated one
    s = process_boundary_points(pts, StructureParams(min_neighbours=3))
    assert s.neighbour_counts.tolist() == [3, 3, 3, 1]  # 0.8 m <= R = 1 m
    np.testing.assert_allclose(s.feasible, pts[:3])
    s4 = process_boundary_points(pts, StructureParams(min_neighbours=4))
    assert len(s4.feasible) == 0 and s4.points.shape == (0, 2)
    # R = 0.5 m: the end points see only 2 (themselves and the middle one)
    s5 = process_boundary_points(pts, StructureParams(feasibility_radius_m=0.5))
    assert s5.neighbour_counts.tolist() == [2, 3, 2, 1]
    np.testing.assert_allclose(s5.feasible, pts[1:2])
    np.testing.assert_allclose(s5.points, pts[1:2])  # a single feasible point is L


def test_no_candidates_gives_empty_sets():
    s = process_boundary_points(np.zeros((0, 2)))
    assert s.points.shape == (0, 2) and s.feasible.shape == (0, 2)


def test_two_clusters_give_two_representatives_from_lb():
    a, b = line(0, 0, 6), line(20, 5, 6)
    s = process_boundary_points(np.vstack([a, b]))
    assert len(s.centroids) == 2 and len(s.points) == 2
    # each representative is a member of L_b nearest to its centroid
    for u, m in zip(s.centroids, s.points, strict=True):
        d = np.linalg.norm(s.feasible - u, axis=1)
        np.testing.assert_allclose(m, s.feasible[np.argmin(d)])
    assert {round(float(m[0]) // 10) for m in s.points} == {0, 2}


def test_exclusion_set_removes_a_cluster_within_tolerance():
    a, b = line(0, 0, 6), line(20, 5, 6)
    state = StructureState(StructureParams(exclusion_radius_m=0.5))
    state.exclude(b + np.array([0.3, 0.2]))  # reported 0.36 m away from the true points
    s = process_boundary_points(np.vstack([a, b]), state=state)
    assert s.excluded.tolist() == [False] * 6 + [True] * 6
    assert len(s.points) == 1 and s.points[0][0] < 5
    state.exclude(a[0])  # Q persists and grows; a[1] is 0.4 m from it: also excluded
    s2 = process_boundary_points(np.vstack([a, b]), state=state)
    np.testing.assert_allclose(s2.feasible, a[2:])
    # a point just outside the tolerance is not excluded
    q = StructureState(StructureParams(exclusion_radius_m=0.5))
    q.exclude([0.0, 0.0])
    assert q.is_excluded([[0.5, 0.0], [0.51, 0.0]]).tolist() == [True, False]
    assert state.exclusion.points.shape == (7, 2)


def test_excluded_cluster_in_a_structured_map():
    d = np.zeros((40, 80), np.int8)
    d[:, 42:] = U  # free left, unknown right: the frontier crosses ROI column 10
    d[[0, -1], :40] = W
    d[:, 0] = W
    g = OccupancyGrid(d, 0.1)
    sm = StructuredMap.from_grid(g, [1.0, 2.0, 0.0])
    assert len(sm.boundary_points) >= 1
    state = StructureState()
    state.exclude(sm.candidates)
    sm2 = StructuredMap.from_grid(g, [1.0, 2.0, 0.0], state=state)
    assert len(sm2.candidates) == len(sm.candidates) and sm2.boundary_points.shape == (0, 2)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_meanshift_matches_sklearn(seed):
    from sklearn.cluster import MeanShift
    from sklearn.cluster import estimate_bandwidth as sk_bw

    rng = np.random.default_rng(seed)
    centres = rng.uniform(0, 30, (4, 2))
    x = np.vstack([c + rng.normal(0, 0.8, (120, 2)) for c in centres])
    bw = estimate_bandwidth(x, quantile=0.2, n_samples=200, seed=seed)
    assert bw == pytest.approx(sk_bw(x, quantile=0.2, n_samples=200, random_state=seed), rel=1e-9)
    for seeding in (True, False):
        ours = mean_shift(x, bw, bin_seeding=seeding)
        ref = MeanShift(bandwidth=np.float64(bw), bin_seeding=seeding).fit(x).cluster_centers_
        assert ours.shape == ref.shape
        np.testing.assert_allclose(ours, ref, atol=1e-9)


def test_bin_seeds_fall_back_to_points():
    x = np.array([[0.0, 0.0], [10.0, 10.0]])
    np.testing.assert_array_equal(bin_seeds(x, 1.0), x)  # every point in its own bin
    y = np.array([[0.0, 0.0], [0.1, 0.0], [5.0, 5.0]])
    np.testing.assert_allclose(bin_seeds(y, 1.0), [[0.0, 0.0], [5.0, 5.0]])


def test_sklearn_backend_gives_the_same_l():
    pts = np.vstack([line(0, 0, 8), line(15, 3, 8), line(3, 12, 5)])
    a = process_boundary_points(pts, StructureParams())
    b = process_boundary_points(pts, StructureParams(meanshift_backend="sklearn"))
    np.testing.assert_allclose(a.points, b.points)
    assert a.bandwidth == pytest.approx(b.bandwidth)


def test_frontier_cells_by_hand():
    d = np.array(
        [
            [W, W, W, W, W],
            [W, F, F, F, U],
            [W, F, F, F, U],
            [W, W, W, W, W],
        ],
        dtype=np.int8,
    )
    g = OccupancyGrid(d, 0.5, np.array([1.0, 2.0, 0.0]))
    m4 = frontier_mask(g, 4)
    assert np.argwhere(m4).tolist() == [[1, 3], [2, 3]]
    m8 = frontier_mask(g, 8)
    assert np.argwhere(m8).tolist() == [[1, 3], [2, 3]]
    d2 = d.copy()
    d2[0, 4] = U  # a diagonal-only unknown neighbour of (1, 3)... and of nothing else new
    d2[1, 4] = W
    g2 = OccupancyGrid(d2, 0.5, np.array([1.0, 2.0, 0.0]))
    assert np.argwhere(frontier_mask(g2, 4)).tolist() == [[2, 3]]
    assert np.argwhere(frontier_mask(g2, 8)).tolist() == [[1, 3], [2, 3]]
    np.testing.assert_allclose(frontier_points(g, 4), [[2.75, 2.75], [2.75, 3.25]])


def test_direct_baseline_finds_the_same_frontier():
    d = np.zeros((40, 80), np.int8)
    d[:, 42:] = U
    d[[0, -1], :42] = W
    d[:, 0] = W
    g = OccupancyGrid(d, 0.1)
    pts = direct_boundary_points(g, StructureParams(frontier_connectivity=4))
    assert len(pts) >= 1
    np.testing.assert_allclose(pts[:, 0], 4.15)  # centres of column 41
    sm = StructuredMap.from_grid(g, [1.0, 2.0, 0.0])
    assert len(sm.boundary_points) >= 1
    np.testing.assert_allclose(sm.boundary_points[:, 0], 4.2)  # ROI column 10 centre


def test_the_screening_alone_gives_the_sets_feasible_points():
    """``screened_points`` / ``direct_boundary_cells`` are steps 1-2 of the processing:
    the same ``L_b`` as the full sets, screening and Q included, without the MeanShift."""
    pts = np.vstack([line(0, 0, 5), line(0, 3, 2), [[10.0, 10.0]]])
    state = StructureState()
    state.exclude([0.0, 0.0])  # Q takes the first point of the long line (radius 0.5 m)
    got = screened_points(pts, StructureParams(), state)
    want = process_boundary_points(pts, StructureParams(), state).feasible
    np.testing.assert_array_equal(got, want)
    np.testing.assert_allclose(got, line(0.8, 0, 3))  # the short line and the loner fail
    assert screened_points(np.zeros((0, 2))).shape == (0, 2)
    d = np.zeros((40, 80), np.int8)
    d[:, 42:] = U
    d[[0, -1], :42] = W
    d[:, 0] = W
    g = OccupancyGrid(d, 0.1)
    cells = direct_boundary_cells(g, StructureParams(), state)
    np.testing.assert_array_equal(cells, direct_boundary_sets(g, StructureParams(), state).feasible)
    assert len(cells) > len(direct_boundary_points(g)) >= 1


def test_a_frontier_on_an_roi_edge_has_no_boundary_roi():
    """The paper's boundary ROI needs free and unknown cells in the same ROI."""
    d = np.zeros((40, 80), np.int8)
    d[:, 40:] = U  # the frontier runs exactly along the edge between ROI columns 9 and 10
    d[[0, -1], :40] = W
    d[:, 0] = W
    g = OccupancyGrid(d, 0.1)
    sm = StructuredMap.from_grid(g, [1.0, 2.0, 0.0])
    assert len(sm.candidates) == 0 and len(frontier_points(g)) == 38


def test_frontier_clusters_label_and_size_each_run_of_frontier_cells() -> None:
    from maslam.structure.boundary import frontier_clusters

    d = np.full((8, 10), 0, dtype=np.int8)
    d[[0, -1], :] = 100
    d[:, [0, -1]] = 100
    d[1:4, 8] = -1  # unknown strip on the east side: frontier cells in column 7
    d[6, 1:4] = -1  # unknown strip in the south-west: frontier cells in rows 5 and 6
    g = OccupancyGrid(d, 0.5, np.zeros(3))
    labels, sizes = frontier_clusters(g)
    assert labels.shape == d.shape and len(sizes) == 2
    east, south_west = labels[2, 7], labels[5, 2]
    assert {east, south_west} == {1, 2}  # two separate clusters
    np.testing.assert_array_equal(labels > 0, frontier_mask(g))
    for k in (1, 2):
        assert sizes[k - 1] == pytest.approx(float((labels == k).sum()) * 0.5)
    empty = OccupancyGrid(np.zeros((4, 4), dtype=np.int8) + 100, 0.5, np.zeros(3))
    assert len(frontier_clusters(empty)[1]) == 0


def test_enclosed_unknown_pockets_make_no_frontier():
    from maslam.structure.boundary import enclosed_unknown

    data = np.zeros((40, 60), dtype=np.int8)
    data[10:13, 5:55] = 100  # a thick wall ...
    data[11, 20:24] = -1  # ... with an unseen inside (4 cells = 0.04 m^2)
    data[12, 22] = -1  # one of its cells touches the free side
    data[25:40, 40:60] = -1  # a real unexplored region, open to the grid edge
    data[30:34, 5:9] = -1  # an enclosed unknown room of 16 cells = 0.16 m^2
    g = OccupancyGrid(data, 0.1)
    pocket = enclosed_unknown(g, 0.1)
    assert pocket[11, 20:24].all() and pocket[12, 22]
    assert not pocket[30:34, 5:9].any()  # 0.16 m^2 >= 0.1 m^2: kept
    assert not pocket[25:, 40:].any()  # touches the edge: kept
    plain = frontier_mask(g)
    screened = frontier_mask(g, min_unknown_m2=0.1)
    assert plain[13, 22] and not screened[13, 22]  # next to the wall pocket
    assert screened[30, 4] and screened[24, 45]  # the room and the open region
    assert not (screened & ~plain).any()  # screening only removes frontier cells
    big = frontier_mask(g, min_unknown_m2=0.2)  # now the 0.16 m^2 room is a pocket too
    assert not big[30, 4] and big[24, 45]


def test_the_direct_extraction_leaves_out_the_inside_of_walls():
    """``direct_min_unknown_m2`` (default 0.25 m^2, the frontier explorer's value): a
    fully seen room whose wall has an unseen inside gives the direct set no point, so an
    explorer falling back on it can stop; 0 brings the wall's inside back."""
    d = np.zeros((40, 60), np.int8)
    d[[0, 1, -2, -1], :] = W
    d[:, [0, 1, -2, -1]] = W
    d[0, 5:55] = U  # the north wall's outer face, unseen: open to the grid's edge
    d[[-2, -1], :] = W
    d[-3:, 10:40] = W  # a thick south wall ...
    d[-2, 12:30] = U  # ... with an unseen inside (19 cells with the next: 0.19 m^2)
    d[-3, 20] = U  # reaching its free face
    g = OccupancyGrid(d, 0.1)
    assert frontier_mask(g)[-4, 20]  # a frontier cell of the plain definition
    assert len(direct_boundary_points(g)) == 0
    assert len(direct_boundary_cells(g)) == 0
    old = StructureParams(direct_min_unknown_m2=0.0)
    assert len(direct_boundary_cells(g, old)) >= 3 and len(direct_boundary_points(g, old)) >= 1
    # a room not seen yet behind a door still counts, however small its door
    d2 = d.copy()
    d2[15:25, 58:] = U  # the east wall opens onto the unknown beyond the grid's edge
    d2[15:25, 55:58] = F
    g2 = OccupancyGrid(d2, 0.1)
    assert len(direct_boundary_points(g2)) >= 1
    with pytest.raises(ValueError):
        StructureParams(direct_min_unknown_m2=-1.0)
