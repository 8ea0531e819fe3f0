"""Where an action points: the map window or an offset from the robot."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from maslam.decision.actions import action_to_world
from maslam.decision.errors import DecisionError
from maslam.decision.masl import _trained_action_frame
from maslam.structure.frame import ObservationFrame


def _frame() -> ObservationFrame:
    # a 10 m x 5 m window with its low corner at (-2, 1)
    return ObservationFrame(np.array([-2.0, 1.0, 0.0]), 0.5, 10, 20, 1, (0, 0))


def test_map_frame_spans_the_window_and_robot_frame_is_an_offset() -> None:
    f, pose = _frame(), np.array([3.0, 4.0, 1.2])
    np.testing.assert_allclose(action_to_world([-1, -1], f, pose), [-2.0, 1.0])
    np.testing.assert_allclose(action_to_world([1, 1], f, pose), [8.0, 6.0])
    robot = {"action_frame": "robot", "radius_m": 6.0}
    np.testing.assert_allclose(action_to_world([0, 0], f, pose, **robot), [3.0, 4.0])
    # world axes, not the robot's heading: the map the policy sees is not rotated
    np.testing.assert_allclose(action_to_world([0.5, -1], f, pose, **robot), [6.0, -2.0])


def test_bad_actions_and_frames() -> None:
    with pytest.raises(DecisionError, match="valid: map, robot"):
        action_to_world([0, 0], _frame(), np.zeros(3), action_frame="ego")
    with pytest.raises(DecisionError, match="finite"):
        action_to_world([np.nan, 0], _frame(), np.zeros(3))
    with pytest.raises(DecisionError, match="radius"):
        action_to_world([0, 0], _frame(), np.zeros(3), action_frame="robot", radius_m=0)


def test_the_explorer_uses_the_frame_its_weights_were_trained_in(tmp_path: Path) -> None:
    w = tmp_path / "model.zip"
    assert _trained_action_frame(w) == ("map", 10.0)  # no sidecar: the paper's frame
    cfg = {"decision_config": {"action_frame": "robot", "action_radius_m": 7.5}}
    (tmp_path / "model.json").write_text(json.dumps(cfg))
    assert _trained_action_frame(w) == ("robot", 7.5)
    ck = tmp_path / "checkpoints"
    ck.mkdir()
    assert _trained_action_frame(ck / "model_5000_steps.zip") == ("robot", 7.5)
    (tmp_path / "model.json").write_text(json.dumps({"decision_config": {}}))
    assert _trained_action_frame(w) == ("map", 10.0)  # weights from before the option
    # a checkpoint of a run still training: its resolved config.yaml tells
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "config.yaml").write_text("decision:\n  action_frame: robot\n  action_radius_m: 6.0\n")
    assert _trained_action_frame(run / "checkpoints" / "m.zip") == ("robot", 6.0)


def test_the_explorer_reads_its_frame_and_warns_of_other_structure_parameters(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    import shutil

    from maslam.decision.masl import DEFAULT_WEIGHTS, MaSlamExplorer
    from maslam.structure.config import StructureParams

    w = tmp_path / "model.zip"
    shutil.copy(DEFAULT_WEIGHTS, w)
    side = {
        "decision_config": {"action_frame": "robot", "action_radius_m": 7.5},
        "structure_config": StructureParams(bandwidth_quantile=0.1).model_dump(),
    }
    w.with_suffix(".json").write_text(json.dumps(side))
    with caplog.at_level("WARNING", logger="maslam.decision.masl"):
        ex = MaSlamExplorer(weights=w)
    assert (ex.action_frame, ex.action_radius_m) == ("robot", 7.5)
    assert ex.centre_scale is None  # trained before the option: the whole map
    # nothing set explicitly: the L of its training run, silently
    assert ex.structure.bandwidth_quantile == 0.1 and "structure parameters" not in caplog.text
    caplog.clear()
    # set explicitly (a config section or MASLAM__STRUCTURE__*): the setting wins, warned
    with caplog.at_level("WARNING", logger="maslam.decision.masl"):
        ex = MaSlamExplorer(
            weights=w, structure=StructureParams(bandwidth_quantile=0.3, roi_size=4)
        )
    assert ex.structure.bandwidth_quantile == 0.3
    assert "bandwidth_quantile" in caplog.text and "roi_size" not in caplog.text
    caplog.clear()
    with caplog.at_level("WARNING", logger="maslam.decision.masl"):
        ex = MaSlamExplorer(weights=w, structure=StructureParams(bandwidth_quantile=0.1))
    assert "structure parameters" not in caplog.text


def test_the_explorer_draws_the_window_its_weights_were_trained_with(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import shutil

    from maslam.decision.masl import DEFAULT_WEIGHTS, MaSlamExplorer
    from maslam.structure.structured_map import StructuredMap
    from tests.decision._decision_grids import half_known_grid

    w = tmp_path / "model.zip"
    shutil.copy(DEFAULT_WEIGHTS, w)
    side = {
        "decision_config": {
            "action_frame": "robot",
            "observation_window": "robot",
            "window_scale": 3,
        }
    }
    w.with_suffix(".json").write_text(json.dumps(side))
    ex = MaSlamExplorer(weights=w)
    assert ex.centre_scale == 3
    assert MaSlamExplorer(weights=w, observation_window="map").centre_scale is None
    with pytest.raises(DecisionError, match="valid: map, robot"):
        MaSlamExplorer(weights=w, observation_window="ego")
    built: list[StructuredMap] = []
    real = StructuredMap.from_grid.__func__  # type: ignore[attr-defined]

    def spy(cls: type, *a: object, **k: object) -> StructuredMap:
        sm = real(cls, *a, **k)
        built.append(sm)
        return sm

    monkeypatch.setattr(StructuredMap, "from_grid", classmethod(spy))
    pose = np.array([2.5, 2.0, 0.0])
    assert ex.decide(half_known_grid(), pose) is not None
    assert built and built[0].frame.scale == 3  # the whole 10 m map would be scale 1
    g_r, f_r = built[0].frame.world_to_cell(pose[:2])
    assert abs(g_r - 32) <= 1 and abs(f_r - 16) <= 1
