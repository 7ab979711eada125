"""``compass.sim.scenes``: procedural scene families and scene files, and their errors."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from compass.config import ConfigError
from compass.sim.scenes import SCENE_FAMILIES, load_scene_file, make_scene
from compass.sim.scenes.families import (
    BEND_GOAL_DISTANCE,
    BEND_SIDE,
    BEND_WIDTH,
    DETOUR_BOX,
    DETOUR_GOAL_DISTANCE,
    DETOUR_WIDTH,
)


def test_an_unknown_scene_name_is_refused():
    with pytest.raises(ConfigError, match="unknown scene 'moon_base'"):
        make_scene("moon_base", np.random.default_rng(0))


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


def test_every_bend_task_rounds_the_corner():
    """The controlled learner test's scene: at ``BEND_GOAL_DISTANCE`` no task stays in one arm."""
    from compass.sim.embodiments import get_embodiment
    from compass.sim.instances import make_pool
    from compass.sim.simcfg import SimCfg
    from compass.sim.tasks import sample_task

    cfg = SimCfg(scene="bend", embodiment="h1", pool_size=1, render=False)
    inst = make_pool(cfg, get_embodiment("h1"), 0).instances[0]
    rng = np.random.default_rng(0)
    block = BEND_SIDE - BEND_WIDTH
    for _ in range(200):
        task = sample_task(rng, inst, BEND_GOAL_DISTANCE)
        assert task is not None
        (sx, sy, _), (gx, gy, _) = task
        start_bottom, goal_bottom = sx < block, gx < block  # in the bottom arm, short of the corner
        start_right, goal_right = sy > BEND_WIDTH, gy > BEND_WIDTH  # in the right arm, past it
        assert (start_bottom and goal_right) or (start_right and goal_bottom), task


def test_every_detour_task_passes_a_box_the_map_misses():
    """The detour's box stands between start and goal, is never on the map where it stands, and
    leaves a gap the robot's route fits through on one side."""
    from compass.sim.embodiments import get_embodiment
    from compass.sim.instances import make_pool
    from compass.sim.occupancy import traversal_radius
    from compass.sim.simcfg import SimCfg
    from compass.sim.tasks import sample_task

    h1 = get_embodiment("h1")
    cfg = SimCfg(scene="detour", embodiment="h1", pool_size=4, render=False)
    rng = np.random.default_rng(0)
    for inst in make_pool(cfg, h1, 0).instances:
        box = inst.scene.object_ids >= 0
        assert box.sum() == 1 and inst.unmapped.tolist() == [0]  # one object, never mapped in place
        (bx, by, _), (_, width, _) = inst.scene.centers[box][0], inst.scene.sizes[box][0]
        assert width == DETOUR_BOX[1]
        gap = max(by - width / 2, DETOUR_WIDTH - (by + width / 2))
        assert gap >= 2 * traversal_radius(h1)  # the route has a way round on its wider side
        assert not np.array_equal(inst.map.occupied, inst.omap.occupied)  # the map and the world differ
        for _ in range(50):
            task = sample_task(rng, inst, DETOUR_GOAL_DISTANCE)
            assert task is not None
            (sx, _, _), (gx, _, _) = task
            assert (sx - bx) * (gx - bx) < 0, task  # start and goal on opposite sides of the box


def test_the_detour_mix_draws_the_training_families_and_the_detour_one_time_in_five():
    """``training_mix_detour``: the four training families and the detour, each about a fifth."""
    from collections import Counter

    rng = np.random.default_rng(0)
    names = Counter(make_scene("training_mix_detour", rng).name for _ in range(250))
    assert set(names) == {"warehouse_single_rack", "warehouse_multi_rack", "office", "lab", "detour"}
    assert 0.12 <= names["detour"] / 250 <= 0.28, names
