"""The demonstrator: the feasible point of L nearest by path, and its action."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from _decision_grids import half_known_grid

from maslam.decision.actions import action_to_world
from maslam.decision.config import DecisionConfig
from maslam.decision.env import ExploreEnv
from maslam.decision.errors import DecisionError
from maslam.decision.explorer import make_explorer
from maslam.decision.teacher import (
    NearestBoundaryExplorer,
    demonstration_action,
    nearest_boundary_point,
)
from maslam.planning.costmap import Costmap
from maslam.slam.grid import OccupancyGrid
from maslam.structure.state import ExclusionSet
from maslam.structure.structured_map import StructuredMap


def _walled_grid() -> OccupancyGrid:
    """10 m x 6 m at 0.1 m, known free, a wall at x = 3 m for y < 5 m (a gap above) and
    two unknown pockets: one just behind the wall, one in the robot's own room."""
    d = np.zeros((60, 100), dtype=np.int8)
    d[[0, -1], :] = 100
    d[:, [0, -1]] = 100
    d[:50, 30] = 100
    d[5:15, 35:45] = -1  # behind the wall: x 3.5-4.5 m, y 0.5-1.5 m
    d[40:46, 10:20] = -1  # in the room: x 1-2 m, y 4-4.6 m
    return OccupancyGrid(d, 0.1, np.array([0.0, 0.0, 0.0]))


ROBOT = np.array([1.5, 1.0, 0.0])
BEHIND_WALL = np.array([3.6, 1.0])  # 2.1 m straight, ~10 m by path
IN_ROOM = np.array([1.5, 3.95])  # 2.95 m straight and by path


def test_picks_the_point_nearest_by_path_not_by_straight_line() -> None:
    g = _walled_grid()
    cm = Costmap.from_grid(g, robot_radius_m=0.25, margin_m=0.0)
    pts = np.array([BEHIND_WALL, IN_ROOM])
    got = nearest_boundary_point(pts, g, ROBOT, None, cm)
    assert got is not None
    k, goal = got
    assert k == 1
    assert np.linalg.norm(goal - IN_ROOM) <= 1.0 + 1e-9
    assert cm.traversable[tuple(g.world_to_cell(goal[None])[0][::-1])]


def test_skips_excluded_points_and_returns_none_without_any() -> None:
    g = _walled_grid()
    cm = Costmap.from_grid(g, robot_radius_m=0.25, margin_m=0.0)
    pts = np.array([BEHIND_WALL, IN_ROOM])
    q = ExclusionSet()
    q.exclude(IN_ROOM)
    got = nearest_boundary_point(pts, g, ROBOT, q, cm)
    assert got is not None and got[0] == 0
    q.exclude(BEHIND_WALL)
    assert nearest_boundary_point(pts, g, ROBOT, q, cm) is None
    assert nearest_boundary_point(np.zeros((0, 2)), g, ROBOT, None, cm) is None


def test_a_point_at_the_robot_is_skipped_while_others_exist() -> None:
    g = _walled_grid()
    cm = Costmap.from_grid(g, robot_radius_m=0.25, margin_m=0.0)
    pts = np.array([ROBOT[:2] + np.array([0.1, 0.0]), IN_ROOM])
    assert nearest_boundary_point(pts, g, ROBOT, None, cm)[0] == 1
    assert nearest_boundary_point(pts[:1], g, ROBOT, None, cm)[0] == 0


@pytest.mark.parametrize("frame_name", ["map", "robot"])
def test_demonstration_action_inverts_action_to_world(frame_name: str) -> None:
    g = half_known_grid(50)
    frame = StructuredMap.from_grid(g, np.array([2.0, 2.0, 0.0])).frame
    pose = np.array([2.0, 2.0, 0.3])
    for p in ([5.2, 1.0], [3.0, 3.5], [7.5, 2.0]):
        a = demonstration_action(np.array(p), frame, pose, action_frame=frame_name, radius_m=10.0)
        assert a.dtype == np.float32 and np.all(np.abs(a) <= 1.0)
        back = action_to_world(a, frame, pose, action_frame=frame_name, radius_m=10.0)
        np.testing.assert_allclose(back, p, atol=1e-4)


