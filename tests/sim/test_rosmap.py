from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from compass.config import ConfigError
from compass.sim.embodiments import get_embodiment
from compass.sim.occupancy import occupancy_for
from compass.sim.rosmap import is_ros_map, load_ros_map
from compass.sim.scenes import make_scene
from compass.sim.semantics import SemanticClass

H, W, RES = 60, 80, 0.05
ORIGIN = (-1.0, 2.0)
# interior block near the TOP of the image: rows 5..14, cols 10..29
BLOCK_ROWS, BLOCK_COLS = slice(5, 15), slice(10, 30)
# its world centre: x = -1 + 20 * 0.05 = 0.0; y = 2 + (60 - 10) * 0.05 = 4.5
BLOCK_XY = (0.0, 4.5)
MIRROR_XY = (0.0, 2.0 + 10 * RES)  # same block if the rows were not flipped
FREE_XY = (1.5, 3.5)
DELETE = object()


def _image(unknown_patch: bool = False) -> np.ndarray:
    img = np.full((H, W), 254, dtype=np.uint8)  # free
    img[:2, :] = img[-2:, :] = img[:, :2] = img[:, -2:] = 0  # border
    img[BLOCK_ROWS, BLOCK_COLS] = 0
    if unknown_patch:
        img[40:50, 60:70] = 128  # unknown grey, rows 40..49 -> y in [2.5, 3.0], x in [2.0, 2.5]
    return img


