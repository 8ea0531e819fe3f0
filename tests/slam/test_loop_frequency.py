import numpy as np

from maslam.eval.trajectory_metrics import ate
from maslam.slam.pipeline import SlamPipeline


def test_loop_search_runs_only_at_every_kth_keyframe_and_still_closes(loop_drive):
    p = SlamPipeline(loop_every_keyframes=3)
    for s, o in zip(loop_drive.scans, loop_drive.odom, strict=True):
        p.process(s, o)
    searched = {key for _j, key, _t, _d, _ok in p.loop_log}
    assert searched and all(key % 3 == 0 for key in searched)
    assert p.stats["loop_closures_accepted"] >= 1
    t, poses = p.trajectory()
    assert ate(t, poses, loop_drive.times_ns, loop_drive.truth)["rmse_m"] < 0.05
    assert np.all(np.isfinite(poses))
