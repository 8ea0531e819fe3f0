import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from maslam.slam.errors import InputError, MapFileError
from maslam.slam.grid import OccupancyGrid


def trinary(rng, shape=(23, 37)):
    return rng.choice(np.array([-1, 0, 100], np.int8), size=shape)


@pytest.mark.parametrize("mode", ["trinary", "raw"])
def test_pgm_yaml_round_trip(tmp_path, mode):
    rng = np.random.default_rng(0)
    data = trinary(rng) if mode == "trinary" else rng.integers(-1, 101, (19, 41)).astype(np.int8)
    g = OccupancyGrid(data, 0.05, np.array([-3.5, 2.25, 0.0]))
    path = g.save(tmp_path / "m.yaml", mode=mode)
    back = OccupancyGrid.load(path)
    assert back == g
    assert np.array_equal(back.data, data)


def test_pgm_orientation_top_row_is_max_y(tmp_path):
    d = np.zeros((4, 3), np.int8)
    d[3, 0] = 100  # highest row (max y) -> first image row
    OccupancyGrid(d, 1.0).save(tmp_path / "m.yaml")
    from PIL import Image

    img = np.asarray(Image.open(tmp_path / "m.pgm"))
    assert img[0, 0] == 0 and img[-1, 0] == 254


def test_map_server_thresholds_and_negate(tmp_path):
    from PIL import Image

    px = np.array([[0, 80, 205, 254, 255]], np.uint8)
    Image.fromarray(px).save(tmp_path / "a.pgm")
    (tmp_path / "a.yaml").write_text(
        "image: a.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    assert OccupancyGrid.load(tmp_path / "a.yaml").data.tolist() == [[100, 100, -1, 0, 0]]
    (tmp_path / "a.yaml").write_text(
        "image: a.pgm\nresolution: 0.1\norigin: [0, 0, 0]\nnegate: 1\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    assert OccupancyGrid.load(tmp_path / "a.yaml").data.tolist() == [[0, -1, 100, 100, 100]]


@settings(max_examples=100, deadline=None)
@given(
    st.floats(-50, 50),
    st.floats(-50, 50),
    st.floats(-np.pi, np.pi),
    st.floats(0.01, 1.0),
)
def test_world_cell_round_trip(ox, oy, yaw, res):
    g = OccupancyGrid(np.zeros((50, 70), np.int8), res, np.array([ox, oy, yaw]))
    rng = np.random.default_rng(3)
    ij = np.column_stack([rng.integers(0, 70, 40), rng.integers(0, 50, 40)])
    assert np.array_equal(g.world_to_cell(g.cell_to_world(ij)), ij)


def test_world_to_cell_known_values(box_grid):
    ij = box_grid.world_to_cell([[-1.0, -2.0], [-0.95, -1.95], [4.99, 1.99], [-1.01, 0]])
    assert ij.tolist() == [[0, 0], [0, 0], [59, 39], [-1, 20]]
    assert box_grid.in_bounds(ij).tolist() == [True, True, True, False]


def test_masks_partition(box_grid):
    g = box_grid.copy()
    g.data[5, 5] = -1
    g.data[6, 6] = 55
    assert g.unknown_mask().sum() == 1
    total = g.free_mask().sum() + g.occupied_mask().sum() + g.unknown_mask().sum()
    assert total == g.data.size - 1  # the uncertain 55 % cell is in none


@pytest.mark.parametrize(
    "data,res",
    [
        (np.array([[0, 101]]), 0.1),
        (np.array([[-2, 0]]), 0.1),
        (np.zeros((2, 2)), -0.1),
        (np.zeros((2, 2)), float("nan")),
        (np.zeros((0, 2)), 0.1),
        (np.zeros((2, 2), float), 0.1),
    ],
)
def test_invalid_grids(data, res):
    with pytest.raises(InputError):
        OccupancyGrid(data, res)


def test_yaml_pointing_elsewhere(tmp_path):
    (tmp_path / "m.yaml").write_text("image: nowhere.pgm\nresolution: 0.1\norigin: [0, 0, 0]\n")
    with pytest.raises(MapFileError, match="image"):
        OccupancyGrid.load(tmp_path / "m.yaml")


def test_yaml_missing_field(tmp_path):
    (tmp_path / "m.yaml").write_text("image: m.pgm\norigin: [0, 0, 0]\n")
    with pytest.raises(MapFileError, match="resolution"):
        OccupancyGrid.load(tmp_path / "m.yaml")


def test_png_rendering(tmp_path, box_grid):
    p = box_grid.save_png(tmp_path / "m.png")
    from PIL import Image

    img = np.asarray(Image.open(p))
    assert img.shape == (40, 60, 3)
    assert img[0, 0, 0] == 0 and img[20, 30, 0] == 255


def test_unsupported_image_mode(tmp_path):
    from PIL import Image

    Image.fromarray(np.zeros((4, 4), np.float32), mode="F").save(tmp_path / "f.tiff")
    with pytest.raises(MapFileError, match="unsupported image mode"):
        OccupancyGrid.from_image(tmp_path / "f.tiff", 0.1)


def test_real_willow_map(shared_data):
    g = OccupancyGrid.from_image(shared_data / "floorplans/willow_garage/willow-full.pgm", 0.1)
    assert g.shape == (526, 584)
    assert g.free_mask().sum() > 10000 and g.occupied_mask().sum() > 1000


def test_trinary_save_classifies_with_grid_thresholds(tmp_path):
    # A log-odds map seen once: 40 % leans free, 70 % occupied, 55 % uncertain.
    g = OccupancyGrid(np.array([[40, 70, 55, -1]], np.int8), 0.1)
    assert g.free_mask().tolist() == [[True, False, False, False]]
    back = OccupancyGrid.load(g.save(tmp_path / "m.yaml"))
    assert back.data.tolist() == [[0, 100, -1, -1]]