def _write(tmp_path: Path, img: np.ndarray | None = None, name: str = "map.pgm", **fields):
    if img is None:
        img = _image()
    Image.fromarray(img).save(tmp_path / name)
    data = {
        "image": name,
        "resolution": RES,
        "origin": [ORIGIN[0], ORIGIN[1], 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    data.update(fields)
    data = {k: v for k, v in data.items() if v is not DELETE}
    path = tmp_path / "map.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _occ(scene, xy) -> bool:
    occ = occupancy_for(scene, get_embodiment("carter"))
    return bool(occ.is_occupied(np.array(xy, dtype=np.float64)))


def test_loads_merged_boxes_and_geometry(tmp_path):
    scene = load_ros_map(_write(tmp_path), height=2.0)
    n_occupied = int((_image() < 128).sum())
    assert n_occupied > 700
    assert scene.num_boxes <= 15  # 5 merged rectangles + 4 perimeter walls + floor
    assert scene.num_boxes * 20 < n_occupied
    xmin, ymin, xmax, ymax = scene.bounds
    assert (xmin, ymin) == pytest.approx(ORIGIN)
    assert (xmax, ymax) == pytest.approx((ORIGIN[0] + W * RES, ORIGIN[1] + H * RES))
    walls = scene.classes != SemanticClass.FLOOR
    assert np.all(scene.classes[walls] == SemanticClass.WALL)
    assert np.allclose(scene.sizes[walls, 2], 2.0)
    assert np.allclose(scene.z_ranges[walls, 0], 0.0)
    assert _occ(scene, BLOCK_XY)
    assert not _occ(scene, FREE_XY)


def test_row_flip_puts_top_rows_at_high_y(tmp_path):
    scene = load_ros_map(_write(tmp_path))
    assert _occ(scene, BLOCK_XY)
    assert not _occ(scene, MIRROR_XY)
    # the block's box spans exactly its pixels
    i = int(np.argmin(np.linalg.norm(scene.centers[:, :2] - np.array(BLOCK_XY), axis=1)))
    assert scene.centers[i, :2] == pytest.approx(BLOCK_XY, abs=1e-5)
    assert scene.sizes[i, :2] == pytest.approx((20 * RES, 10 * RES), abs=1e-5)


def test_negate_inverts(tmp_path):
    inverted = load_ros_map(_write(tmp_path, 255 - _image(), negate=1))
    assert _occ(inverted, BLOCK_XY)
    assert not _occ(inverted, FREE_XY)
    flipped = load_ros_map(_write(tmp_path, _image(), negate=1))
    assert not _occ(flipped, BLOCK_XY)
    assert _occ(flipped, FREE_XY)


def test_unknown_cells_are_occupied(tmp_path):
    scene = load_ros_map(_write(tmp_path, _image(unknown_patch=True)))
    assert _occ(scene, (2.25, 2.75))


def test_png_rgb_and_scale_alpha(tmp_path):
    rgb = np.repeat(_image()[..., None], 3, axis=2)
    scene = load_ros_map(_write(tmp_path, rgb, name="map.png"))
    assert _occ(scene, BLOCK_XY) and not _occ(scene, FREE_XY)
    rgba = np.concatenate([rgb, np.full((H, W, 1), 255, np.uint8)], axis=2)
    rgba[40:50, 60:70, 3] = 0  # transparent = unknown in scale mode
    scene = load_ros_map(_write(tmp_path, rgba, name="map.png", mode="scale"))
    assert _occ(scene, (2.25, 2.75)) and not _occ(scene, FREE_XY)


def test_make_scene_dispatches(tmp_path):
    path = _write(tmp_path)
    assert is_ros_map(path)
    boxes = tmp_path / "boxes.yaml"
    boxes.write_text(yaml.safe_dump({"bounds": [0, 0, 5, 5], "boxes": []}))
    assert not is_ros_map(boxes)
    assert not is_ros_map(tmp_path / "missing.yaml")
    scene = make_scene(str(path), np.random.default_rng(0))
    assert scene.name == "map"
    assert scene.num_boxes == load_ros_map(path).num_boxes
    assert _occ(scene, BLOCK_XY)


@pytest.mark.parametrize(
    ("fields", "match"),
    [
        ({"image": DELETE}, r"\.image: expected an image file name"),
        ({"image": 12}, r"\.image: expected an image file name"),
        ({"resolution": DELETE}, r"missing required field 'resolution'"),
        ({"resolution": "fine"}, r"\.resolution: expected a finite number"),
        ({"resolution": 0}, r"\.resolution: must be > 0"),
        ({"resolution": -0.05}, r"\.resolution: must be > 0"),
        ({"origin": DELETE}, r"\.origin: expected \[x, y, yaw\]"),
        ({"origin": [0.0, 0.0]}, r"\.origin: expected \[x, y, yaw\]"),
        ({"origin": ["a", 0.0, 0.0]}, r"\.origin: expected \[x, y, yaw\]"),
        ({"origin": [0.0, 0.0, 0.3]}, r"\.origin: .*rotated maps are unsupported"),
        ({"occupied_thresh": 1.5}, r"\.occupied_thresh: must be in \[0, 1\]"),
        ({"free_thresh": -0.1}, r"\.free_thresh: must be in \[0, 1\]"),
        ({"free_thresh": 0.9}, r"\.free_thresh: .* > occupied_thresh"),
        ({"negate": 2}, r"\.negate: expected 0 or 1"),
        ({"mode": "fancy"}, r"\.mode: expected one of"),
        ({"colour": 1}, r"unknown field 'colour'"),
    ],
)
def test_bad_fields(tmp_path, fields, match):
    path = _write(tmp_path, **fields)
    with pytest.raises(ConfigError, match=match) as err:
        load_ros_map(path)
    assert str(path) in str(err.value)
    assert "\n" not in str(err.value)


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="nope.yaml: file not found"):
        load_ros_map(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("image: [map.pgm\nresolution: 0.05\n")
    with pytest.raises(ConfigError, match="bad.yaml:.*malformed YAML"):
        load_ros_map(bad)
    listing = tmp_path / "list.yaml"
    listing.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="list.yaml: expected a mapping"):
        load_ros_map(listing)


def test_bad_images(tmp_path):
    path = _write(tmp_path, image="other.pgm")
    with pytest.raises(ConfigError, match=r"map.yaml\.image: image file not found: .*other.pgm"):
        load_ros_map(path)
    (tmp_path / "junk.pgm").write_bytes(b"this is not an image")
    path = _write(tmp_path, image="junk.pgm")
    with pytest.raises(ConfigError, match=r"map.yaml\.image: cannot read image .*junk.pgm"):
        load_ros_map(path)
    path = _write(tmp_path, np.zeros((H, W), np.uint8))
    with pytest.raises(ConfigError, match=r"map.yaml\.image: .*has no free cells"):
        load_ros_map(path)
    path = _write(tmp_path, np.full((H, W), 128, np.uint8))  # all unknown
    with pytest.raises(ConfigError, match=r"has no free cells"):
        load_ros_map(path)
