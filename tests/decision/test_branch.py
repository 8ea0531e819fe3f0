"""The learned branch test: crops, labels, the choice, the model file, training, its use."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _decision_grids import half_known_grid, small_training_config

from maslam.decision.branch import (
    CROP_CELLS,
    BranchModel,
    BranchNet,
    collect_branch_data,
    load_branch_model,
    map_crops,
    train_branch_model,
)
from maslam.decision.candidates import (
    Candidates,
    gain_choice,
    marked_choice,
    true_branches,
)
from maslam.decision.errors import DecisionError
from maslam.slam.grid import OccupancyGrid


def _cands(pts, path, view) -> Candidates:
    pts = np.asarray(pts, dtype=np.float64)
    return Candidates(
        pts, pts.copy(), np.asarray(path, float), np.asarray(view, float), np.zeros(len(pts), bool)
    )


def _two_sided() -> OccupancyGrid:
    """12 m x 4 m at 0.1 m: known free for x in 3-7.8 m (walled along y), unknown on both
    sides: two frontiers, two candidates."""
    d = np.full((40, 120), -1, dtype=np.int8)
    d[:, 30:78] = 0
    d[[0, -1], 30:78] = 100
    return OccupancyGrid(d, 0.1, np.array([0.0, 0.0, 0.0]))


class _Marks:
    """A stand-in model: marks the candidates given, tests within ``radius_m``."""

    def __init__(self, marks, radius_m: float = 10.0) -> None:
        self.marks = np.asarray(marks, dtype=bool)
        self.radius_m = radius_m
        self.calls = 0

    def marked(self, grid, cands):
        self.calls += 1
        return self.marks[: len(cands)] & (cands.path_m <= self.radius_m)


def test_map_crops_are_centred_and_world_aligned() -> None:
    """Free around the point, a wall 2 m to its +x side in the columns right of the
    centre, and off the grid unknown; the same at another resolution."""
    for res in (0.1, 0.05):
        n = round(10 / res)
        d = np.zeros((n, n), dtype=np.int8)
        d[:, round(7.0 / res) : round(7.2 / res)] = 100  # wall at x = 7-7.2 m
        d[:, : round(1.0 / res)] = -1  # unknown for x < 1 m
        grid = OccupancyGrid(d, res, (0.0, 0.0, 0.0))
        c = map_crops(grid, np.array([[5.0, 5.0], [9.5, 9.5]]))
        assert c.shape == (2, 3, CROP_CELLS, CROP_CELLS) and c.dtype == np.float32
        np.testing.assert_allclose(c.sum(axis=1), 1.0)  # the channels share every cell
        mid = CROP_CELLS // 2
        assert c[0, 2, mid, mid] == 1.0  # free at the centre
        # the wall: 2-2.2 m to +x, i.e. pooled columns 24 + 10..11 of 0.2 m
        assert c[0, 1, mid, mid + 10] > 0.4 and c[0, 1, mid, mid - 10] == 0.0
        assert c[0, 0, mid, 0] == 1.0  # x = 0.2 m: unknown
        # near the corner the crop runs off the grid: unknown there
        assert c[1, 0, -1, -1] == 1.0 and c[1, 0, mid, mid] == 0.0
        # a coarser crop (0.4 m cells, 19.2 m): the wall 5 cells right, the grid's edge in
        wide = map_crops(grid, np.array([[5.0, 5.0]]), cell_m=0.4)
        assert wide[0, 1, mid, mid + 5] > 0.2 and wide[0, 1, mid, mid - 5] == 0.0
        assert wide[0, 0, mid, 0] == 1.0 and wide[0, 0, 0, mid] == 1.0  # off the grid


def test_true_branches_mark_the_side_rooms_only() -> None:
    grid = OccupancyGrid(np.zeros((100, 100), dtype=np.int8), 0.1, (0.0, 0.0, 0.0))
    big = np.zeros((100, 100), dtype=bool)
    big[:, 60:] = True  # 40 m^2: the largest
    room = np.zeros_like(big)
    room[0:30, 0:30] = True  # 9 m^2
    tiny = np.zeros_like(big)
    tiny[80:90, 0:10] = True  # 1 m^2
    c = _cands([[6.0, 5.0], [2.0, 1.0], [1.0, 8.5], [4.0, 5.0]], [2, 4, 3, 1], [40, 5, 1, 0])
    u = big | room | tiny
    np.testing.assert_array_equal(true_branches(c, u, grid), [False, True, False, False])
    np.testing.assert_array_equal(
        true_branches(c, u, grid, min_area_m2=0.5), [False, True, True, False]
    )
    np.testing.assert_array_equal(true_branches(c, u, grid, min_area_m2=10.0), [False] * 4)
    assert not true_branches(c, big, grid).any()  # one branch: nothing to leave for last
    with pytest.raises(DecisionError, match="shape"):
        true_branches(c, u[:50], grid)


def test_marked_choice_takes_the_first_marked_candidate_within_reach() -> None:
    pose = np.array([0.0, 0.0, 0.0])
    c = _cands([[5, 0], [3, 0], [8, 0], [0, 9]], [5.0, 3.0, 8.0, 12.0], [60.0, 5.0, 20.0, 30.0])
    assert gain_choice(c, pose) == 0  # 5 - 6 beats 3 - 0.5, 8 - 2, 12 - 3
    assert marked_choice(c, pose, None) == 0
    # the rule's order is 0, 1, 2, 3: of the marked, the first in it
    assert marked_choice(c, pose, np.array([0, 1, 1, 0], bool), radius_m=10.0) == 1
    assert marked_choice(c, pose, np.array([0, 0, 1, 0], bool), radius_m=10.0) == 2
    assert marked_choice(c, pose, np.array([0, 0, 0, 1], bool), radius_m=10.0) == 0  # too far
    assert marked_choice(c, pose, np.array([0, 1, 0, 0], bool), radius_m=2.0) == 0
    assert marked_choice(Candidates.empty(), pose, None) is None
    with pytest.raises(DecisionError, match="marked"):
        marked_choice(c, pose, np.zeros(3, bool))


def test_the_model_file_round_trips_and_bad_files_are_named(tmp_path) -> None:
    torch.manual_seed(0)
    model = BranchModel(BranchNet(), radius_m=7.0, min_area_m2=5.0, meta={"labels": 3})
    path = model.save(tmp_path / "b.pt")
    back = load_branch_model(path, threshold=0.3)
    assert (back.radius_m, back.min_area_m2, back.threshold) == (7.0, 5.0, 0.3)
    assert back.meta == {"labels": 3} and back.path == path
    grid = half_known_grid(50)
    c = _cands([[4.0, 2.0], [4.5, 1.0], [1.0, 1.0]], [3.0, 9.0, 1.0], [10.0, 20.0, 0.0])
    p, q = model.probabilities(grid, c), back.probabilities(grid, c)
    assert np.isnan(p[1]) and np.isfinite(p[[0, 2]]).all()  # 9 m: beyond the radius
    np.testing.assert_allclose(p[[0, 2]], q[[0, 2]])
    np.testing.assert_array_equal(back.marked(grid, c), np.nan_to_num(q) > 0.3)
    # errors name the file and what was expected
    with pytest.raises(DecisionError, match="does not exist"):
        load_branch_model(tmp_path / "none.pt")
    torch.save({"weights": torch.zeros(3)}, tmp_path / "other.pt")
    with pytest.raises(DecisionError, match=r"other\.pt is not a maslam-branch-1 file"):
        load_branch_model(tmp_path / "other.pt")
    (tmp_path / "text.pt").write_text("not a model")
    with pytest.raises(DecisionError, match=r"text\.pt could not be read"):
        load_branch_model(tmp_path / "text.pt")
    blob = torch.load(path, weights_only=True)
    blob["crop"] = [3, 32, 32]
    torch.save(blob, tmp_path / "small.pt")
    with pytest.raises(DecisionError, match=r"small\.pt was trained on crops \[3, 32, 32\]"):
        load_branch_model(tmp_path / "small.pt")
    with pytest.raises(DecisionError, match="threshold"):
        BranchModel(BranchNet(), radius_m=7.0, min_area_m2=5.0, threshold=1.0)


def test_training_learns_a_separable_label() -> None:
    """Label 1 when the crop's centre is unknown: the net must beat answering 'no'."""
    rng = np.random.default_rng(0)
    n = 1200
    crops = np.zeros((n, 3, CROP_CELLS, CROP_CELLS), dtype=np.uint8)
    crops[:, 2] = 4  # free
    labels = (rng.random(n) < 0.3).astype(np.uint8)
    c = CROP_CELLS // 2
    crops[labels == 1, 0, c - 8 : c + 8, c - 8 : c + 8] = 4
    crops[labels == 1, 2, c - 8 : c + 8, c - 8 : c + 8] = 0
    data = {
        "crops": crops,
        "path_m": rng.uniform(0, 10, n).astype(np.float32),
        "view_m2": rng.uniform(0, 50, n).astype(np.float32),
        "labels": labels,
        "episode": np.arange(n, dtype=np.int32) // 12,
    }
    model, m = train_branch_model(data, radius_m=10.0, min_area_m2=8.0, epochs=3, seed=0)
    assert (model.radius_m, model.min_area_m2, model.meta["epoch"]) == (10.0, 8.0, 3)
    assert m["samples_eval"] > 0 and m["samples_train"] + m["samples_eval"] == n
    assert m["accuracy"] > m["accuracy_always_no"] + 0.1
    assert m["recall"] > 0.5
    with pytest.raises(DecisionError, match="epochs"):
        train_branch_model(data, radius_m=10.0, min_area_m2=8.0, epochs=0)


