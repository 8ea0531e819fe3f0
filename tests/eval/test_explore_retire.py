"""Fast mode retires a target on the way once its boundary has been seen, as physics does."""

import numpy as np

from maslam.decision.explorer import Decision, unknown_near
from maslam.eval.explore import ExplorationRun
from maslam.sim.generator import generate_office
from maslam.sim.robot import PathResult
from maslam.slam.grid import OccupancyGrid

RES = 0.05


def _room(unknown_east: bool) -> OccupancyGrid:
    """A 6 x 3 m free room walled in; its east metre unknown when ``unknown_east``."""
    data = np.full((round(3.2 / RES), round(6.2 / RES)), 100, dtype=np.int8)
    data[2:-2, 2:-2] = 0
    if unknown_east:
        data[2:-2, -round(1.0 / RES) - 2 : -2] = -1
    return OccupancyGrid(data, RES, np.zeros(3))


def test_unknown_near_sees_the_window_and_off_map_points():
    grid = _room(unknown_east=True)
    assert unknown_near(grid, np.array([4.8, 1.6]), 1.0)  # 0.3 m from the unknown strip
    assert not unknown_near(grid, np.array([2.0, 1.6]), 1.0)
    assert unknown_near(grid, np.array([2.0, 1.6]), 3.5)  # a wider window reaches it
    assert unknown_near(grid, np.array([50.0, 1.0]), 1.0)  # off the map


class _Slam:
    """A map that becomes fully known once the robot has driven ``known_after_m``."""

    def __init__(self, robot: "_Robot", known_after_m: float) -> None:
        self.robot, self.known_after_m = robot, known_after_m
        self.before, self.after = _room(True), _room(False)

    def grid(self) -> OccupancyGrid:
        return self.after if self.robot.distance_m >= self.known_after_m else self.before


class _Robot:
    """Drives path parts exactly (no scans) and counts how far it went."""

    collisions = 0

    def __init__(self) -> None:
        self.time_ns = 0
        self.distance_m = 0.0
        self.pose = np.array([1.0, 1.6, 0.0])
        self.parts_taken = 0

    def odometry_pose(self):
        return self.pose.copy()

    def ground_truth_pose(self):
        return self.pose.copy()

    def follow_path_in_parts(self, path, part_m, *, scan_at_start=True):
        from maslam.sim.robot import split_polyline

        pts = np.vstack([self.pose[:2], np.asarray(path)])
        for part in split_polyline(pts, part_m):
            d = float(np.hypot(*np.diff(part, axis=0).T).sum())
            self.pose[:2] = part[-1]
            self.distance_m += d
            self.time_ns += round(d / 0.5 * 1e9)
            self.parts_taken += 1
            yield PathResult([], np.zeros((0, 3)), np.zeros((0, 3)), d, d / 0.5, True)


class _OneTarget:
    """Goes for one target east, next to the unknown strip, then stops."""

    name = "one-target"
    robot_radius_m = 0.25

    def __init__(self) -> None:
        self.reached: list = []
        self.asked = 0

    def reset(self, seed=None):
        pass

    def decide(self, grid, pose, context):
        self.asked += 1
        return Decision(target=np.array([4.8, 1.6])) if self.asked == 1 else None

    def report_unreachable(self, target):
        pass

    def report_reached(self, target):
        self.reached.append(np.asarray(target).copy())


def _fast_run(robot: "_Robot", slam: object, explorer: object = None, **kwargs: object):
    """A fast-mode :class:`ExplorationRun` of ``explorer`` (default :class:`_OneTarget`)
    in a small office, ``robot`` and ``slam`` stand-ins, its SLAM pose at the robot's."""
    run = ExplorationRun(
        generate_office(1, target_area_m2=40, flavour="rooms"),
        _OneTarget() if explorer is None else explorer,
        robot,
        slam,
        mode="fast",
        **kwargs,
    )
    run._est_scan = robot.pose.copy()
    run._odom_scan = robot.pose.copy()
    return run


def _run(known_after_m: float, slam: type = _Slam, **kwargs: object):
    """One fast-mode run of :class:`_OneTarget` on ``slam``'s map (``kwargs`` go to
    :class:`ExplorationRun`)."""
    robot = _Robot()
    explorer = _OneTarget()
    run = _fast_run(
        robot,
        slam(robot, known_after_m),
        explorer,
        planner="grid",
        squeeze_m=0.0,
        fast_check_every_m=0.5,
        **kwargs,
    )
    run._run_fast()
    return run, robot, explorer


