import numpy as np
import pytest
from planning_helpers import clutter_grid, corridor_grid, door_grid, drive

from maslam.planning import Costmap, Follower, Limits, PlanningError, plan, smooth
from maslam.slam.grid import OccupancyGrid


def make(grid, start, goal, **kw):
    cm = Costmap.from_grid(grid)
    r = plan(cm, start, goal, planner="grid")
    assert r.ok, r.reason
    tr = smooth(r.path, Limits())
    return cm, tr, Follower(tr, **kw)


def test_corridor_arrives_fast_and_within_limits():
    g = corridor_grid()
    _, _tr, f = make(g, (0.5, 0.6), (9.5, 0.6))
    poses, cmds, status = drive(f, g, (0.5, 0.6, 0.0))
    assert status == "arrived"
    assert np.linalg.norm(poses[-1, :2] - (9.5, 0.6)) <= 0.15
    v = np.array([c[1] for c in cmds])
    assert v.max() <= 0.45 + 1e-9
    assert np.abs(np.diff(v)).max() <= 0.5 * 0.1 + 1e-9  # a_max * dt
    # mostly at full speed: the straight 9 m take little more than 9 / 0.45 s
    assert cmds[-1][0] < 9.0 / 0.45 + 6.0
    assert np.abs(poses[:, 1] - 0.6).max() < 0.05


@pytest.mark.parametrize("seed", [1, 4])
def test_cluttered_path_keeps_clear_of_obstacles(seed):
    g = clutter_grid(seed)
    cm = Costmap.from_grid(g)
    jj, ii = np.nonzero(cm.traversable & (cm.labels == cm.labels[np.nonzero(cm.traversable)][0]))
    rng = np.random.default_rng(seed)
    ends = g.cell_to_world(np.column_stack([ii, jj])[rng.integers(len(ii), size=2)])
    r = plan(cm, ends[0], ends[1])
    assert r.ok
    f = Follower(smooth(r.path))
    d = ends[1] - ends[0]
    poses, _, status = drive(f, g, (*ends[0], np.arctan2(*(r.path[1] - r.path[0])[::-1])))
    assert status == "arrived", status
    # the robot's centre never comes closer to an occupied cell than its radius
    cells = g.world_to_cell(poses[:, :2])
    clearance = cm.clearance_m[cells[:, 1], cells[:, 0]]
    assert clearance.min() >= 0.25, clearance.min()
    assert np.isfinite(d).all()


def test_door_turns_and_arrives():
    g = door_grid(0.8)
    _, _, f = make(g, (0.5, 3.0), (6.5, 5.0))
    _poses, cmds, status = drive(f, g, (0.5, 3.0, np.pi))  # facing away at the start
    assert status == "arrived"
    assert any(abs(c[2]) > 0.5 and c[1] < 0.05 for c in cmds)  # turned in place first


def test_blocked_path_asks_for_replan_from_scan_and_grid():
    g = corridor_grid()
    _, _, f = make(g, (0.5, 0.6), (9.5, 0.6))

    def box_scan(pose):  # an obstacle appears 5 m down the corridor
        return np.array([[5.0, 0.6], [5.0, 0.5], [5.0, 0.7]])

    poses, _, status = drive(f, g, (0.5, 0.6, 0.0), obstacle_fn=box_scan)
    assert status == "blocked_replan"
    assert 5.0 - 1.5 - 0.3 <= poses[-1, 0] < 5.0 - 0.2
    g2 = g.copy()
    g2.data[5:7, 60] = 100
    _, _, f2 = make(g, (0.5, 0.6), (9.5, 0.6))
    _, _, status2 = drive(f2, g2, (0.5, 0.6, 0.0))
    assert status2 == "blocked_replan"
    _, _, f3 = make(g, (0.5, 0.6), (9.5, 0.6))
    assert drive(f3, g, (0.5, 0.6, 0.0))[2] == "arrived"  # no obstacle: no false alarm


def test_stuck_robot_recovers_then_fails():
    g = corridor_grid()
    _, _, f = make(g, (0.5, 0.6), (9.5, 0.6), stuck_timeout_s=2.0, max_recoveries=2)
    pose = np.array([2.0, 0.6, 0.0])  # the robot never moves (wheels slipping)
    statuses = []
    for k in range(400):
        cmd = f.step(pose, 0.1 * k)
        statuses.append(cmd.status)
        if cmd.status == "failed":
            break
    assert "stuck_recovering" in statuses
    assert statuses[-1] == "failed"
    assert statuses.index("stuck_recovering") >= 15  # only after ~2 s without progress


def test_timeout_and_deviation():
    g = corridor_grid()
    _, _, f = make(g, (0.5, 0.6), (9.5, 0.6), timeout_s=3.0, stuck_timeout_s=100.0)
    for k in range(50):
        cmd = f.step((0.5 + 0.001 * k, 0.6, 0.0), 0.1 * k)
    assert cmd.status == "timeout" and cmd.v == 0.0
    _, _, f2 = make(g, (0.5, 0.6), (9.5, 0.6))
    assert f2.step((5.0, 3.0, 0.0), 0.0).status == "failed"


def test_bad_parameters():
    tr = smooth(np.array([[0.0, 0.0], [1.0, 0.0]]))
    with pytest.raises(PlanningError, match="lookahead_m"):
        Follower(tr, lookahead_m=0.0)
    with pytest.raises(PlanningError, match="pose"):
        Follower(tr).step((0.0, 0.0), 0.0)
    assert OccupancyGrid  # imported for type use in helpers


