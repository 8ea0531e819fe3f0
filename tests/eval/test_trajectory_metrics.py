import numpy as np
import pytest

from maslam.eval.errors import EvalError
from maslam.eval.trajectory_metrics import (
    Relations,
    align_se2,
    ate,
    match_times,
    read_relations,
    relation_errors,
    relation_summary,
)
from maslam.slam import pose2


def _traj(n=50, seed=0):
    rng = np.random.default_rng(seed)
    t = (np.arange(n) * 100_000_000 + 5_000_000_000).astype(np.int64)
    steps = np.column_stack([np.full(n, 0.2), np.zeros(n), rng.normal(0, 0.1, n)])
    p = [np.zeros(3)]
    for s in steps[1:]:
        p.append(pose2.compose(p[-1], s))
    return t, np.asarray(p)


def test_ate_is_invariant_to_a_rigid_transform_and_sees_noise():
    t, p = _traj()
    moved = pose2.compose(np.array([3.0, -2.0, 1.1]), p)
    assert ate(t, moved, t, p)["rmse_m"] < 1e-9
    noisy = moved.copy()
    noisy[10, 0] += 1.0
    r = ate(t, noisy, t, p)
    assert 0.05 < r["rmse_m"] < 0.2 and r["max_m"] > 0.8 and r["n"] == 50


def test_unaligned_ate_sees_a_trajectory_turned_about_its_start():
    t, p = _traj()
    turn = np.radians(5.0)
    turned = pose2.compose(np.array([0.0, 0.0, turn]), p)  # right shape, turned at the start
    aligned = ate(t, turned, t, p)
    assert aligned["rmse_m"] < 1e-9 and aligned["yaw_max_rad"] < 1e-9
    raw = ate(t, turned, t, p, align=False)
    # each pose is off by 2 r sin(turn / 2), r its distance from the start
    r = np.hypot(p[:, 0], p[:, 1])
    assert raw["max_m"] == pytest.approx(2 * r.max() * np.sin(turn / 2))
    assert raw["yaw_max_rad"] == pytest.approx(turn) and raw["yaw_rmse_rad"] == pytest.approx(turn)
    # unaligned, the truth itself scores zero, and a wrapped heading is no error
    same = p.copy()
    same[:, 2] += 2 * np.pi
    assert ate(t, same, t, p, align=False)["max_m"] == 0.0
    assert ate(t, same, t, p, align=False)["yaw_max_rad"] < 1e-9


def test_align_recovers_the_transform():
    _, p = _traj()
    tr = np.array([1.0, 2.0, -0.7])
    q = pose2.compose(tr, p)
    assert np.allclose(align_se2(p[:, :2], q[:, :2]), tr, atol=1e-9)


def test_relation_errors_zero_for_truth_and_match_tolerance():
    t, p = _traj()
    idx = np.array([[0, 5], [3, 40], [10, 11]])
    rel = Relations(t[idx], pose2.between(p[idx[:, 0]], p[idx[:, 1]]))
    tr, rot = relation_errors(t, p, rel)
    assert len(tr) == 3 and tr.max() < 1e-9 and rot.max() < 1e-9
    # a relation whose time is 5 ms off is dropped at 1 ms tolerance, kept at 10 ms
    rel.times_ns[0, 1] += 5_000_000
    assert len(relation_errors(t, p, rel)[0]) == 2
    assert len(relation_errors(t, p, rel, tol_ns=10_000_000)[0]) == 3
    # a wrong estimate shows up as error
    q = p.copy()
    q[40:, 1] += 0.3
    tr, _ = relation_errors(t, q, rel)
    s = relation_summary(tr, np.zeros_like(tr))
    assert s["n"] == 2 and s["trans_mean_m"] == pytest.approx(0.15, abs=1e-9)


def test_read_relations_and_errors(tmp_path):
    f = tmp_path / "r.relations"
    f.write_text("10.5 11.25 0.1 0.2 0 0 0 0.3\n")
    r = read_relations(f)
    assert r.times_ns.tolist() == [[10_500_000_000, 11_250_000_000]]
    assert np.allclose(r.poses, [[0.1, 0.2, 0.3]])
    f.write_text("1 2 3\n")
    with pytest.raises(EvalError, match=r"r\.relations:1"):
        read_relations(f)
    with pytest.raises(EvalError):
        relation_summary(np.zeros(0), np.zeros(0))
    t, p = _traj(5)
    with pytest.raises(EvalError, match="match"):
        ate(t, p, t + 10**9, p)


def test_match_times():
    t = np.array([0, 100, 200])
    assert match_times(np.array([1, 99, 150, 500]), t, 10).tolist() == [0, 1, -1, -1]