def test_env_demonstration_is_the_point_the_aou_then_takes() -> None:
    cfg = DecisionConfig(generated_worlds=2, generated_area_m2=120.0, env1_probability=0.0)
    env = ExploreEnv(cfg)
    env.reset(seed=5)
    for _ in range(4):
        a = env.demonstration()
        if a is None:
            break
        pose = env.robot.ground_truth_pose()
        cm = Costmap.from_grid(env.grid, robot_radius_m=cfg.robot_radius_m, margin_m=cfg.margin_m)
        k, _goal = nearest_boundary_point(env.sm.boundary_points, env.grid, pose, env.state, cm)
        want = env.sm.boundary_points[k].copy()
        _obs, _r, terminated, truncated, info = env.step(a)
        assert np.linalg.norm(info["target"] - want) < 1e-3
        if terminated or truncated:
            break


def _differs_from_nearest(demonstrator: str, score: Any, *, seed: int, steps: int) -> int:
    """Drive a small training env with ``demonstrator``: every choice must be the one
    ``nearest_boundary_point`` makes with ``score(grid, points)``'s arguments; returns how
    many choices differ from the nearest point by path alone."""
    cfg = DecisionConfig(
        generated_worlds=2,
        generated_area_m2=120.0,
        env1_probability=0.0,
        demonstrator=demonstrator,
        boundary_repair_m=0.0,  # choices among L's own points only (no stand-ins)
    )
    env = ExploreEnv(cfg)
    env.reset(seed=seed)
    differs = 0
    for _ in range(steps):
        got = env.demonstrated_point()
        if got is None:
            break
        pts, pose = env.sm.boundary_points, env.robot.ground_truth_pose()
        cm = Costmap.from_grid(env.grid, robot_radius_m=cfg.robot_radius_m, margin_m=cfg.margin_m)
        k, _ = nearest_boundary_point(pts, env.grid, pose, env.state, cm, **score(env.grid, pts))
        np.testing.assert_allclose(got, pts[k])
        near, _ = nearest_boundary_point(pts, env.grid, pose, env.state, cm)
        differs += near != k
        *_, terminated, truncated, _ = env.step(env.demonstration())
        if terminated or truncated:
            break
    return differs


def test_env_boundary_score_demonstrator_follows_the_explorers_rule() -> None:
    from maslam.decision.teacher import BoundaryScoreExplorer

    differs = _differs_from_nearest(
        "boundary-score", BoundaryScoreExplorer.score_arguments, seed=5, steps=10
    )
    assert differs >= 1  # the score chose otherwise than the path cost alone


def test_registered_explorer_heads_for_the_frontier_and_stops_when_done(
    half_known: OccupancyGrid, box_grid: OccupancyGrid
) -> None:
    ex = make_explorer("nearest-boundary")
    assert isinstance(ex, NearestBoundaryExplorer)
    ex.reset()
    d = ex.decide(half_known, np.array([2.0, 2.0, 0.0]))
    assert d is not None
    assert 4.0 <= d.look_at[0] <= 6.0  # L sits on the known/unknown edge at x = 5 m
    assert np.linalg.norm(d.target - d.look_at) <= 1.0 + 1e-9
    ex.reset()
    assert ex.decide(box_grid, np.array([2.0, 0.0, 0.0])) is None


def test_demonstration_action_rejects_an_unknown_frame() -> None:
    frame = StructuredMap.from_grid(half_known_grid(50), np.array([2.0, 2.0, 0.0])).frame
    with pytest.raises(DecisionError, match="unknown action frame 'ego'"):
        demonstration_action(np.array([3.0, 1.0]), frame, np.zeros(3), action_frame="ego")


def test_boundary_score_trades_path_cost_for_frontier_size() -> None:
    from maslam.decision.teacher import BoundaryScoreExplorer, frontier_size_near

    d = _walled_grid().data.copy()
    d[5:35, 35:65] = -1  # the pocket behind the wall grows to 3 m x 3 m
    g = OccupancyGrid(d, 0.1, np.array([0.0, 0.0, 0.0]))
    cm = Costmap.from_grid(g, robot_radius_m=0.25, margin_m=0.0)
    pts = np.array([BEHIND_WALL, IN_ROOM, [8.0, 5.0]])
    size = frontier_size_near(g, pts)
    assert size[0] > 2.5 * size[1] > 0 and size[2] == 0.0  # nothing near the third
    near = nearest_boundary_point(pts[:2], g, ROBOT, None, cm)
    assert near is not None and near[0] == 1  # by path alone: the room's pocket
    scored = nearest_boundary_point(
        pts[:2], g, ROBOT, None, cm, gain_m=size[:2], potential_scale=1.0, gain_scale=1.0
    )
    assert scored is not None and scored[0] == 0  # the big frontier is worth the detour
    assert isinstance(make_explorer("boundary-score"), BoundaryScoreExplorer)


