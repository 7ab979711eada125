"""``compass.sim.embodiments``: built-in and user robot YAML files, and their errors."""

from __future__ import annotations

import pytest
import yaml

from compass.config import ConfigError
from compass.sim.embodiments import builtin_embodiments, get_embodiment, load_embodiment
from compass.sim.env import NavVecEnv
from compass.sim.simcfg import SimCfg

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


def test_an_unknown_embodiment_name_is_refused():
    with pytest.raises(ConfigError, match="unknown embodiment 'r2d2'"):
        get_embodiment("r2d2")


def test_numbers_in_exponent_form_are_numbers_and_inf_only_means_no_limit(tmp_path):
    path = tmp_path / "fast.yaml"
    text = yaml.safe_dump({**ROBOT, "locomotion": {"accel_limit": "1e9", "max_brake_decel": ".inf"}})
    path.write_text(text.replace("'1e9'", "1e9").replace("'.inf'", ".inf"))
    emb = load_embodiment(path)
    assert emb.locomotion.accel_limit == 1e9 and emb.locomotion.max_brake_decel == float("inf")
    path.write_text(yaml.safe_dump({**ROBOT, "locomotion": {"lag_tau": 0.1}}).replace("0.1", ".nan"))
    with pytest.raises(ConfigError, match="lag_tau: expected a finite number"):
        load_embodiment(path)
