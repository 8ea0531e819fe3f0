"""Loop-closure confirmation (``loop_confirm_above_m``): a closure that moves the
estimate far waits; a later closure to the same place that agrees takes it into the
graph; one that disagrees, or none for a while, drops it."""

from __future__ import annotations

import numpy as np
import pytest

from maslam.slam.config import SlamConfig
from maslam.slam.pipeline import SlamPipeline
from maslam.slam.replay import pipeline_from_config

INFO = np.eye(3)


def _pipeline(**kw) -> tuple[SlamPipeline, list[tuple[int, int]]]:
    """A pipeline whose graph insertions are recorded instead of optimised, with 100
    keyframes 0.2 m of travel apart."""
    p = SlamPipeline(loop_confirm_above_m=0.5, **kw)
    p._kf_travel = [0.2 * k for k in range(100)]
    added: list[tuple[int, int]] = []
    p._add_loop = lambda j, key, t, info: added.append((j, key))  # type: ignore[method-assign]
    return p, added


def _check(p: SlamPipeline, j: int, key: int, correction: tuple[float, float, float]) -> bool:
    """Put a verified closure j -> key to ``_confirm``: the estimate of ``key`` is at
    (40, 5, 0) and the closure moves it by ``correction`` (map frame)."""
    pose = np.array([40.0, 5.0, 0.0])
    implied = pose + np.asarray(correction)
    return p._confirm(j, key, np.zeros(3), INFO, implied, pose)


def test_small_corrections_go_straight_in():
    p, _added = _pipeline()
    assert _check(p, 3, 60, (0.3, 0.2, 0.02))
    assert p._pending is None and p.stats["loop_closures_pending"] == 0


def test_large_correction_waits_and_enters_with_an_agreeing_one():
    p, added = _pipeline()
    assert not _check(p, 3, 60, (1.2, -0.4, 0.03))
    assert p.stats["loop_closures_pending"] == 1 and added == []
    # the same scan against a neighbouring submap is no second opinion
    assert not _check(p, 5, 60, (1.2, -0.4, 0.03))
    assert added == [] and p._pending is not None
    # the next keyframe's closure to the same stretch repeats the correction
    assert _check(p, 6, 62, (1.1, -0.3, 0.02))
    assert added == [(3, 60)] and p._pending is None
    assert p.stats["loop_closures_confirmed"] == 1


def test_a_disagreeing_closure_to_the_same_place_drops_the_waiting_one():
    p, added = _pipeline()
    assert not _check(p, 3, 60, (1.3, 0.0, 0.0))  # one room over
    assert _check(p, 8, 64, (0.05, 0.02, 0.0))  # the estimate was right
    assert added == [] and p._pending is None
    assert p.stats["loop_closures_dropped"] == 1
    p._expire_pending(200)  # nothing left to expire
    assert p.stats["loop_closures_unconfirmed"] == 0


def test_a_closure_elsewhere_neither_confirms_nor_drops():
    p, added = _pipeline()
    assert not _check(p, 3, 60, (1.3, 0.0, 0.0))
    # candidate 80 keyframes (16 m of travel) from the waiting one's: another place
    assert _check(p, 83, 62, (0.05, 0.0, 0.0))
    assert p._pending is not None and p.stats["loop_closures_dropped"] == 0
    assert _check(p, 4, 64, (1.25, 0.1, 0.0))
    assert added == [(3, 60)]


def test_an_unconfirmed_closure_expires():
    p, added = _pipeline(loop_confirm_keyframes=5)
    assert not _check(p, 3, 60, (1.3, 0.0, 0.0))
    p._expire_pending(65)
    assert p._pending is not None  # still waiting
    p._expire_pending(66)  # the robot left: no second opinion came
    assert added == [] and p._pending is None
    assert p.stats["loop_closures_unconfirmed"] == 1
    assert _check(p, 4, 68, (1.3, 0.0, 0.0)) is False  # a new one waits afresh
    assert added == []


def test_a_large_closure_elsewhere_replaces_the_waiting_one():
    p, added = _pipeline()
    assert not _check(p, 3, 60, (1.3, 0.0, 0.0))
    assert not _check(p, 83, 62, (-0.9, 0.4, 0.0))  # another place, another drift
    assert added == [] and p._pending is not None and p._pending[0] == 83
    assert p.stats["loop_closures_unconfirmed"] == 1


def test_heading_must_agree_too():
    p, added = _pipeline()
    assert not _check(p, 3, 60, (1.2, 0.0, 0.0))
    assert not _check(p, 4, 62, (1.2, 0.0, 0.3))
    assert added == []


def test_switch_and_config():
    assert SlamPipeline(loop_confirm_above_m=None)._confirm(
        3, 60, np.zeros(3), INFO, np.ones(3), np.zeros(3)
    )
    assert pipeline_from_config(SlamConfig(loop_confirm_above_m=None)).loop_confirm_above is None
    p = pipeline_from_config(SlamConfig(loop_confirm_above_m=0.7, loop_confirm_region_m=4.0))
    assert p.loop_confirm_above == pytest.approx(0.7) and p.loop_confirm_region == 4.0


def test_other_candidates_of_the_confirming_keyframe_follow_it():
    p, added = _pipeline()
    assert not _check(p, 3, 60, (0.9, 0.0, 0.0))
    assert _check(p, 4, 62, (0.95, 0.05, 0.0))  # confirms; the graph has not moved yet
    assert _check(p, 5, 62, (0.9, 0.1, 0.0))  # the same keyframe's next candidate agrees
    assert added == [(3, 60)]  # (the caller adds the two at key 62 itself)
    assert p._pending is None and p.stats["loop_closures_pending"] == 1
    assert not _check(p, 6, 62, (-0.9, 0.0, 0.0))  # one that disagrees waits as usual
