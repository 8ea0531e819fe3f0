import numpy as np
import pytest
from planning_helpers import clutter_grid, random_free_points

from maslam.planning import Costmap, Limits, PlanningError, plan, smooth
from maslam.planning.trajectory import speed_change_distance

TOL = 1e-6


def check_limits(tr, lim):
    assert tr.v.max() <= lim.v_max + TOL
    assert tr.v.min() >= -TOL
    assert np.abs(tr.a).max() <= lim.a_max + TOL
    assert np.abs(tr.j).max() <= lim.j_max + 1e-3
    # the arrays agree with finite differences of themselves (no hidden jumps)
    dv = np.diff(tr.v) / np.diff(tr.t)
    assert np.abs(dv).max() <= lim.a_max + 1e-3
    ds = np.diff(tr.s) / np.diff(tr.t)
    assert ds.max() <= lim.v_max + 1e-3 and ds.min() >= -1e-6


def test_straight_line_reaches_v_max_and_stops():
    lim = Limits()
    tr = smooth(np.array([[0.0, 0.0], [10.0, 0.0]]), lim)
    check_limits(tr, lim)
    assert tr.v.max() == pytest.approx(lim.v_max, abs=1e-6)
    assert tr.v[0] == 0.0 and tr.v[-1] == pytest.approx(0.0, abs=1e-6)
    assert tr.s[-1] == pytest.approx(10.0, abs=1e-6)
    assert np.allclose(tr.xy[-1], (10.0, 0.0), atol=1e-6)
    # nearly time-optimal: cruise most of the way
    assert tr.duration < 10.0 / lim.v_max + 2.0


def test_corners_slow_down_with_the_turn_angle():
    lim = Limits()
    path = np.array([[0, 0], [4, 0], [4, 4], [0.5, 0.5], [0.5, 6]], dtype=float)
    tr = smooth(path, lim)
    check_limits(tr, lim)

    def v_at(p):
        k = int(np.argmin(np.linalg.norm(tr.xy - p, axis=1)))
        return tr.v[k]

    v90 = v_at(np.array([4.0, 0.0]))  # 90 deg turn
    v135 = v_at(np.array([4.0, 4.0]))  # 135 deg turn
    assert v135 < v90 < lim.v_max
    assert v90 <= lim.w_max * lim.corner_radius_m / (np.pi / 2) + 0.02


def test_short_segments_and_tight_limits_stay_feasible():
    rng = np.random.default_rng(0)
    for lim in (Limits(), Limits(v_max=0.3, a_max=0.2, j_max=0.5), Limits(a_max=2.0, j_max=20)):
        path = np.cumsum(rng.uniform(-0.2, 0.2, size=(40, 2)), axis=0)
        tr = smooth(path, lim)
        check_limits(tr, lim)
        assert tr.s[-1] == pytest.approx(tr.length_m, abs=1e-6)


def test_planned_paths_respect_limits_at_every_sample():
    cm = Costmap.from_grid(clutter_grid(4))
    pts = random_free_points(cm, 10, seed=9)
    lim = Limits()
    n = 0
    for a, b in zip(pts[::2], pts[1::2], strict=True):
        r = plan(cm, a, b)
        if r.ok:
            tr = smooth(r.path, lim)
            check_limits(tr, lim)
            xy, yaw, v = tr.sample(tr.duration / 2)
            assert xy.shape == (2,) and 0 <= v <= lim.v_max + TOL and np.isfinite(yaw)
            n += 1
    assert n >= 3


def test_sample_matches_arrays_and_clamps():
    tr = smooth(np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]]))
    k = len(tr.t) // 3
    xy, _yaw, v = tr.sample(tr.t[k])
    assert np.allclose(xy, tr.xy[k]) and v == pytest.approx(tr.v[k])
    assert np.allclose(tr.sample(-1.0)[0], (0, 0))
    assert np.allclose(tr.sample(1e9)[0], (2, 2))


def test_speed_change_distance_is_symmetric_and_grows():
    a, j = 0.5, 2.0
    assert speed_change_distance(0.1, 0.4, a, j) == pytest.approx(
        speed_change_distance(0.4, 0.1, a, j)
    )
    assert speed_change_distance(0.0, 0.45, a, j) > speed_change_distance(0.0, 0.2, a, j)


def test_bad_inputs():
    with pytest.raises(PlanningError, match="path"):
        smooth(np.zeros((3, 3)))
    with pytest.raises(PlanningError, match="a_max"):
        Limits(a_max=0.0)


def test_points_at_s_matches_point_at_s_with_clamping() -> None:
    t = smooth(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [1.0, 1.0], [3.0, 2.0]]))
    ss = np.linspace(-1.0, t.length_m + 1.0, 57)
    loop = np.array([t.point_at_s(s)[0] for s in ss])
    np.testing.assert_allclose(t.points_at_s(ss), loop, atol=1e-12)
    np.testing.assert_allclose(t.points_at_s([-5.0]), [[0.0, 0.0]])
    np.testing.assert_allclose(t.points_at_s([99.0]), [[3.0, 2.0]])
