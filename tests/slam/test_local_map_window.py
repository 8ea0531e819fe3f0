"""The scan-matching target's window (``local_map_keyframes``, ``local_map_travel_m``,
``local_map_max_keyframes``): which keyframes form it, the config plumbing, bad values."""

from __future__ import annotations

import numpy as np
import pytest

from maslam.eval.trajectory_metrics import ate
from maslam.slam.config import SlamConfig
from maslam.slam.errors import ConfigError
from maslam.slam.pipeline import SlamPipeline
from maslam.slam.replay import pipeline_from_config


def _with_travel(p: SlamPipeline, travel: list[float]) -> SlamPipeline:
    """Pretend the pipeline holds keyframes at these cumulative travels (m)."""
    p._kfs = [None] * len(travel)  # type: ignore[list-item]
    p._kf_travel = list(travel)
    return p


def test_count_window_without_travel():
    def count_only() -> SlamPipeline:
        return SlamPipeline(local_map_keyframes=3, local_map_travel_m=None)

    assert _with_travel(count_only(), [0.2 * k for k in range(20)])._local_start() == 17
    assert _with_travel(count_only(), [0.0, 0.2])._local_start() == 0
    # the default is the count window
    assert _with_travel(SlamPipeline(), [0.2 * k for k in range(20)])._local_start() == 10


def test_travel_window_takes_older_keyframes_within_reach():
    # keyframes 0.2 m apart: 1.0 m of travel back from the newest (3.8 m) reaches 2.8 m
    p = _with_travel(
        SlamPipeline(local_map_keyframes=3, local_map_travel_m=1.0, local_map_max_keyframes=50),
        [0.2 * k for k in range(20)],
    )
    assert p._local_start() == 14
    # turning in place adds keyframes without travel: all of them are within reach
    p = _with_travel(
        SlamPipeline(local_map_keyframes=3, local_map_travel_m=1.0, local_map_max_keyframes=50),
        [0.0] * 5 + [5.0] * 15,
    )
    assert p._local_start() == 5


def test_travel_window_is_capped_and_never_below_the_count():
    p = _with_travel(
        SlamPipeline(local_map_keyframes=3, local_map_travel_m=100.0, local_map_max_keyframes=8),
        [0.2 * k for k in range(20)],
    )
    assert p._local_start() == 12  # the cap: 8 keyframes
    # far-apart keyframes: the count still holds
    p = _with_travel(
        SlamPipeline(local_map_keyframes=3, local_map_travel_m=1.0, local_map_max_keyframes=8),
        [2.0 * k for k in range(20)],
    )
    assert p._local_start() == 17


def test_config_plumbing_and_bad_values():
    p = pipeline_from_config(SlamConfig(local_map_travel_m=4.0, local_map_max_keyframes=30))
    assert p.local_travel == 4.0 and p.local_max == 30
    assert pipeline_from_config(SlamConfig()).local_travel is None
    with pytest.raises(ConfigError, match="local_map_travel_m"):
        SlamPipeline(local_map_travel_m=0.0)
    with pytest.raises(ConfigError, match="local_map_max_keyframes"):
        SlamPipeline(local_map_keyframes=10, local_map_travel_m=2.0, local_map_max_keyframes=5)
    # without the travel window the cap does not apply: a long count window is fine
    assert pipeline_from_config(SlamConfig(local_map_keyframes=80)).local_max == 80


def test_travel_window_tracks_the_loop_drive(loop_drive):
    """The wider target keeps the drive as accurate as the count window (no loop
    closures, so the front end alone is measured)."""
    errs = {}
    for name, kw in {
        "count": {"local_map_travel_m": None},
        "travel": {"local_map_travel_m": 6.0},
    }.items():
        p = SlamPipeline(loop_closure=False, **kw)
        for s, o in zip(loop_drive.scans, loop_drive.odom, strict=True):
            p.process(s, o)
        t, poses = p.trajectory()
        errs[name] = ate(t, poses, loop_drive.times_ns, loop_drive.truth)["rmse_m"]
        if name == "travel":
            assert len(p._kfs) - p._local_start() >= 2 * p.local_n  # the window did widen
    assert errs["travel"] < 0.1
    assert errs["travel"] < 1.5 * errs["count"] + 0.01


def test_a_failed_fit_is_retried_against_the_newest_keyframes(loop_drive):
    """With the travel window a fit that fails is tried again on the newest
    ``local_map_keyframes`` alone (a smaller target), and counted."""
    p = SlamPipeline(loop_closure=False, local_map_travel_m=6.0)
    n = 150
    for s, o in zip(loop_drive.scans[:n], loop_drive.odom[:n], strict=True):
        p.process(s, o)
    assert len(p._kfs) - p._local_start() > p.local_n
    targets = []
    fit = p._fit

    def first_fails(pts, target, guess, prior, dt_ns):
        targets.append(len(target.points))
        return None if len(targets) == 1 else fit(pts, target, guess, prior, dt_ns)

    p._fit = first_fails  # type: ignore[method-assign]
    s, o = loop_drive.scans[n], loop_drive.odom[n]
    pts, _ = p._scan_points(s)
    guess = p._last_pose
    res = p._register(pts, guess, np.zeros((3, 3)), 100_000_000)
    assert res is not None
    assert p.stats["registration_retries"] == 1
    assert targets[1] < targets[0]  # the retry's target is the smaller one
    # without the travel window there is nothing smaller to retry against
    q = SlamPipeline(loop_closure=False, local_map_travel_m=None)
    for s, o in zip(loop_drive.scans[:n], loop_drive.odom[:n], strict=True):
        q.process(s, o)
    q._fit = lambda *a: None  # type: ignore[method-assign]
    assert q._register(pts, guess, np.zeros((3, 3)), 100_000_000) is None
    assert q.stats["registration_retries"] == 0
