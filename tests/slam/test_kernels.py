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


def _reference_icp(src, target, init, lam_prior, cap_sigmas, *, gate, min_gate, decay, tol):
    """The ICP iterations written with numpy (the loop ``icp_2d`` ran before the kernel)."""
    from maslam.slam import pose2
    from maslam.slam.registration import cap_information

    pose = init.copy()
    h, sigma2, it, converged = np.eye(3) * 1e-9, 0.01**2, 0, False
    huber_k = max(0.5 * min_gate, 0.05)
    eye = np.eye(3) * 1e-9
    for it in range(1, 31):  # noqa: B007
        p = _kernels.transform(src, pose)
        d, idx = target.nearest(p, gate)
        h_it, g, n_ok, s2 = _kernels.icp_step(
            p, d, idx, pose, target.points, target.normals, target.linear, huber_k
        )
        if n_ok < 5:
            break
        h, sigma2 = h_it, s2
        dp = pose - init
        dp[2] = pose2.wrap_angle(dp[2])
        if cap_sigmas is None or not lam_prior.any():
            delta = -np.linalg.solve(h / sigma2 + lam_prior + eye, g / sigma2 + lam_prior @ dp)
        else:
            own = -np.linalg.solve(h + eye, g)
            cap = cap_information(h / sigma2, cap_sigmas)
            delta = np.linalg.solve(cap + lam_prior + eye, cap @ own - lam_prior @ dp)
        pose = np.array(
            [pose[0] + delta[0], pose[1] + delta[1], pose2.wrap_angle(pose[2] + delta[2])]
        )
        if np.hypot(delta[0], delta[1]) < tol and abs(delta[2]) < tol:
            if gate <= min_gate + 1e-9:
                converged = True
                break
            gate = max(min_gate, gate * 0.5)
        else:
            gate = max(min_gate, gate * decay)
    return pose, h, sigma2, it, converged


@pytest.mark.parametrize(
    ("prior", "cap"),
    [
        (None, None),
        ("odom", None),
        ("odom", (0.003, 0.003, 0.0015)),
        (None, (0.003, 0.003, 0.0015)),
    ],
)
def test_icp_loop_matches_the_numpy_iterations(prior, cap) -> None:
    rng = np.random.default_rng(7)
    world = _walls(rng)
    target = PointMap(world)
    truth = np.array([2.0, 1.5, 0.3])
    c, s = np.cos(truth[2]), np.sin(truth[2])
    src = (world[::2] - truth[:2]) @ np.array([[c, -s], [s, c]]) + rng.normal(0, 0.01, (300, 2))
    init = truth + np.array([0.12, -0.08, 0.04])
    lam = np.zeros((3, 3)) if prior is None else np.diag([1 / 0.05**2, 1 / 0.05**2, 1 / 0.02**2])
    x0, y0, nx, ny, start, order = target._grid
    got = _kernels.icp_loop(
        src, target.points, target.normals, target.linear, x0, y0, PointMap.GRID_CELL_M,
        nx, ny, start, order, init, lam, cap is not None,
        np.asarray(cap or (1.0, 1.0, 1.0), dtype=np.float64), 30, 1.0, 0.15, 0.6, 1e-4, 0.075,
    )  # fmt: skip
    ref = _reference_icp(src, target, init, lam, cap, gate=1.0, min_gate=0.15, decay=0.6, tol=1e-4)
    np.testing.assert_allclose(got[0], ref[0], rtol=0, atol=1e-12)  # pose
    np.testing.assert_allclose(got[1], ref[1], rtol=1e-10)  # normal matrix
    assert got[2:] == pytest.approx(ref[2:])  # sigma2, iterations, converged
    assert got[3] > 1  # it iterated
    if prior is None:  # with nothing pulling back, it finds the truth
        assert np.abs(got[0] - truth).max() < 0.02


def test_solve3_matches_numpy_and_flags_singular() -> None:
    rng = np.random.default_rng(2)
    for _ in range(20):
        a = rng.normal(size=(3, 3))
        b = rng.normal(size=3)
        x, ok = _kernels._solve3(a, b)
        assert ok
        np.testing.assert_allclose(x, np.linalg.solve(a, b), rtol=1e-9, atol=1e-12)
    _, ok = _kernels._solve3(np.zeros((3, 3)), np.ones(3))
    assert not ok


def test_cap_info_matches_cap_information() -> None:
    from maslam.slam.registration import cap_information

    rng = np.random.default_rng(5)
    sig = (0.003, 0.003, 0.0015)
    for scale in (1e2, 1e6, 1e9):
        a = rng.normal(size=(3, 3))
        info = (a @ a.T + np.diag([1.0, 1e-3, 0.5])) * scale
        got = _kernels.cap_info(info, np.asarray(sig), 1e-4)
        np.testing.assert_allclose(got, cap_information(info, sig), rtol=1e-9, atol=1e-9)
    bad = _kernels.cap_info(np.full((3, 3), np.nan), np.asarray(sig), 1e-4)
    np.testing.assert_allclose(bad, np.diag(1e-4 / np.square(sig)))
