import pytest

from maslam.eval.config import MaslamConfig, load_config
from maslam.slam.errors import ConfigError


def test_defaults_are_the_papers():
    c = load_config(env={})
    assert c.structure.roi_size == 4
    assert (c.structure.alpha, c.structure.beta) == (0.18, 1.0)
    assert (c.structure.map_rows, c.structure.map_cols) == (32, 64)
    assert c.decision.coverage_scale == 0.02 and c.decision.learning_rate == 2.5e-4
    assert c.planning.v_max == 0.45 and c.sim.lidar_range_m == 8.0


def test_yaml_and_env_precedence(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("sim:\n  lidar_beams: 180\n  seed: 4\n")
    c = load_config(p, env={"MASLAM__SIM__SEED": "7"})
    assert c.sim.lidar_beams == 180 and c.sim.seed == 7


def test_dump_round_trip(tmp_path):
    c = load_config(env={"MASLAM__STRUCTURE__ROI_SIZE": "8"})
    p = tmp_path / "dump.yaml"
    p.write_text(c.to_yaml())
    assert load_config(p, env={}) == c
    assert isinstance(c, MaslamConfig)


@pytest.mark.parametrize(
    "text,match",
    [
        ("sim: [1, 2\n", "invalid YAML at line"),
        ("sim:\n  lidar_beemz: 3\n", "sim.lidar_beemz"),
        ("planning:\n  v_max: -1\n", "planning.v_max"),
        ("- a\n- b\n", "mapping"),
        ("eval:\n  record: rosbag\n", "eval.record"),
    ],
)
def test_bad_config_names_file_and_field(tmp_path, text, match):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match) as e:
        load_config(p, env={})
    assert str(p) in str(e.value)


def test_missing_config_file(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "nope.yaml", env={})


def test_record_formats_are_the_bag_writers():
    assert load_config(None, env={}).eval.record == ""  # off by default
    for fmt in ("ros1", "ros2-mcap", "ros2-sqlite3"):
        assert load_config(None, env={"MASLAM__EVAL__RECORD": fmt}).eval.record == fmt