def test_visible_unknown_area_counts_what_a_lidar_would_see_and_walls_block_it() -> None:
    from maslam.decision.teacher import visible_unknown_m2

    g = half_known_grid(50)  # x >= 5 m unknown, 4 m high
    pts = np.array([[4.5, 2.0], [1.0, 2.0], [4.5, 2.0]])
    got = visible_unknown_m2(g, pts, range_m=3.0, rays=180)
    # from x = 4.5 m the unknown beyond x = 5 m within 3 m: the disc part right of the
    # edge, inside the 4 m tall grid (about 8.4 m^2); from x = 1 m nothing is in range
    assert 6.0 < got[0] < 10.0
    assert got[1] == 0.0
    assert got[2] == got[0]
    d = g.data.copy()
    d[:, 48] = 100  # a wall between the robot's side and the unknown
    blocked = visible_unknown_m2(OccupancyGrid(d, 0.1, g.origin), pts[:1], range_m=3.0)
    assert blocked[0] == 0.0
    assert visible_unknown_m2(g, np.zeros((0, 2))).shape == (0,)


def test_boundary_gain_trades_path_cost_for_visible_unknown_area() -> None:
    from maslam.decision.teacher import BoundaryGainExplorer, visible_unknown_m2

    d = _walled_grid().data.copy()
    d[5:35, 35:65] = -1  # the pocket behind the wall: 3 m x 3 m
    g = OccupancyGrid(d, 0.1, np.array([0.0, 0.0, 0.0]))
    cm = Costmap.from_grid(g, robot_radius_m=0.25, margin_m=0.0)
    pts = np.array([BEHIND_WALL, IN_ROOM])
    near = nearest_boundary_point(pts, g, ROBOT, None, cm)
    assert near is not None and near[0] == 1  # by path alone: the room's small pocket
    args = BoundaryGainExplorer.score_arguments(g, gain_scale=1.0)
    scored = nearest_boundary_point(pts, g, ROBOT, None, cm, **args)
    assert scored is not None and scored[0] == 0  # 9 m^2 of view beat 0.6 m^2 and ~7 m
    view = visible_unknown_m2(g, pts)
    assert view[0] > 5 * view[1] > 0
    small = BoundaryGainExplorer.score_arguments(g, gain_scale=0.01)
    assert nearest_boundary_point(pts, g, ROBOT, None, cm, **small)[0] == 1
    assert isinstance(make_explorer("boundary-gain"), BoundaryGainExplorer)


def test_env_boundary_gain_demonstrator_follows_the_explorers_rule() -> None:
    from maslam.decision.teacher import BoundaryGainExplorer

    # seed 1: a start where the view changes 3 of the first 8 choices
    differs = _differs_from_nearest(
        "boundary-gain", lambda g, _: BoundaryGainExplorer.score_arguments(g), seed=1, steps=8
    )
    assert differs >= 1  # the view chose otherwise than the path cost alone


def test_aou_refinement_takes_the_better_viewpoint_near_the_aou_point() -> None:
    from maslam.decision.masl import MaSlamExplorer
    from maslam.decision.teacher import visible_unknown_m2
    from maslam.structure.state import StructureState

    d = half_known_grid(50).data.copy()  # known free x < 5 m, unknown beyond, 4 m tall
    d[0:15, 52:54] = 100  # a wall just beyond the edge hides the unknown from low points
    g = OccupancyGrid(d, 0.1, np.array([0.0, 0.0, 0.0]))
    pose = np.array([2.0, 0.7, 0.0])
    low, high = np.array([4.8, 0.7]), np.array([4.8, 3.0])
    view = visible_unknown_m2(g, np.array([low, high]))
    assert view[1] > view[0] + 10.0
    cm = Costmap.from_grid(g, robot_radius_m=0.25, margin_m=0.0)
    from maslam.decision.aou import reachable_mask

    reach = reachable_mask(cm, pose)
    boundary = np.array([low, high])

    class Fixed:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.zeros(2, dtype=np.float32), state

    state = StructureState(None)
    wide = MaSlamExplorer(model=Fixed(), action_frame="robot", aou_refine_m=3.0)
    got = wide._refine(low, boundary, g, pose, state, cm, reach)
    np.testing.assert_allclose(got, high)
    assert wide.refined == 1
    narrow = MaSlamExplorer(model=Fixed(), action_frame="robot", aou_refine_m=1.0)
    np.testing.assert_allclose(narrow._refine(low, boundary, g, pose, state, cm, reach), low)
    assert narrow.refined == 0
    with pytest.raises(DecisionError, match="aou_refine_m"):
        MaSlamExplorer(model=Fixed(), action_frame="robot", aou_refine_m=-1.0)
