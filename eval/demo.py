"""The README's demo job: an exploration of a built-in world with SLAM in the loop.

``--maps-only`` keeps the earlier, quicker job: read the real Willow Garage office map
from ``../shared/data`` (or, when that folder is absent, a built-in box-room grid) and
write its PNG rendering, map_server files and a summary into the output folder.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from maslam.slam.datasets import shared_data_dir
from maslam.slam.grid import OccupancyGrid

log = logging.getLogger(__name__)


def builtin_box_rooms(resolution: float = 0.1) -> OccupancyGrid:
    """A 20 m x 10 m two-room floor with a door, fully known (for the demo and tests)."""
    h, w = int(10 / resolution), int(20 / resolution)
    d = np.zeros((h, w), dtype=np.int8)
    d[[0, -1], :] = 100
    d[:, [0, -1]] = 100
    d[:, w // 2] = 100
    door = slice(h // 2 - int(0.5 / resolution), h // 2 + int(0.5 / resolution))
    d[door, w // 2] = 0
    return OccupancyGrid(d, resolution)


def run_demo(out: Path, *, explore: bool = True) -> Path:
    """The main job: explore env4 (fast mode, frontier, seed 0) into ``out``; with
    ``explore=False``, the map-rendering job below."""
    if explore:
        from maslam.eval.config import load_config
        from maslam.eval.run_explore import run_explore_command

        log.info("demo: exploring the built-in world env4 (fast mode, SLAM in the loop)")
        run_explore_command(
            load_config(),
            world="env4",
            method="frontier",
            seed=0,
            out=out,
            mode="fast",
            max_time_s=None,
        )
        return out
    from maslam.eval.slam_commands import render_map_job

    data = shared_data_dir()
    willow = data / "floorplans" / "willow_garage" / "willow-full.pgm" if data else None
    if willow is not None and willow.is_file():
        log.info("demo: rendering the Willow Garage map %s", willow)
        return render_map_job(willow, out, 0.1)
    log.info("demo: shared data not found, rendering the built-in box-room map")
    src = out / "input" / "box_rooms.yaml"
    builtin_box_rooms().save(src)
    return render_map_job(src, out, None)
