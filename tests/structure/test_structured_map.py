"""The observation frame, M_v over a run, bad input and the real KTH plan."""

import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from maslam.slam.errors import InputError
from maslam.slam.grid import OccupancyGrid
from maslam.structure import StructuredMap, StructureError, StructureParams, StructureState
from maslam.structure.frame import make_frame
from maslam.structure.partition import make_lattice

U, F, W = -1, 0, 100


def room(h: int, w: int, origin=(0.0, 0.0, 0.0)) -> OccupancyGrid:
    d = np.zeros((h, w), np.int8)
    d[[0, -1], :] = W
    d[:, [0, -1]] = W
    return OccupancyGrid(d, 0.1, np.array(origin))


@pytest.mark.parametrize("shape", [(20, 24), (130, 70), (900, 700), (333, 2001)])
def test_observation_is_always_f_by_g(shape):
    g = room(*shape)
    sm = StructuredMap.from_grid(g, [0.5, 0.5, 0.0])
    assert sm.tensor.shape == (3, 32, 64) and sm.tensor.dtype == np.float32
    rows, cols = sm.lattice.shape
    s = sm.frame.scale
    assert s == max(1, -(-rows // 32), -(-cols // 64))
    assert sm.frame.cell_m == pytest.approx(s * 0.4)
    # the whole map fits inside the observation
    assert rows <= 32 * s and cols <= 64 * s
    assert set(np.unique(sm.md)) <= {-1.0, 0.0, 1.0} and sm.mp.max() == 1


def test_pooling_keeps_walls_and_pads_unknown():
    g = room(200, 400)  # 50 x 100 ROIs -> scale 2
    sm = StructuredMap.from_grid(g, [5.0, 5.0, 0.0])
    assert sm.frame.scale == 2
    # pooled cell (0, 0) holds the wall ROIs -> 1; the interior -> 0; beyond the map -> -1
    assert sm.md[0, 0] == 1 and sm.md[5, 5] == 0
    assert np.all(sm.md[25:, :] == -1) and np.all(sm.md[:, 50:] == -1)
    assert np.all(sm.mv[25:, :] == 0)


@settings(max_examples=50, deadline=None)
@given(
    st.floats(-1, 1),
    st.floats(-1, 1),
    st.floats(-50, 50),
    st.floats(-50, 50),
    st.floats(-3.1, 3.1),
)
def test_frame_inverse_is_exact(ax, ay, ox, oy, yaw):
    g = room(130, 257, (ox, oy, yaw))
    frame = make_frame(make_lattice(g, 4), 32, 64)
    a = np.array([ax, ay])
    xy = frame.obs_to_world(a)
    np.testing.assert_allclose(frame.world_to_obs(xy), a, atol=1e-9)


def test_frame_corners_and_cells():
    g = room(100, 200, (-3.0, 2.0, 0.0))  # 25 x 50 ROIs, scale 1
    f = StructuredMap.from_grid(g, [-2.0, 3.0, 0.0]).frame
    np.testing.assert_allclose(f.obs_to_world([-1, -1]), [-3.0, 2.0])
    np.testing.assert_allclose(f.obs_to_world([1, 1]), [-3.0 + 64 * 0.4, 2.0 + 32 * 0.4])
    # the centre of observation cell (g=3, f=2) is the centre of ROI (3, 2)
    np.testing.assert_allclose(f.cell_to_world([3, 2]), [-3.0 + 3.5 * 0.4, 2.0 + 2.5 * 0.4])
    assert f.world_to_cell(f.cell_to_world([3, 2])).tolist() == [3, 2]


def test_fixed_window_frame():
    g = room(100, 100)  # 10 m x 10 m
    win = (-4.8, -4.8, 20.8, 8.0)  # 64 x 32 ROIs of 0.4 m -> scale 1
    sm = StructuredMap.from_grid(g, [1.0, 1.0, 0.0], window=win)
    assert sm.frame.scale == 1
    np.testing.assert_allclose(sm.frame.obs_to_world([-1, -1]), [-4.8, -4.8])
    # the map's ROI (0, 0) sits at observation cell offset (12, 12)
    assert sm.md[12, 12] == 1 and np.all(sm.md[:12, :] == -1) and sm.md[13, 13] == 0
    # a window corner off the ROI lattice is snapped down, and one ROI more needs scale 2
    sm2 = StructuredMap.from_grid(g, [1.0, 1.0, 0.0], window=(-5.0, -4.8, 20.8, 8.0))
    assert sm2.frame.scale == 2
    np.testing.assert_allclose(sm2.frame.obs_to_world([-1, -1]), [-5.2, -4.8])
    robot = sm.frame.world_to_cell([1.0, 1.0])
    assert sm.mp[robot[1], robot[0]] == 1


@pytest.mark.parametrize("yaw", [0.0, 0.7])
def test_robot_centred_window_keeps_the_robot_in_the_middle_at_one_scale(yaw):
    g = room(600, 800, (2.0, -1.0, yaw))  # 150 x 200 ROIs: the whole map would be scale 5
    whole = StructuredMap.from_grid(g, [*g.cell_to_world([[50, 50]])[0].tolist(), 0.0])
    assert whole.frame.scale == 5
    for ij in ([400, 300], [300, 200], [790, 590], [5, 5]):
        xy = g.cell_to_world([ij])[0]
        sm = StructuredMap.from_grid(g, [xy[0], xy[1], 0.0], centre_scale=2)
        assert sm.frame.scale == 2 and sm.frame.cell_m == pytest.approx(0.8)
        # the robot's cell is the middle one (within half an ROI), and M_p is drawn there
        np.testing.assert_allclose(sm.frame.world_to_obs(xy), [0.0, 0.0], atol=0.4 / 25.6 + 1e-9)
        g_r, f_r = sm.frame.world_to_cell(xy)
        assert abs(g_r - 32) <= 1 and abs(f_r - 16) <= 1 and sm.mp[f_r, g_r] == 1
        # cells beyond the map are unknown, cells on it are not
        assert (sm.md == -1).any() == (ij in ([790, 590], [5, 5]))
        np.testing.assert_allclose(
            sm.frame.world_to_obs(sm.frame.obs_to_world([0.3, -0.6])), [0.3, -0.6], atol=1e-9
        )
    # a corner of the map: the wall ROI (0, 0) lies 16 cells left of the middle
    xy = g.cell_to_world([[5, 5]])[0]
    sm = StructuredMap.from_grid(g, [xy[0], xy[1], 0.0], centre_scale=1)
    assert sm.frame.scale == 1
    assert sm.frame.roi_offset[0] < 0 and np.all(sm.md[:, : -sm.frame.roi_offset[0]] == -1)
    with pytest.raises(StructureError, match="not both"):
        StructuredMap.from_grid(g, [xy[0], xy[1], 0.0], window=(0, 0, 5, 5), centre_scale=2)
    with pytest.raises(StructureError, match="centre_scale"):
        StructuredMap.from_grid(g, [xy[0], xy[1], 0.0], centre_scale=0)


def test_visited_map_accumulates_and_survives_growth():
    state = StructureState()
    d = np.full((40, 40), U, np.int8)
    d[:, :20] = F  # left half known
    g1 = OccupancyGrid(d, 0.1, np.array([0.0, 0.0, 0.0]))
    sm1 = StructuredMap.from_grid(g1, [0.5, 0.5, 0.0], state=state)
    assert sm1.roi_mv[:, :5].all() and not sm1.roi_mv[:, 5:].any()
    # the SLAM map grows by 6 cells to the left and forgets the left half (re-mapped)
    d2 = np.full((40, 46), U, np.int8)
    d2[:, 30:] = F  # now only x in [2.4, 4.0) m is known (shifted origin -0.6 m)
    g2 = OccupancyGrid(d2, 0.1, np.array([-0.6, 0.0, 0.0]))
    sm2 = StructuredMap.from_grid(g2, [3.0, 0.5, 0.0], state=state)
    assert sm2.lattice.pad_lo == (2, 0) and sm2.lattice.index0 == (-2, 0)
    # world ROI columns 0..4 (x in [0, 2) m) are still visited: local columns 2..6
    assert sm2.roi_mv[:, 2:7].all()
    assert sm2.roi_mv[:, 8:].all() and not sm2.roi_mv[:, :2].any()
    assert not sm2.roi_mv[:, 7].any()  # x in [2.0, 2.4): never observed
    # without the state M_v is only what this grid shows
    sm3 = StructuredMap.from_grid(g2, [3.0, 0.5, 0.0])
    assert not sm3.roi_mv[:, :7].any()
    assert state.visited_count == sm2.roi_mv.sum()


def test_state_rejects_a_new_resolution_or_yaw():
    state = StructureState(StructureParams(resolution_m=None))
    StructuredMap.from_grid(room(20, 20), [0.5, 0.5, 0.0], state=state)
    g = OccupancyGrid(np.zeros((20, 20), np.int8), 0.05)
    with pytest.raises(StructureError, match="resolution"):
        StructuredMap.from_grid(g, [0.5, 0.5, 0.0], state=state)
    with pytest.raises(StructureError, match="yaw"):
        StructuredMap.from_grid(room(20, 20, (0, 0, 0.3)), [0.5, 0.5, 0.0], state=state)


@pytest.mark.parametrize("h,w", [(13, 13), (7, 30), (1, 1)])
def test_sizes_that_are_not_a_multiple_of_n_are_padded(h, w):
    g = OccupancyGrid(np.zeros((h, w), np.int8), 0.1)
    sm = StructuredMap.from_grid(g, [0.05, 0.05, 0.0])
    assert sm.lattice.shape == (-(-h // 4), -(-w // 4))
    assert sm.counts.sum(axis=0).max() == 16  # every ROI has n^2 cells
    assert sm.counts[1].sum() == h * w  # every free cell is counted once


@pytest.mark.parametrize(
    "pose,msg",
    [
        ([np.nan, 1.0, 0.0], "finite"),
        ([1.0, 1.0, np.inf], "finite"),
        ([1.0, 1.0], r"\(3,\)"),
        ([50.0, 1.0, 0.0], "outside the grid"),
        ([-0.01, 1.0, 0.0], "outside the grid"),
    ],
)
def test_bad_pose(pose, msg):
    with pytest.raises(StructureError, match=msg):
        StructuredMap.from_grid(room(20, 20), pose)


def test_bad_grid_values_and_resolution():
    with pytest.raises(InputError, match=r"-1\.\.100"):
        OccupancyGrid(np.array([[0, 101]], dtype=np.int16), 0.1)
    with pytest.raises(InputError, match=r"-1\.\.100"):
        OccupancyGrid(np.array([[0, -2]], dtype=np.int8), 0.1)
    with pytest.raises(StructureError, match="resolution"):
        StructuredMap.from_grid(OccupancyGrid(np.zeros((8, 8), np.int8), 0.05), [0.1, 0.1, 0])
    with pytest.raises(StructureError, match="OccupancyGrid"):
        StructuredMap.from_grid(np.zeros((8, 8)), [0.1, 0.1, 0])  # type: ignore[arg-type]
    sm = StructuredMap.from_grid(
        OccupancyGrid(np.zeros((8, 8), np.int8), 0.05),
        [0.1, 0.1, 0],
        StructureParams(resolution_m=None),
    )
    assert sm.lattice.roi_m == pytest.approx(0.2)


def test_uncertain_cells_count_as_unknown():
    d = np.full((4, 4), 50, np.int8)  # between free (< 20) and occupied (>= 65)
    d[0, :] = F
    sm = StructuredMap.from_grid(OccupancyGrid(d, 0.1), [0.1, 0.1, 0.0])
    assert sm.counts[:, 0, 0].tolist() == [0, 4, 12] and sm.roi_md[0, 0] == -1
    assert sm.roi_boundary[0, 0]


def test_import_pulls_no_heavy_stack():
    code = (
        "import sys, maslam.structure\n"
        "print(','.join(m for m in ('torch', 'gtsam', 'pybullet', 'ompl') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def kth_grid(shared_data, explored_m: float):
    """The KTH plan with everything farther than ``explored_m`` from a start marked unknown."""
    from scipy import ndimage

    img = np.load(shared_data / "floorplans/kth/50052750/occ_map.npy")
    wall = np.flipud(img) == 0
    free = ~wall
    labels, _ = ndimage.label(free)
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    comp = labels == int(np.argmax(sizes))
    clr = ndimage.distance_transform_edt(comp)
    j, i = np.unravel_index(int(np.argmax(clr)), clr.shape)
    dist = np.hypot(*np.meshgrid(np.arange(img.shape[1]) - i, np.arange(img.shape[0]) - j))
    known = dist * 0.1 <= explored_m
    data = np.full(img.shape, U, np.int8)
    data[known & free] = F
    data[known & wall] = W
    return OccupancyGrid(data, 0.1), np.array([(i + 0.5) * 0.1, (j + 0.5) * 0.1, 0.0])


def test_real_kth_plan_partially_explored(shared_data):
    grid, pose = kth_grid(shared_data, 15.0)
    sm = StructuredMap.from_grid(grid, pose)
    assert sm.tensor.shape == (3, 32, 64)
    assert len(sm.candidates) > 20 and 1 <= len(sm.boundary_points) <= len(sm.feasible)
    # every representative is a feasible boundary ROI centre near the 15 m reveal circle
    r = np.linalg.norm(sm.boundary_points - pose[:2], axis=1)
    assert np.all((r > 10.0) & (r < 16.0))
    rc = sm.lattice.world_to_roi(sm.boundary_points)
    assert sm.roi_boundary[rc[:, 1], rc[:, 0]].all()
    # the robot's observation cell is marked and the action transform lands near it
    gf = sm.frame.world_to_cell(pose[:2])
    assert sm.mp[gf[1], gf[0]] == 1
    back = sm.frame.obs_to_world(sm.frame.world_to_obs(pose[:2]))
    np.testing.assert_allclose(back, pose[:2], atol=1e-9)
