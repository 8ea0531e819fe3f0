"""Worlds: built-ins, our file format, the real floor-plan loaders and bad inputs."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml
from _simworlds import box_world

from maslam.sim.errors import WorldError
from maslam.sim.generator import BUILTIN_RECIPES, FLAVOURS, generate_office
from maslam.sim.worlds import (
    BUILTIN_WORLDS,
    load_world,
    save_world,
    world_flavour,
    world_from_dict,
)


def one_line_error(exc: pytest.ExceptionInfo, *needles: str) -> str:
    msg = str(exc.value)
    assert "\n" not in msg
    for n in needles:
        assert n in msg, msg
    return msg


@pytest.mark.parametrize("name", BUILTIN_WORLDS)
def test_builtin_worlds_have_paper_sized_explorable_area(name):
    w = load_world(name)
    assert w.name == name
    assert 400.0 <= w.explorable_area_m2 <= 520.0
    # the area is computed from the mask, not typed in
    assert w.explorable_area_m2 == pytest.approx(
        np.count_nonzero(w.explorable_mask) * w.grid.resolution**2
    )
    assert w.explorable_mask.shape == w.grid.data.shape
    assert not np.any(w.explorable_mask & ~w.grid.free_mask())
    assert w.grid.data[0, 0] == -1  # outside the building is unknown
    assert w.robot_radius_m == 0.25
    assert w.segments.shape[1] == 4 and len(w.segments) > 4


def test_builtin_files_are_what_the_generator_makes():
    for name, (flavour, seed, target, _) in BUILTIN_RECIPES.items():
        w = load_world(name)
        gen = w.meta["generator"]
        assert (gen["flavour"], gen["seed"], gen["target_area_m2"]) == (flavour, seed, target)
    from maslam.sim.generator import generate_builtin

    for name in BUILTIN_WORLDS:
        regenerated = generate_builtin(name)
        shipped = load_world(name)
        np.testing.assert_allclose(regenerated.segments, shipped.segments, atol=1e-4)
        assert regenerated.grid == shipped.grid


def test_unknown_world_name_lists_the_builtins():
    with pytest.raises(WorldError) as e:
        load_world("env9")
    one_line_error(e, "env9", "env1, env2, env3, env4")


@pytest.mark.parametrize("flavour", sorted(FLAVOURS))
def test_generator_is_seeded_and_sized(flavour):
    a = generate_office(11, 150.0, flavour=flavour)
    b = generate_office(11, 150.0, flavour=flavour)
    c = generate_office(12, 150.0, flavour=flavour)
    np.testing.assert_array_equal(a.grid.data, b.grid.data)
    assert not (a.grid.shape == c.grid.shape and np.array_equal(a.grid.data, c.grid.data))
    assert abs(a.explorable_area_m2 - 150.0) / 150.0 < 0.1


@pytest.mark.parametrize("seed", [359, 1767])
def test_generator_fits_a_door_as_wide_as_the_shared_wall(seed):
    """Two offices whose widest door filled its shared wall exactly, so that the door
    centre's range was empty by a rounding error (found collecting branch labels over
    5000 offices, session 25); they generate, and their doors are within the range."""
    w = generate_office(seed, 300.0, flavour="clustered")
    assert abs(w.explorable_area_m2 - 300.0) / 300.0 < 0.1
    assert w.explorable_mask[tuple(w.grid.world_to_cell(w.start[None, :2])[0][::-1])]


@pytest.mark.parametrize("name", BUILTIN_WORLDS)
def test_builtin_doors_are_08_to_12_m(name):
    """Every gap between collinear wall pieces (square caps) under 1.25 m is a door."""
    w = load_world(name)
    t = w.wall_thickness_m
    gaps = []
    for s0 in w.segments:
        for s1 in w.segments:
            if s0[0] == s0[2] == s1[0] == s1[2] and s1[1] > s0[3]:  # vertical, s1 above
                gaps.append(s1[1] - s0[3] - t)
            if s0[1] == s0[3] == s1[1] == s1[3] and s1[0] > s0[2]:
                gaps.append(s1[0] - s0[2] - t)
    doors = [g for g in gaps if g < 1.25]
    assert len(doors) >= 3
    assert min(doors) >= 0.8 - 1e-6


def test_world_file_round_trip(tmp_path):
    w = box_world()
    for suffix in (".yaml", ".json"):
        p = save_world(w, tmp_path / f"box{suffix}")
        back = load_world(p)
        assert back.grid == w.grid
        assert back.explorable_area_m2 == pytest.approx(w.explorable_area_m2)
    # 5.8 m x 3.8 m of free room
    assert w.explorable_area_m2 == pytest.approx(5.8 * 3.8, rel=0.03)


def test_world_flavour_reads_the_generator_header(tmp_path):
    # the built-ins say which generator flavour made them
    assert [world_flavour(n) for n in BUILTIN_WORLDS] == [
        BUILTIN_RECIPES[n][0] for n in BUILTIN_WORLDS
    ]
    for flavour in ("dense", "corridors"):
        w = generate_office(5, target_area_m2=120.0, flavour=flavour)
        p = save_world(w, tmp_path / f"{flavour}.yaml")
        assert world_flavour(p) == world_flavour(str(p)) == flavour
    # hand-made worlds, other formats and missing files have none
    assert world_flavour(save_world(box_world(), tmp_path / "box.yaml")) is None
    assert world_flavour(save_world(box_world(), tmp_path / "box.json")) is None
    assert world_flavour(tmp_path / "missing.yaml") is None


def test_obstacles_and_free_space_polygon(tmp_path):
    doc = {
        "name": "obst",
        "walls": [[0, 0, 6, 0], [6, 0, 6, 4], [6, 4, 0, 4], [0, 4, 0, 0]],
        "obstacles": [
            {"type": "box", "center": [4.0, 2.0], "size": [1.0, 1.0]},
            {"type": "circle", "center": [2.0, 3.0], "radius": 0.3},
        ],
        "start": [1.0, 1.0, 0.0],
    }
    w = world_from_dict(doc, where="obst.yaml")
    base = box_world().explorable_area_m2
    assert base - 1.5 < w.explorable_area_m2 < base - 1.0
    assert len(w.solid_boxes()) == 5 and len(w.circles) == 1


# ----------------------------------------------------------- real floor plans
def test_houseexpo_loader(shared_data):
    files = sorted((shared_data / "floorplans" / "houseexpo").glob("*.json"))
    w = load_world(files[0])
    assert w.explorable_area_m2 > 20.0
    assert w.name.startswith("houseexpo-")
    assert w.grid.free_mask().sum() * 0.01 >= w.explorable_area_m2 - 1e-6


def test_pgm_image_loader(shared_data):
    pgm = shared_data / "floorplans" / "willow_garage" / "willow-full.pgm"
    w = load_world(pgm, resolution=0.1)
    assert w.grid.shape == (526, 584)
    assert w.explorable_area_m2 > 100.0


def test_map_server_yaml_loader(shared_data, tmp_path):
    pgm = shared_data / "floorplans" / "willow_garage" / "willow-full.pgm"
    y = tmp_path / "willow.yaml"
    y.write_text(
        yaml.safe_dump({"image": str(pgm), "resolution": 0.1, "origin": [-5.0, -3.0, 0.0]})
    )
    w = load_world(y)
    assert w.grid.origin[0] == -5.0
    assert w.explorable_area_m2 > 100.0
    assert w.explorable_area_m2 == pytest.approx(load_world(pgm, resolution=0.1).explorable_area_m2)


def test_kth_npy_loader(shared_data):
    npy = shared_data / "floorplans" / "kth" / "50052750" / "occ_map.npy"
    w = load_world(npy, resolution=0.1)
    assert w.grid.shape == (652, 856)
    assert w.explorable_area_m2 > 100.0
    assert np.any(w.grid.unknown_mask())  # outside the building


def test_png_loader_and_its_start(tmp_path):
    from PIL import Image

    px = np.full((40, 60), 254, np.uint8)
    px[[0, -1], :] = 0
    px[:, [0, -1]] = 0
    Image.fromarray(px).save(tmp_path / "room.png")
    w = load_world(tmp_path / "room.png", resolution=0.1)
    assert w.explorable_area_m2 == pytest.approx(5.8 * 3.8, rel=0.03)
    assert w.is_free_pose(w.start)


# -------------------------------------------------------------------- bad input
def test_bad_start_inside_wall(tmp_path):
    p = tmp_path / "w.yaml"
    p.write_text(
        yaml.safe_dump(
            {
                "walls": [[0, 0, 6, 0], [6, 0, 6, 4], [6, 4, 0, 4], [0, 4, 0, 0]],
                "start": [6.0, 2.0, 0.0],
            }
        )
    )
    with pytest.raises(WorldError) as e:
        load_world(p)
    one_line_error(e, str(p), "inside a wall")


def test_bad_no_free_space_around_start(tmp_path):
    p = tmp_path / "closet.yaml"
    # a 0.3 m wide closet inside a room: the 0.25 m robot cannot stand in it
    walls = [
        [0, 0, 6, 0],
        [6, 0, 6, 4],
        [6, 4, 0, 4],
        [0, 4, 0, 0],
        [2.0, 1.0, 2.0, 3.0],
        [2.5, 1.0, 2.5, 3.0],
        [2.0, 1.0, 2.5, 1.0],
        [2.0, 3.0, 2.5, 3.0],
    ]
    p.write_text(yaml.safe_dump({"walls": walls, "start": [2.25, 2.0, 0.0]}))
    with pytest.raises(WorldError) as e:
        load_world(p)
    one_line_error(e, str(p), "no free space around the start")


def test_bad_image_mode(tmp_path):
    from PIL import Image

    p = tmp_path / "cmyk.jpg"
    Image.new("CMYK", (20, 20)).save(p)
    with pytest.raises(WorldError) as e:
        load_world(p, resolution=0.1)
    one_line_error(e, str(p), "unsupported image mode")


def test_bad_houseexpo_missing_key(tmp_path):
    p = tmp_path / "h.json"
    p.write_text(json.dumps({"id": "x", "bbox": {"min": [0, 0], "max": [5, 5]}}))
    with pytest.raises(WorldError) as e:
        load_world(p)
    one_line_error(e, str(p), "missing key 'verts'")


@pytest.mark.parametrize("res", [-0.1, 0.0, math.nan])
def test_bad_resolution(tmp_path, res):
    from PIL import Image

    img = tmp_path / "m.png"
    Image.fromarray(np.full((10, 10), 254, np.uint8)).save(img)
    with pytest.raises(WorldError) as e:
        load_world(img, resolution=res)
    one_line_error(e, str(img), "resolution must be > 0")
    p = tmp_path / "neg.yaml"
    p.write_text(yaml.safe_dump({"walls": [[0, 0, 6, 0]], "start": [1, 1, 0], "resolution": res}))
    with pytest.raises(WorldError) as e2:
        load_world(p)
    one_line_error(e2, str(p), "resolution must be > 0")


def test_bad_inputs_misc(tmp_path):
    with pytest.raises(WorldError) as e:
        load_world(tmp_path / "missing.yaml")
    one_line_error(e, "not found")
    img = tmp_path / "m.png"
    img.write_bytes(b"")
    with pytest.raises(WorldError) as e:
        load_world(tmp_path / "m.npy", resolution=0.1)
    p = tmp_path / "x.npy"
    np.save(p, np.zeros((3, 3, 3), np.uint8))
    with pytest.raises(WorldError) as e:
        load_world(p, resolution=0.1)
    one_line_error(e, str(p), "2D")
    with pytest.raises(WorldError) as e:
        load_world(p)
    one_line_error(e, str(p), "needs a resolution")
    q = tmp_path / "bad.yaml"
    q.write_text("walls: [[0, 0, 1]]\nstart: [0, 0, 0]\n")
    with pytest.raises(WorldError) as e:
        load_world(q)
    one_line_error(e, str(q), "walls")


def test_unknown_cells_of_a_raster_map_become_visible_walls_or_free_specks() -> None:
    from maslam.sim.worlds import solidify_unknown
    from maslam.slam.grid import OccupancyGrid

    d = np.zeros((20, 20), dtype=np.int8)
    d[[0, -1], :] = 100
    d[:, [0, -1]] = 100
    d[5, 5:7] = -1  # a 2-cell speck inside free space: map noise
    d[10:16, 10:16] = -1  # a 6 x 6 unobserved patch
    g = solidify_unknown(OccupancyGrid(d, 0.1, np.zeros(3)))
    assert (g.data[5, 5:7] == 0).all()  # the speck is free
    ring = np.zeros((20, 20), dtype=bool)
    ring[10:16, 10:16] = True
    ring[11:15, 11:15] = False
    assert (g.data[ring] == 100).all()  # its skin next to free space is a wall now
    assert (g.data[11:15, 11:15] == -1).all()  # behind the skin it stays unknown
    # no non-free cell next to free space is left that a lidar would not hit
    free = g.free_mask()
    from scipy import ndimage

    beside = ndimage.binary_dilation(free, structure=np.ones((3, 3), dtype=bool))
    assert not (beside & g.unknown_mask()).any()