def test_a_shorter_lookahead_cuts_the_door_corner_less():
    """The tight-spot setting: below 0.3 m the lookahead is no longer floored at 0.3 m,
    and the robot stays closer to a path that turns into a door."""
    g = door_grid(0.8)
    cm = Costmap.from_grid(g)
    r = plan(cm, (0.5, 3.0), (6.5, 5.0), planner="grid")
    assert r.ok
    tr = smooth(r.path, Limits(v_max=0.25))
    worst = {}
    for la in (0.35, 0.2):
        f = Follower(tr, lookahead_m=la, v_max=0.25)
        poses, _, status = drive(f, g, (0.5, 3.0, 0.0))
        assert status == "arrived"
        dense = np.vstack([tr.point_at_s(s)[0] for s in np.linspace(0, tr.length_m, 400)])
        d = np.min(np.hypot(*(poses[:, None, :2] - dense[None]).transpose(2, 0, 1)), axis=1)
        worst[la] = d.max()
    assert worst[0.2] < 0.8 * worst[0.35], worst  # measured 2.4 cm against 3.6 cm


def test_polyline_blocked_checks_the_stretch_ahead_only():
    from maslam.planning.follower import polyline_blocked

    path = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]])
    wall = np.array([[2.0, 1.0], [np.inf, np.inf]])  # a point on the second leg
    # 1.2 m along: the point is 0.8 + 1.0 = 1.8 m of path ahead, past the 1.5 m checked
    assert not polyline_blocked(path, 1.2, wall, 0.2)
    # 1.5 m along: 1.5 m ahead, inside the checked stretch
    assert polyline_blocked(path, 1.5, wall, 0.2)
    # beside the path by more than the clearance
    assert not polyline_blocked(path, 1.5, wall + np.array([0.3, 0.0]), 0.2)
    # under the robot (within the skipped first 0.2 m): not a blockage
    assert not polyline_blocked(path, 3.0, wall, 0.15)
    assert polyline_blocked(path, 2.9, wall, 0.15)
    # nothing left to drive
    assert not polyline_blocked(path, 3.9, np.array([[2.0, 2.0]]), 0.2)


def test_body_check_turns_towards_the_path_then_drives_past_the_jamb():
    """The path is clear (the jamb is 0.37 m from it), but the robot, 0.15 m off the path
    and facing along it, would touch the jamb within 0.1 m: with ``body_radius_m`` it
    turns in place towards the path instead (no forward speed), and once it faces the
    path the jamb is out of reach and it drives; off, it drives at once."""
    tr = smooth(np.array([[0.0, 0.0], [5.0, 0.0]]), Limits())
    pose = np.array([1.0, 0.15, 0.0])
    jamb, behind = [1.15, 0.37], [0.95, 0.33]
    scan = np.array([jamb, behind])
    on = Follower(tr, body_radius_m=0.25, body_check_m=0.1)
    cmd = on.step(pose, 0.0, None, scan)
    assert cmd.status == "following" and cmd.v == 0.0 and cmd.w < 0.0  # right, to the path
    assert on.body_turns == 1
    t = 0.0
    for _ in range(50):  # integrate the in-place turn until the follower drives
        t += 0.1
        pose[2] += cmd.w * 0.1
        cmd = on.step(pose, t, None, scan)
        if cmd.v > 0:
            break
    assert cmd.status == "following" and cmd.v > 0.0 and pose[2] < -0.1
    assert not len(on.body_blockers(pose, scan))
    off = Follower(tr)
    cmd = off.step(np.array([1.0, 0.15, 0.0]), 0.0, None, scan)
    assert cmd.status == "following" and cmd.v > 0


def test_body_check_stops_when_facing_the_path_does_not_clear_the_body():
    """Facing the path already, with a point within the footprint 0.1 m ahead: stop and
    ask for a re-plan, naming that point; a point behind the robot does not count."""
    tr = smooth(np.array([[0.0, 0.0], [5.0, 0.0]]), Limits())
    pose = (1.0, 0.02, 0.0)
    post, behind = [1.2, 0.2], [0.9, 0.1]
    on = Follower(tr, body_radius_m=0.25, body_check_m=0.1)
    cmd = on.step(pose, 0.0, None, np.array([post, behind]))
    assert cmd.status == "blocked_replan" and cmd.v == 0.0 and on.body_turns == 0
    np.testing.assert_allclose(on.blocking_points(np.array([post, behind])), [post])
    assert Follower(tr, body_radius_m=0.25).step(pose, 0.0, None, np.array([behind])).v > 0
    assert Follower(tr).step(pose, 0.0, None, np.array([post])).v > 0  # the path is clear
    with pytest.raises(PlanningError, match="body_radius_m"):
        Follower(tr, body_radius_m=0.0)
    with pytest.raises(PlanningError, match="body_align_rad"):
        Follower(tr, body_radius_m=0.2, body_align_rad=-0.1)


def test_nearest_occupied_is_the_distance_to_the_nearest_wall_cell_centre():
    from maslam.planning.follower import nearest_occupied_m

    data = np.zeros((40, 40), dtype=np.int8)
    data[20, 30] = 100  # one wall cell, centre (1.525, 1.025) m at 0.05 m cells
    data[5, 5] = -1  # unknown cells are not walls
    g = OccupancyGrid(data, 0.05, np.zeros(3))
    centre = g.cell_to_world([[30, 20]])[0]
    here = centre - np.array([0.2, 0.1])
    assert nearest_occupied_m(g, here, 0.5) == pytest.approx(np.hypot(0.2, 0.1))
    assert nearest_occupied_m(g, here, 0.1) == pytest.approx(0.1)  # nothing within r_max
    assert nearest_occupied_m(g, g.cell_to_world([[5, 5]])[0], 0.3) == pytest.approx(0.3)
    assert nearest_occupied_m(g, [-5.0, -5.0], 0.3) == pytest.approx(0.3)  # off the grid