def test_fast_mode_retires_a_target_whose_boundary_was_seen():
    run, robot, explorer = _run(known_after_m=1.0)
    assert run.record.outcomes == {"target_explored": 1}
    assert robot.distance_m == 1.0  # stopped after the part that revealed it
    assert len(explorer.reached) == 1 and run.record.natural_stop


def test_fast_mode_drives_on_while_the_boundary_is_unseen():
    run, robot, explorer = _run(known_after_m=1e9)
    assert run.record.outcomes == {"arrived": 1}
    assert robot.distance_m > 3.5  # the whole way, about 3.8 m
    assert len(explorer.reached) == 1


def test_blocking_scan_points_are_planned_around_for_a_while():
    """Scan points that blocked a path are marked occupied in the planning grid (not in
    the map the explorer sees) until they are ``blocker_memory_s`` old."""
    robot = _Robot()
    run = _fast_run(robot, _Slam(robot, 1e9), planner="grid", blocker_memory_s=10.0)
    grid = _room(unknown_east=False)
    assert run._planning_grid(grid) is grid  # nothing remembered
    wall = np.array([[3.0, y] for y in np.arange(1.0, 2.2, 0.05)])  # across the middle
    run._remember_blockers(wall)
    pg = run._planning_grid(grid)
    ij = grid.world_to_cell(wall)
    assert (pg.data[ij[:, 1], ij[:, 0]] == 100).all()
    assert (grid.data[ij[:, 1], ij[:, 0]] == 0).all()  # the map itself is untouched
    # a plan across the room now has to go round the ends of the remembered wall
    target, path = run._decide_and_plan()
    seg = np.hypot(*np.diff(path, axis=0).T).sum()
    assert seg > np.hypot(*(target - robot.pose[:2])) + 0.3
    robot.time_ns = round(11e9)  # 11 s later: forgotten
    assert run._planning_grid(grid) is grid


def test_follower_blocking_points_are_the_scan_points_near_the_path_ahead():
    from maslam.planning import Follower, Limits, smooth
    from maslam.planning.follower import polyline_blockers

    path = np.array([[0.0, 0.0], [3.0, 0.0]])
    f = Follower(smooth(path, Limits(v_max=0.45)), blocked_clearance_m=0.2)
    scan = np.array([[1.0, 0.1], [1.0, 0.5], [2.5, -0.15], [-0.3, 0.0]])
    got = f.blocking_points(scan)
    np.testing.assert_allclose(got, [[1.0, 0.1]])  # within 1.5 m ahead and 0.2 m beside
    np.testing.assert_allclose(polyline_blockers(path, 0.0, scan, 0.2), [[1.0, 0.1]])
    np.testing.assert_allclose(polyline_blockers(path, 1.2, scan, 0.2), [[2.5, -0.15]])


def test_remembered_blockers_never_shut_the_robot_in():
    """Blocking points all round the robot: the plan is made without them."""
    robot = _Robot()
    run = _fast_run(robot, _Slam(robot, 1e9), planner="grid")
    ring = robot.pose[:2] + 0.4 * np.column_stack(
        [np.cos(np.linspace(0, 2 * np.pi, 80)), np.sin(np.linspace(0, 2 * np.pi, 80))]
    )
    run._remember_blockers(ring)
    assert run._planning_grid(run.slam.grid()) is not run.slam.grid()
    got = run._decide_and_plan()
    assert got is not None and run.record.unreachable == 0
    target, path = got
    np.testing.assert_allclose(path[-1], target, atol=0.1)


class _SliverSlam(_Slam):
    """After ``known_after_m`` only a sliver of the unknown strip is left, within 1 m of
    the target: its surroundings still hold unknown cells, but it shows almost nothing."""

    def __init__(self, robot: "_Robot", known_after_m: float) -> None:
        super().__init__(robot, known_after_m)
        data = _room(False).data.copy()
        data[round(1.5 / RES) : round(1.7 / RES), round(5.5 / RES) : round(5.6 / RES)] = -1
        self.after = OccupancyGrid(data, RES, np.zeros(3))