def test_labels_come_from_rule_driven_episodes() -> None:
    from maslam.decision.env import ExploreEnv

    env = ExploreEnv(small_training_config(demonstrator="boundary-gain", episode_length=6))
    got = collect_branch_data(env, episodes=2, first_seed=3, radius_m=10.0, min_area_m2=2.0)
    n = len(got["labels"])
    assert n > 0 and got["crops"].shape == (n, 3, CROP_CELLS, CROP_CELLS)
    assert got["crops"].dtype == np.uint8 and got["crops"].max() <= 4
    assert (got["path_m"] <= 10.0).all() and set(np.unique(got["episode"])) <= {0, 1}
    assert set(np.unique(got["labels"])) <= {0, 1}


class _AllButTheRule(_Marks):
    """Marks every candidate except the rule's choice."""

    def __init__(self, pose) -> None:
        super().__init__([], radius_m=50.0)
        self.pose = pose

    def marked(self, grid, cands):
        self.calls += 1
        m = np.ones(len(cands), dtype=bool)
        m[gain_choice(cands, self.pose, min_view_m2=2.0)] = False
        return m


def test_the_rule_explorer_takes_a_marked_candidate_first() -> None:
    from maslam.decision.teacher import BoundaryGainExplorer

    half_known = _two_sided()
    pose = np.array([4.0, 2.0, 0.0])
    d0 = BoundaryGainExplorer().decide(half_known, pose)
    assert d0 is not None and not d0.info["branch_first"]
    # every candidate marked: the rule's best is marked and first in its own order
    ex = BoundaryGainExplorer(branch_model=_Marks(np.ones(64, bool), radius_m=50.0))
    d1 = ex.decide(half_known, pose)
    assert ex.branch_model.calls == 1 and d1 is not None
    np.testing.assert_allclose(d1.look_at, d0.look_at)
    # all but the rule's choice marked: the rule's second best goes first
    ex2 = BoundaryGainExplorer(branch_model=_AllButTheRule(pose))
    d2 = ex2.decide(half_known, pose)
    assert d2 is not None and d2.info["branch_first"]
    assert not np.allclose(d2.look_at, d0.look_at)
    with pytest.raises(DecisionError, match="does not exist"):
        BoundaryGainExplorer(branch_model="/nonexistent/branch.pt")


