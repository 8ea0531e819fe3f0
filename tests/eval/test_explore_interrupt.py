"""Ctrl-C during a run: a flag stops the loop between two steps (no exception from the
signal itself, which could land inside a C++ planner callback)."""

import signal

import numpy as np
import pytest

from maslam.decision.frontier import FrontierExplorer
from maslam.eval.explore import ExplorationRun
from maslam.sim.generator import generate_office
from maslam.slam.grid import OccupancyGrid


class _Slam:
    def grid(self):
        return OccupancyGrid(np.zeros((20, 20), dtype=np.int8), 0.1, np.zeros(3))


class _Robot:
    time_ns = 0
    collisions = 0

    def odometry_pose(self):
        return np.zeros(3)


@pytest.mark.parametrize("mode", ["fast", "physics"])
def test_ctrl_c_stops_the_loop_at_the_next_step_and_restores_the_handler(mode):
    run = ExplorationRun(
        generate_office(1, target_area_m2=40, flavour="rooms"),
        FrontierExplorer(),
        _Robot(),
        _Slam(),
        mode=mode,
        planner="grid",
    )
    before = signal.getsignal(signal.SIGINT)
    seen = {}

    def start():
        seen["handler"] = signal.getsignal(signal.SIGINT)
        run._on_sigint(signal.SIGINT, None)  # the first Ctrl-C only raises the flag

    run._start = start
    rec = run.run()
    assert seen["handler"] == run._on_sigint
    assert rec.partial and rec.stop_reason == "interrupted"
    assert signal.getsignal(signal.SIGINT) is before
    run._stop_requested = True
    with pytest.raises(KeyboardInterrupt):  # a second Ctrl-C aborts at once
        run._on_sigint(signal.SIGINT, None)
