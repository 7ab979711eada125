from __future__ import annotations

import numpy as np
import pytest
import yaml

from compass.config import ConfigError
from compass.sim.embodiments import builtin_embodiments, get_embodiment, load_embodiment
from compass.sim.env import NavVecEnv, SimCfg
from compass.sim.scenes import SCENE_FAMILIES, load_scene_file, make_scene

ROBOT = {
    "name": "my_bot",
    "kind": "wheeled",
    "height": 0.9,
    "footprint": {"shape": "circle", "radius": 0.3},
    "camera": {"height": 0.7},
    "limits": {"vx_max": 1.0, "vy_max": 0.0, "wz_max": 1.0},
}


def test_builtin_embodiments_load():
    assert builtin_embodiments() == ["carter", "digit", "g1", "h1", "spot"]
    h1, g1 = get_embodiment("h1"), get_embodiment("g1")
    assert h1.height == 1.8 and g1.height == 1.32
    assert get_embodiment("carter").footprint.shape == "box"


def test_user_robot_yaml_loads_like_builtins(tmp_path):
    path = tmp_path / "my_bot.yaml"
    path.write_text(yaml.safe_dump(ROBOT))
    bot = get_embodiment(str(path))
    assert bot.name == "my_bot" and bot.locomotion.lag_tau == 0.0
    env = NavVecEnv(SimCfg(num_envs=1, embodiment=str(path), scene="office", pool_size=1, render=False))
    env.reset()
    assert env.embodiment == bot


@pytest.mark.parametrize(
    ("patch", "message"),
    [
        ({"heigth": 1.0}, "unknown field 'heigth'"),
        ({"height": "tall"}, r"\.height: expected a number"),
        ({"footprint": {"shape": "triangle"}}, r"footprint\.shape: expected one of"),
        ({"footprint": {"shape": "circle", "radius": -1}}, "radius must be > 0"),
        ({"limits": {"vx_max": 1.0, "wz_max": 1.0}}, "missing required field 'vy_max'"),
        ({"locomotion": {"lag_tau": -0.1}}, "lag_tau"),
    ],
)
def test_malformed_robot_yaml_names_the_field(tmp_path, patch, message):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({**ROBOT, **patch}))
    with pytest.raises(ConfigError, match=message) as err:
        load_embodiment(path)
    assert "\n" not in str(err.value)


def test_robot_yaml_syntax_error(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("name: x\nfootprint: {shape: circle\n")
    with pytest.raises(ConfigError, match="malformed YAML"):
        load_embodiment(path)


def test_unknown_names():
    with pytest.raises(ConfigError, match="unknown embodiment 'r2d2'"):
        get_embodiment("r2d2")
    with pytest.raises(ConfigError, match="unknown scene 'moon_base'"):
        make_scene("moon_base", np.random.default_rng(0))
    with pytest.raises(ConfigError, match="unknown embodiment 'r2d2'"):
        NavVecEnv(SimCfg(num_envs=1, embodiment="r2d2"))
    with pytest.raises(ValueError, match="unknown reward term 'speed_bonus'"):
        SimCfg(reward_weights={"speed_bonus": 1.0})


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"bounds": [0, 0, 5]}, r"bounds: expected a list of 4 numbers"),
        ({"bounds": [0, 0, 5, 5], "boxes": "none"}, "boxes: expected a list"),
        ({"bounds": [5, 0, 0, 5], "boxes": []}, "need xmin < xmax"),
        (
            {"bounds": [0, 0, 5, 5], "boxes": [{"center": [1, 1], "size": [1, 1, 1]}]},
            r"boxes\[0\]\.center",
        ),
        (
            {"bounds": [0, 0, 5, 5], "boxes": [{"center": [1, 1, 1], "size": [1, 0, 1]}]},
            "extents must be > 0",
        ),
        (
            {
                "bounds": [0, 0, 5, 5],
                "boxes": [{"center": [1, 1, 1], "size": [1, 1, 1], "class": "lava"}],
            },
            "unknown class 'lava'",
        ),
        ({"bounds": [0, 0, 5, 5], "boxes": [], "walls": 1}, "unknown field 'walls'"),
    ],
)
def test_malformed_scene_file_names_the_field(tmp_path, data, message):
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=message):
        load_scene_file(path)


def test_scene_json_syntax_error(tmp_path):
    path = tmp_path / "scene.json"
    path.write_text('{"bounds": [0, 0, 5, 5], "boxes": [}')
    with pytest.raises(ConfigError, match="malformed JSON"):
        load_scene_file(path)


@pytest.mark.parametrize("family", sorted(SCENE_FAMILIES))
def test_families_are_seeded_and_sized(family):
    a = make_scene(family, np.random.default_rng(4))
    b = make_scene(family, np.random.default_rng(4))
    assert np.array_equal(a.centers, b.centers) and np.array_equal(a.classes, b.classes)
    xmin, ymin, xmax, ymax = a.bounds
    expected = {
        "warehouse_single_rack": (24, 38),
        "warehouse_multi_rack": (24, 38),
        "office": (10, 10),
        "combined": (30, 38),
    }
    if family in expected:
        assert (xmax - xmin, ymax - ymin) == expected[family]


def test_racks_have_floating_shelves_with_open_space_below():
    s = make_scene("warehouse_multi_rack", np.random.default_rng(0))
    zr = s.z_ranges
    shelves = (s.classes == 3) & (zr[:, 0] >= 1.4) & (zr[:, 0] <= 1.5)
    assert shelves.sum() > 10


def test_numbers_in_exponent_form_are_numbers_and_inf_only_means_no_limit(tmp_path):
    from compass.config import parse_yaml

    assert parse_yaml("a: 1e9\nb: -2E-3\nc: 3\nd: .5\ne: name") == {
        "a": 1e9,
        "b": -0.002,
        "c": 3,
        "d": 0.5,
        "e": "name",
    }
    path = tmp_path / "fast.yaml"
    text = yaml.safe_dump({**ROBOT, "locomotion": {"accel_limit": "1e9", "max_brake_decel": ".inf"}})
    path.write_text(text.replace("'1e9'", "1e9").replace("'.inf'", ".inf"))
    emb = load_embodiment(path)
    assert emb.locomotion.accel_limit == 1e9 and emb.locomotion.max_brake_decel == float("inf")
    path.write_text(yaml.safe_dump({**ROBOT, "locomotion": {"lag_tau": 0.1}}).replace("0.1", ".nan"))
    with pytest.raises(ConfigError, match="lag_tau: expected a finite number"):
        load_embodiment(path)


def test_an_evaluation_cell_label_names_a_scene_file_by_its_name():
    from compass.eval.evaluate import cell_label

    assert cell_label("h1", "office") == "eval h1/office"
    assert cell_label("/robots/my_bot.yaml", "/maps/floor2.yaml") == "eval my_bot/floor2.yaml"