def test_the_learned_explorer_lets_a_marked_candidate_go_first(tmp_path) -> None:
    from test_candidates import _saved_candidate_weights

    from maslam.decision.masl import MaSlamExplorer
    from maslam.decision.teacher import BoundaryGainExplorer

    half_known = _two_sided()
    w = _saved_candidate_weights(tmp_path / "p.zip", endgame_min_view_m2=2.0)
    pose = np.array([4.0, 2.0, 0.0])
    d0 = MaSlamExplorer(weights=w).decide(half_known, pose)
    ex = MaSlamExplorer(weights=w, branch_model=_AllButTheRule(pose))
    d1 = ex.decide(half_known, pose)
    assert d0 is not None and d1 is not None and not d0.info["branch_first"]
    # the override takes the rule's second best (what the rule explorer takes with the
    # same marks), whatever the untrained policy chose
    second = BoundaryGainExplorer(branch_model=_AllButTheRule(pose)).decide(half_known, pose)
    assert second is not None and not np.allclose(second.look_at, _rule_choice(half_known, pose))
    np.testing.assert_allclose(d1.look_at, second.look_at)
    assert ex.branch_firsts == int(d1.info["branch_first"])


def _rule_choice(grid, pose):
    from maslam.decision.teacher import BoundaryGainExplorer

    d = BoundaryGainExplorer().decide(grid, pose)
    assert d is not None
    return d.look_at


