"""The waypoint-level gymnasium environment: checkers, spaces, reward, determinism."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from maslam.decision.env import ENV_ID, ExploreEnv
from maslam.decision.errors import DecisionError
from maslam.sim.worlds import World, make_world
from maslam.slam.grid import OccupancyGrid


@pytest.fixture(scope="module")
def long_hall() -> World:
    """A 24 m x 4 m walled hall at 0.1 m; the robot starts near the west end facing east,
    so its 8 m lidar leaves the east part unknown after the first look-around."""
    d = np.zeros((40, 240), dtype=np.int8)
    d[[0, -1], :] = 100
    d[:, [0, -1]] = 100
    grid = OccupancyGrid(d, 0.1, np.array([0.0, 0.0, 0.0]))
    return make_world("hall", grid, start=[1.0, 2.0, 0.0])


def test_gymnasium_env_checker() -> None:
    from gymnasium.utils.env_checker import check_env

    env = ExploreEnv(generated_worlds=2, generated_area_m2=120.0, episode_length=5)
    check_env(env, skip_render_check=True)


# The map channels are float32 in [-1, 1] by design (the custom extractor reads them as
# they are); sb3's checker warns that such a 3-D Box is not a uint8 image.
@pytest.mark.filterwarnings("ignore:It seems that your observation")
@pytest.mark.filterwarnings("ignore:The minimal resolution for an image")
def test_sb3_env_checker() -> None:
    from stable_baselines3.common.env_checker import check_env

    env = ExploreEnv(generated_worlds=2, generated_area_m2=120.0, episode_length=5)
    check_env(env, warn=True)


def test_registered_id_and_spaces() -> None:
    env = gym.make(ENV_ID, generated_worlds=1, generated_area_m2=100.0, episode_length=3)
    obs, _ = env.reset(seed=0)
    assert obs["map"].shape == (3, 32, 64) and obs["map"].dtype == np.float32
    assert obs["prev_action"].tolist() == [0.0, 0.0]
    assert 0.0 < float(obs["completeness"][0]) < 1.0
    assert env.action_space.shape == (2,)
    env.close()


def test_reward_is_coverage_gain_minus_waypoint_distance(long_hall: World) -> None:
    env = ExploreEnv(worlds=[long_hall], coverage_scale=0.02)
    obs, info = env.reset(seed=3)
    c0 = info["coverage"]
    # aim at the far east end: unknown space, so the AOU snaps to a boundary point
    obs, r, _, _, info = env.step(np.array([0.9, -0.5], dtype=np.float32))
    assert info["aou_fired"] and info["aou_reason"] in ("unknown", "outside")
    assert info["plan_reason"] == "ok"
    target = info["target"]
    # the boundary point lies east of the start, at the frontier of the first view
    assert target[0] > 5.0
    dist = float(np.hypot(target[0] - 1.0, target[1] - 2.0))
    area = long_hall.explorable_area_m2
    gain = (info["coverage"] - c0) * area
    assert gain > 5.0  # driving to the frontier uncovers several m^2
    # DeltaC counted in 0.1 m cells (0.01 m^2): mu = 0.02 per cell = 2.0 per m^2
    assert r == pytest.approx(2.0 * gain - dist, abs=1e-6)
    assert r > 0  # a frontier step uncovers more cells than it costs metres
    assert info["distance_m"] == pytest.approx(dist)
    np.testing.assert_allclose(obs["prev_action"], [0.9, -0.5])
    assert float(obs["completeness"][0]) > c0

    # the same step with DeltaC in m^2 (the unit 1 m^2): the metres dominate
    env2 = ExploreEnv(worlds=[long_hall], coverage_unit_m2=1.0)
    env2.reset(seed=3)
    _, r2, *_ = env2.step(np.array([0.9, -0.5], dtype=np.float32))
    assert r2 == pytest.approx(0.02 * gain - dist, rel=1e-6)
    assert r2 < 0


def test_follow_checks_retire_a_target_seen_on_the_way(long_hall: World) -> None:
    """Driving east along the hall, the lidar sees the boundary point's surroundings
    before the robot gets there: the step ends early, facing the target."""
    steps = {}
    for checks in (True, False):
        env = ExploreEnv(worlds=[long_hall], follow_checks=checks)
        env.reset(seed=3)
        _, _, _, _, info = env.step(np.array([0.9, -0.5], dtype=np.float32))
        steps[checks] = (info, env.robot.ground_truth_pose())
    (on, pose_on), (off, pose_off) = steps[True], steps[False]
    np.testing.assert_allclose(on["target"], off["target"])
    # without the checks the robot drives to the approach point, 1 m before the target
    assert np.hypot(*(pose_off[:2] - off["goal"])) < 0.1
    # with them it stops once nothing within 1 m of the target is unknown
    assert on["path_length_m"] < off["path_length_m"] - 0.5
    assert np.hypot(*(pose_on[:2] - on["goal"])) > 0.5
    assert on["replans"] == 0
    d = on["target"] - pose_on[:2]
    assert abs(np.arctan2(d[1], d[0]) - pose_on[2]) < 0.35 + 1e-9


def test_follow_checks_squeeze_a_robot_out_of_a_room_with_a_narrow_door() -> None:
    """Room A (1.8 m wide) opens into room B through a 0.8 m door that the mapper's
    thick door jambs narrow: too narrow for the planning footprint (0.25 m + 0.05 m
    margin) seen from room A, wide enough for the robot (0.25 m)."""
    res = 0.1
    d = np.full((round(4.2 / res), round(12.0 / res)), 0, dtype=np.int8)
    d[[0, 1, -2, -1], :] = 100
    d[:, [0, 1, -2, -1]] = 100
    wall = slice(round(1.8 / res), round(1.9 / res))
    d[:, wall] = 100
    mid, half = d.shape[0] // 2, 4
    d[mid - half : mid + half, wall] = 0
    world = make_world("narrow-door", OccupancyGrid(d, res, np.zeros(3)), start=[0.9, 2.1, 0.0])
    # the squeeze is what this test is about: a stand-in for room B's infeasible points
    # (decision.boundary_repair_m, on by default) would take the robot to the door's
    # near side without it
    for checks, moved in ((True, True), (False, False)):
        env = ExploreEnv(worlds=[world], follow_checks=checks, boundary_repair_m=0.0)
        env.reset(seed=0)
        _, _, term, _, info = env.step(np.array([0.8, 0.0], dtype=np.float32))
        assert info["squeezed"] is moved
        assert (info["target"] is not None) is moved
        if moved:  # through the door, into room B
            assert info["path_length_m"] > 1.0 and env.robot.ground_truth_pose()[0] > 1.9
        else:
            assert term
    # the demonstrator sees the door as the step does: with the checks it names a point
    # of room B (the squeezed footprint's candidates), without them none
    for checks in (True, False):
        env = ExploreEnv(
            worlds=[world],
            follow_checks=checks,
            demonstrator="boundary-gain",
            boundary_repair_m=0.0,
        )
        env.reset(seed=0)
        point = env.demonstrated_point()
        assert (point is not None) is checks
        if checks:
            assert point[0] > 1.9 and len(env.candidates()) >= 1
            _, _, _, _, info = env.step(env.action_for(point))
            # squeezed towards it: into the doorway (x 1.8-1.9 m) from x = 0.9 m
            assert info["squeezed"] and info["target"] is not None
            assert info["path_length_m"] > 0.5 and env.robot.ground_truth_pose()[0] > 1.7
    # without the checks but with stand-ins (the default, no end-game), the step snaps to
    # the demonstrator's stand-in as well: a frontier cell of room B whose approach cell
    # is on room A's side of the door
    env = ExploreEnv(worlds=[world], follow_checks=False, demonstrator="boundary-gain")
    env.reset(seed=0)
    assert env.cfg.boundary_repair_m > 0 and env.cfg.endgame_min_view_m2 == 0
    point = env.demonstrated_point()
    assert point is not None and point[0] > 1.9 and env.candidates().direct.all()
    _, _, term, _, info = env.step(env.action_for(point))
    assert not term and np.allclose(info["target"], point) and not info["squeezed"]
    assert 1.0 < env.robot.ground_truth_pose()[0] < 1.8


def test_episode_ends_at_the_decision_limit_or_when_L_is_empty(long_hall: World) -> None:
    env = ExploreEnv(worlds=[long_hall], episode_length=2)
    env.reset(seed=0)
    *_, term, trunc, _ = env.step(np.array([-0.9, -0.9], dtype=np.float32))
    assert not term and not trunc
    *_, term, trunc, _ = env.step(np.array([-0.9, -0.9], dtype=np.float32))
    assert term or trunc
    # with many decisions, the hall is finished and L runs empty
    env = ExploreEnv(worlds=[long_hall], episode_length=40)
    env.reset(seed=0)
    for _ in range(40):
        *_, term, trunc, info = env.step(np.array([0.9, -0.5], dtype=np.float32))
        if term or trunc:
            break
    assert term  # natural stop: L empty, or no feasible point of L left
    assert len(env.sm.boundary_points) == 0 or info["target"] is None
    assert info["coverage"] > 0.9
    # with a completeness target, the episode ends as soon as it is reached
    done_at = 0.5
    env = ExploreEnv(worlds=[long_hall], episode_length=40, episode_done_completeness=done_at)
    env.reset(seed=0)
    covs = []
    for _ in range(40):
        *_, term, trunc, info = env.step(np.array([0.9, -0.5], dtype=np.float32))
        covs.append(info["coverage"])
        if term or trunc:
            break
    assert term and not trunc
    assert covs[-1] >= done_at and all(c < done_at for c in covs[:-1])
    assert len(env.sm.boundary_points) > 0  # ended by the target, not by L running out


def test_end_game_goes_on_while_the_full_resolution_L_has_a_feasible_point() -> None:
    """L's density screening drops small remnants, so L can run empty while the
    full-resolution L still has feasible points; with the end-game on, the episode goes
    on with those (as the run loop's explorers do) instead of ending. Generated corridors
    office 7007, start seed 1: before session 28 this episode ended at 27 % after 11
    decisions."""
    from maslam.sim.generator import generate_office

    world = generate_office(7007, target_area_m2=460.0, flavour="corridors")
    env = ExploreEnv(
        worlds=[world],
        demonstrator="boundary-gain",
        endgame_min_view_m2=2.0,
        episode_done_completeness=0.93,
        episode_length=300,
        boundary_repair_m=0.0,  # the episode of session 28, before stand-ins were on
    )
    env.reset(seed=1)
    went_on = 0
    term = trunc = False
    while not (term or trunc):
        point = env.demonstrated_point()
        assert point is not None  # the demonstrator stops only where the episode does
        *_, term, trunc, _ = env.step(env.action_for(point))
        if not term and len(env.sm.boundary_points) == 0:
            went_on += 1
            assert len(env.candidates()) > 0
    assert went_on >= 1  # the case this test is about did occur
    assert term and env.completeness >= 0.93


def test_same_seed_same_episode() -> None:
    def run(seed: int) -> list[float]:
        env = ExploreEnv(generated_worlds=3, generated_area_m2=100.0, episode_length=4)
        env.action_space.seed(seed)
        _, info = env.reset(seed=seed)
        out = [info["coverage"]]
        for _ in range(4):
            _, r, term, trunc, _ = env.step(env.action_space.sample())
            out.append(r)
            if term or trunc:
                break
        return out

    a, b = run(7), run(7)
    assert a == b
    assert run(7) != run(8)


def test_bad_config() -> None:
    with pytest.raises(DecisionError, match="empty list"):
        ExploreEnv(worlds=[])
    with pytest.raises(DecisionError, match="before reset"):
        ExploreEnv().step(np.zeros(2, dtype=np.float32))


def test_aou_off_sends_the_raw_target_and_penalises_failure(long_hall: World) -> None:
    env = ExploreEnv(worlds=[long_hall], aou=False, unreachable_penalty=1.0)
    env.reset(seed=3)
    _, r, _, _, info = env.step(np.array([0.9, -0.5], dtype=np.float32))
    assert info["aou_reason"] == "off" and not info["aou_fired"]
    np.testing.assert_allclose(info["target"], info["raw_target"])
    # the raw target (x = 24.3 m) lies past the known part and the grid: not driven to
    assert info["unreachable"] and info["path_length_m"] == 0.0
    assert r == pytest.approx(-info["distance_m"] - 1.0)
    assert bool(env.state.is_excluded(info["target"])[0])
    assert env.aou.fired == 0 and env.aou.calls == 1


def test_robot_frame_zero_action_goes_to_the_nearest_boundary_point(long_hall: World) -> None:
    env = ExploreEnv(worlds=[long_hall], action_frame="robot", action_radius_m=10.0)
    env.reset(seed=3)
    start = env.robot.ground_truth_pose()[:2].copy()
    boundary = env.sm.boundary_points.copy()
    _, _, _, _, info = env.step(np.zeros(2, dtype=np.float32))
    np.testing.assert_allclose(info["raw_target"], start)  # the zero action: the robot
    assert info["aou_fired"] and info["aou_reason"] in ("free", "unknown")
    d = np.hypot(*(boundary - start).T)
    np.testing.assert_allclose(info["target"], boundary[int(np.argmin(d))])


def test_robot_window_observation_follows_the_robot(long_hall: World) -> None:
    env = ExploreEnv(
        worlds=[long_hall], action_frame="robot", observation_window="robot", window_scale=2
    )
    whole = ExploreEnv(worlds=[long_hall], action_frame="robot")
    obs, _ = env.reset(seed=3)
    obs_whole, _ = whole.reset(seed=3)
    moved = 0.0
    for _ in range(3):
        pose = env.robot.ground_truth_pose()
        assert env.sm.frame.scale == 2
        g_r, f_r = env.sm.frame.world_to_cell(pose[:2])
        assert abs(g_r - 32) <= 1 and abs(f_r - 16) <= 1 and obs["map"][2, f_r, g_r] == 1
        # the same map drawn in another frame: not the whole-map observation
        assert not np.array_equal(obs["map"], obs_whole["map"])
        obs, _, term, trunc, info = env.step(np.array([0.5, 0.0], dtype=np.float32))
        obs_whole, *_ = whole.step(np.array([0.5, 0.0], dtype=np.float32))
        moved += info["path_length_m"]
        if term or trunc:
            break
    assert moved > 1.0  # the robot did move, and the window moved with it


def test_warmup_starts_episodes_in_half_explored_maps() -> None:
    from maslam.decision.config import DecisionConfig
    from maslam.decision.env import ExploreEnv

    cfg = DecisionConfig(
        generated_worlds=2, generated_area_m2=120.0, env1_probability=0.0, warmup_decisions=6
    )
    plain = ExploreEnv(cfg.model_copy(update={"warmup_decisions": 0}))
    warm = ExploreEnv(cfg)
    seen = 0
    for seed in range(6):
        _, i0 = plain.reset(seed=seed)
        o1, i1 = warm.reset(seed=seed)
        assert i0["world"] == i1["world"]  # same world and start; the warm-up comes after
        assert warm.steps == 0 and warm.path_length_m == 0.0
        np.testing.assert_array_equal(o1["prev_action"], 0.0)
        assert 0 <= warm.warmup_steps <= 6
        if warm.warmup_steps > 0:
            seen += 1
            assert i1["coverage"] > i0["coverage"]
            np.testing.assert_allclose(warm.last_waypoint, warm.robot.ground_truth_pose()[:2])
        else:
            assert i1["coverage"] == i0["coverage"]
    assert seen >= 3
    # repeatable for a seed
    a, _ = warm.reset(seed=4)
    b, _ = warm.reset(seed=4)
    np.testing.assert_array_equal(a["map"], b["map"])


def test_look_around_turns_on_arrival_and_costs_time_not_length() -> None:
    """A step's look round (``look_around_m2``) turns the robot in place at the end of
    the step while the map shows more unknown area in another heading: same path, more
    robot time, and the turns counted."""
    got = {}
    for look in (0.0, 0.5):
        env = ExploreEnv(generated_worlds=2, generated_area_m2=120.0, look_around_m2=look)
        env.reset(seed=4)
        info = env.step(np.array([0.0, 0.0], dtype=np.float32))[4]
        got[look] = (info, env.time_s)
    (off, t_off), (on, t_on) = got[0.0], got[0.5]
    assert "look_arounds" not in off and on["look_arounds"] >= 1
    assert on["path_length_m"] == pytest.approx(off["path_length_m"])
    assert t_on > t_off
