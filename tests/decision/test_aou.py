"""The Action Optimization Unit: snapping onto L, keeping good targets, the off switch."""

from __future__ import annotations

import numpy as np
import pytest

from maslam.decision.aou import ActionOptimizationUnit, optimize_action
from maslam.decision.errors import DecisionError
from maslam.slam.grid import OccupancyGrid
from maslam.structure.state import StructureState

L = np.array([[5.0, 1.0], [5.0, 3.0]])


def test_unknown_target_snaps_to_nearest_boundary_point(half_known: OccupancyGrid) -> None:
    res = optimize_action([8.0, 2.9], L, half_known)
    assert res.snapped and res.reason == "unknown"
    np.testing.assert_allclose(res.target, [5.0, 3.0])
    res = optimize_action([8.0, 0.5], L, half_known)
    np.testing.assert_allclose(res.target, [5.0, 1.0])


def test_known_free_target_is_kept(half_known: OccupancyGrid) -> None:
    reach = half_known.free_mask()
    res = optimize_action([2.0, 2.0], L, half_known, reachable=reach)
    assert not res.snapped and res.reason == "kept"
    np.testing.assert_allclose(res.target, [2.0, 2.0])


def test_occupied_excluded_unreachable_outside_snap(half_known: OccupancyGrid) -> None:
    assert optimize_action([2.0, 0.05], L, half_known).reason == "occupied"
    assert optimize_action([-3.0, 2.0], L, half_known).reason == "outside"
    state = StructureState()
    state.exclude([2.0, 2.0])
    res = optimize_action([2.0, 2.0], L, half_known, state)
    assert res.snapped and res.reason == "excluded"
    reach = half_known.free_mask()
    reach[:, 10:30] = False  # the target's cell is cut off from the robot
    res = optimize_action([2.0, 2.0], L, half_known, reachable=reach)
    assert res.snapped and res.reason == "unreachable"


def test_excluded_boundary_point_is_skipped(half_known: OccupancyGrid) -> None:
    res = optimize_action([8.0, 2.9], L, half_known, np.array([[5.0, 3.0]]))
    np.testing.assert_allclose(res.target, [5.0, 1.0])
    # a boundary point with no reachable cell near it is infeasible too
    reach = half_known.free_mask()
    reach[15:, :] = False
    res = optimize_action([8.0, 2.9], L, half_known, reachable=reach)
    np.testing.assert_allclose(res.target, [5.0, 1.0])
    none_left = optimize_action([8.0, 2.9], L, half_known, L)
    assert none_left.target is None and none_left.snapped


def test_off_switch_returns_raw_target(half_known: OccupancyGrid) -> None:
    aou = ActionOptimizationUnit(enabled=False)
    res = aou([8.0, 2.9], L, half_known)
    assert res.reason == "off" and not res.snapped
    np.testing.assert_allclose(res.target, [8.0, 2.9])
    assert aou.fired == 0 and aou.calls == 1


def test_empty_boundary_list_means_done(half_known: OccupancyGrid) -> None:
    for enabled in (True, False):
        res = optimize_action([2.0, 2.0], np.zeros((0, 2)), half_known, enabled=enabled)
        assert res.target is None and res.reason == "empty"


def test_counter_counts_firings(half_known: OccupancyGrid) -> None:
    aou = ActionOptimizationUnit()
    aou([8.0, 2.9], L, half_known)
    aou([2.0, 2.0], L, half_known)
    aou([9.0, 1.0], L, half_known)
    assert (aou.calls, aou.fired) == (3, 2)
    assert aou.by_reason == {"unknown": 2, "kept": 1}
    assert aou.fire_rate == pytest.approx(2 / 3)
    aou.reset_counters()
    assert aou.calls == 0 and aou.fire_rate == 0.0


def test_bad_input(half_known: OccupancyGrid) -> None:
    with pytest.raises(DecisionError, match="finite"):
        optimize_action([np.nan, 1.0], L, half_known)
    with pytest.raises(DecisionError, match="reachable mask shape"):
        optimize_action([1.0, 1.0], L, half_known, reachable=np.ones((3, 3), dtype=bool))


def test_snap_free_snaps_a_drivable_target_too(half_known: OccupancyGrid) -> None:
    reach = half_known.free_mask()
    res = optimize_action([2.0, 2.9], L, half_known, reachable=reach, snap_free=True)
    assert res.snapped and res.reason == "free"
    np.testing.assert_allclose(res.target, [5.0, 3.0])
    unit = ActionOptimizationUnit(snap_free=True)
    assert unit([2.0, 1.2], L, half_known, reachable=reach).reason == "free"
    assert unit.by_reason == {"free": 1}