def test_the_config_names_the_model_for_the_branch_model_demonstrator() -> None:
    with pytest.raises(ValueError, match="branch_model"):
        small_training_config(demonstrator="branch-model")


def test_the_env_demonstrates_with_a_branch_model(tmp_path) -> None:
    from maslam.decision.env import ExploreEnv

    torch.manual_seed(0)
    path = BranchModel(BranchNet(), radius_m=10.0, min_area_m2=8.0).save(tmp_path / "b.pt")
    env = ExploreEnv(small_training_config(demonstrator="branch-model", branch_model=str(path)))
    env.reset(seed=2)
    point = env.demonstrated_point()
    assert point is not None
    assert np.isclose(np.hypot(*(env.candidates().points - point).T), 0).any()
    # threshold 0.999: nothing marked, the rule's choice
    env2 = ExploreEnv(
        small_training_config(
            demonstrator="branch-model", branch_model=str(path), branch_threshold=0.999
        )
    )
    env2.reset(seed=2)
    c = env2.candidates()
    k = gain_choice(c, env2.robot.ground_truth_pose(), min_view_m2=env2.cfg.endgame_min_view_m2)
    np.testing.assert_allclose(env2.demonstrated_point(), c.points[k])


def test_train_branch_writes_a_model_that_loads(tmp_path, monkeypatch) -> None:
    """``maslam train-branch`` end to end on one short episode, then again from the saved
    labels; a missing labels file is one clear line and a non-zero exit."""
    from typer.testing import CliRunner

    from maslam.eval.cli import app

    for k, v in {"GENERATED_AREA_M2": "100", "EPISODE_LENGTH": "4"}.items():
        monkeypatch.setenv(f"MASLAM__DECISION__{k}", v)
    out = tmp_path / "tb"
    args = ["train-branch", "--episodes", "1", "--worlds", "2", "--epochs", "1"]
    res = CliRunner().invoke(app, [*args, "--min-area-m2", "1", "--out", str(out)])
    assert res.exit_code == 0, res.output
    model = load_branch_model(out / "branch.pt")
    assert (model.radius_m, model.min_area_m2) == (10.0, 1.0)
    assert model.meta["labels"] > 0 and model.meta["episodes"] == 1
    assert "generated_worlds: 2" in (out / "config.yaml").read_text()
    again = tmp_path / "again"
    res = CliRunner().invoke(
        app, [*args, "--min-area-m2", "1", "--data", str(out / "data.npz"), "--out", str(again)]
    )
    assert res.exit_code == 0, res.output
    assert load_branch_model(again / "branch.pt").meta["labels"] == model.meta["labels"]


def test_train_branch_names_a_missing_labels_file(tmp_path, capsys) -> None:
    from maslam.eval.cli import main

    code = main(["train-branch", "--data", str(tmp_path / "no.npz"), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "no.npz does not exist" in err[0]
    assert not (tmp_path / "o").exists()  # nothing written