def test_a_target_whose_view_was_seen_is_retired_with_the_view_fraction():
    assert unknown_near(_SliverSlam(_Robot(), 0.0).grid(), np.array([4.8, 1.6]), 1.0)
    run, robot, _ = _run(1.0, _SliverSlam, retire_view_fraction=0.3)
    assert run._target_view0_m2 > 1.0  # the strip, seen from the target
    assert run.record.outcomes == {"target_explored": 1} and robot.distance_m == 1.0
    # off: the sliver keeps the target to the end
    run, robot, _ = _run(1.0, _SliverSlam, retire_view_fraction=0.0)
    assert run.record.outcomes == {"arrived": 1} and robot.distance_m > 3.5


def test_a_target_chosen_for_a_small_view_keeps_only_the_1m_test():
    """``retire_view_min_m2``: a target whose view was below it when chosen is not
    retired by its view (a remnant); one whose view was at least that still is."""
    run, _, _ = _run(1.0, _SliverSlam, retire_view_fraction=0.3)
    view0 = run._target_view0_m2
    run, robot, _ = _run(1.0, _SliverSlam, retire_view_fraction=0.3, retire_view_min_m2=view0 + 0.1)
    assert run._target_view0_m2 == view0
    assert run.record.outcomes == {"arrived": 1} and robot.distance_m > 3.5
    run, robot, _ = _run(1.0, _SliverSlam, retire_view_fraction=0.3, retire_view_min_m2=view0 - 0.1)
    assert run.record.outcomes == {"target_explored": 1} and robot.distance_m == 1.0
    # the 1 m test still retires a small-view target once nothing is left near it
    run, robot, _ = _run(1.0, _Slam, retire_view_fraction=0.3, retire_view_min_m2=1e6)
    assert run.record.outcomes == {"target_explored": 1} and robot.distance_m == 1.0


def test_targets_are_retired_by_their_view_by_default():
    """Since session 48 the loop and the config both default to a fraction of 0.3."""
    import inspect

    from maslam.eval.config import MaslamConfig

    run, robot, _ = _run(1.0, _SliverSlam)  # no fraction given: the default's
    assert run.retire_view_fraction == 0.3
    assert run.record.outcomes == {"target_explored": 1} and robot.distance_m == 1.0
    default = inspect.signature(ExplorationRun).parameters["retire_view_fraction"].default
    assert MaslamConfig().eval.explore_retire_view_fraction == default == 0.3


def test_retire_view_fraction_is_checked():
    import pytest

    from maslam.eval.errors import EvalError

    robot = _Robot()
    with pytest.raises(EvalError, match="retire_view_fraction"):
        _fast_run(robot, _Slam(robot, 1.0), retire_view_fraction=1.0)
    with pytest.raises(EvalError, match="retire_view_min_m2"):
        _fast_run(robot, _Slam(robot, 1.0), retire_view_min_m2=-1.0)


class _TurningRobot(_Robot):
    """A :class:`_Robot` that also turns in place (no scans), logging each turn (rad)."""

    def __init__(self) -> None:
        super().__init__()
        self.turns: list[float] = []

    def turn(self, angle_rad: float):
        self.turns.append(float(angle_rad))
        self.pose[2] = float(np.angle(np.exp(1j * (self.pose[2] + angle_rad))))
        self.time_ns += round(abs(angle_rad) * 1e9)
        return PathResult([], np.zeros((0, 3)), np.zeros((0, 3)), 0.0, abs(angle_rad), True)


class _WestUnknownSlam:
    """A walled room whose west two metres stay unknown, whatever the robot does."""

    def __init__(self, robot: "_Robot", known_after_m: float) -> None:
        data = _room(False).data.copy()
        data[2:-2, 2 : round(2.0 / RES)] = -1
        self.map = OccupancyGrid(data, RES, np.zeros(3))

    def grid(self) -> OccupancyGrid:
        return self.map


def _arrive(look_around_m2: float) -> tuple[ExplorationRun, _TurningRobot]:
    """The robot at (4.5, 1.6), facing east, arrives: the run's arrival step."""
    robot = _TurningRobot()
    robot.pose[:] = [4.5, 1.6, 0.0]
    run = _fast_run(robot, _WestUnknownSlam(robot, 0.0), look_around_m2=look_around_m2)
    run.explorer_reached(np.array([4.8, 1.6]))
    return run, robot


def test_on_arrival_the_robot_looks_round_to_the_unknown_behind_it():
    run, robot = _arrive(2.0)
    # the unknown lies behind: it turns round once (150 or 180 degrees: both fields of
    # view hold the whole strip) and then stays, as the map (unchanged here) shows no
    # heading better than the one it faces
    assert len(robot.turns) == 1 and abs(robot.turns[0]) >= np.deg2rad(150) - 1e-9
    assert np.cos(robot.pose[2]) < -0.8  # facing west
    assert run.record.look_arounds == 1
    # the unknown west strip is 2 m x 2.8 m: a threshold above what the view holds keeps it still
    run, robot = _arrive(50.0)
    assert robot.turns == [] and run.record.look_arounds == 0
    run, robot = _arrive(0.0)  # off
    assert robot.turns == [] and run.record.look_arounds == 0


def test_look_around_threshold_is_checked():
    import pytest

    from maslam.eval.errors import EvalError

    with pytest.raises(EvalError, match="look_around_m2"):
        _arrive(-1.0)


class _HeldTarget(_OneTarget):
    """:class:`_OneTarget`, its target held (``Decision.hold``), looking round with its
    own threshold on arrival."""

    def __init__(self, look_around_m2: float | None = None) -> None:
        super().__init__()
        self.look_around_m2 = look_around_m2

    def decide(self, grid, pose, context):
        self.asked += 1
        if self.asked > 1:
            return None
        return Decision(target=np.array([4.8, 1.6]), hold=True, look_around_m2=self.look_around_m2)


def test_a_held_target_is_driven_to_even_when_its_boundary_was_seen():
    robot = _Robot()
    explorer = _HeldTarget()
    run = _fast_run(
        robot, _Slam(robot, 1.0), explorer, planner="grid", squeeze_m=0.0, fast_check_every_m=0.5
    )
    run._run_fast()
    # the map is fully known after 1 m, which retires an ordinary target (above)
    assert run.record.outcomes == {"arrived": 1}
    assert robot.distance_m > 3.5 and len(explorer.reached) == 1


def test_a_decision_can_set_its_own_look_round_threshold():
    robot = _TurningRobot()
    robot.pose[:] = [4.5, 1.6, 0.0]
    run = _fast_run(robot, _WestUnknownSlam(robot, 0.0), _HeldTarget(2.0), planner="grid")
    assert run.look_around_m2 == 0.0  # the run's own setting: off
    assert run._decide_and_plan() is not None
    run.explorer_reached(np.array([4.8, 1.6]))
    assert run.record.look_arounds == 1 and len(robot.turns) == 1  # the decision's 2 m^2


class _StuckRobot(_Robot):
    """Cannot move: every path part ends at once, not completed."""

    def follow_path_in_parts(self, path, part_m, *, scan_at_start=True):
        yield PathResult([], np.zeros((0, 3)), np.zeros((0, 3)), 0.0, 0.0, False)

    def back_off(self):
        return PathResult([], np.zeros((0, 3)), np.zeros((0, 3)), 0.0, 0.0, True)


def test_a_natural_stop_after_an_abandoned_target_says_so():
    """The one target is planned but the robot cannot move towards it: it is given up,
    counted as abandoned (not as unreachable: a plan was found), and the natural stop
    that follows names it, so a run that gave up its way on does not read as done."""
    robot = _StuckRobot()
    run = _fast_run(robot, _Slam(robot, 1e9), planner="grid")
    run._run_fast()
    run._set_stop_reason()
    record = run.record
    assert record.natural_stop and record.unreachable == 0
    assert record.abandoned == 1
    assert record.stop_reason == "natural stop (0 targets unreachable, 1 abandoned on the way)"


def test_a_plain_natural_stop_names_nothing_given_up():
    robot = _Robot()
    run = _fast_run(robot, _Slam(robot, 0.5), planner="grid")
    run._run_fast()
    run._set_stop_reason()
    record = run.record
    assert record.natural_stop and record.abandoned == 0 and record.unreachable == 0
    assert record.stop_reason == "natural stop"
