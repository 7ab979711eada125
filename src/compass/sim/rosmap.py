"""Load a ROS ``map_server`` occupancy map (``map.yaml`` + PGM/PNG image) as a ``Scene``.

Occupied pixels are extruded to wall boxes. To keep the box count small, runs of occupied
pixels in each row become one box, and identical runs in consecutive rows are merged into
rectangles (greedy), so a typical floor plan yields a few hundred boxes, not millions::

    from compass.sim.rosmap import load_ros_map
    scene = load_ros_map("maps/warehouse.yaml", height=2.0)
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, UnidentifiedImageError

from compass.config import ConfigError, load_yaml
from compass.sim.scenes.builder import Scene, SceneBuilder
from compass.sim.scenes.files import check_scene_size
from compass.sim.semantics import SemanticClass

_MODES = ("trinary", "scale", "raw")
_KNOWN = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode")


def is_ros_map(path: str | Path) -> bool:
    """Whether ``path`` is a ROS ``map_server`` map description.

    Args:
        path: A YAML file.

    Returns:
        True when the file parses to a mapping with ``image`` and ``resolution`` keys;
        False otherwise (including a missing or malformed file).

    """
    try:
        data = load_yaml(path)
    except ConfigError:
        return False
    return isinstance(data, dict) and "image" in data and "resolution" in data


def _number(data: dict[str, Any], key: str, where: str, default: float | None = None) -> float:
    value = data.get(key, default)
    if value is None:
        raise ConfigError(f"{where}: missing required field '{key}'")
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{where}.{key}: expected a finite number, got {value!r}")
    return float(value)


def _read_image(path: Path, where: str, mode: str) -> np.ndarray:
    """Grey values (H, W) in 0..255 as float; pixels that are transparent in scale mode are -1."""
    if not path.is_file():
        raise ConfigError(f"{where}.image: image file not found: {path}")
    try:
        with Image.open(path) as img:
            img.load()
            img_mode = img.mode
            has_alpha = img_mode in ("RGBA", "LA", "PA") or "transparency" in img.info
            plain = img_mode == "L" or img_mode.startswith(("I", "F"))
            rgba = np.asarray(img if plain else img.convert("RGBA"), dtype=np.float64)
    except (OSError, UnidentifiedImageError, ValueError) as err:
        raise ConfigError(f"{where}.image: cannot read image {path} ({err})") from err
    if img_mode != "L" and plain:
        raise ConfigError(f"{where}.image: unsupported {img_mode} image {path} (need 8-bit)")
    if img_mode == "L":
        return rgba
    grey = rgba[..., :3].mean(axis=2)
    if has_alpha and mode == "scale":
        grey[rgba[..., 3] < 255] = -1.0
    return grey


def _rectangles(occ: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Greedy cover of the True cells by (row0, row1, col0, col1) rectangles, ends exclusive."""
    rects: list[tuple[int, int, int, int]] = []
    active: dict[tuple[int, int], int] = {}  # (col0, col1) -> first row
    for r in range(occ.shape[0] + 1):
        runs: set[tuple[int, int]] = set()
        if r < occ.shape[0]:
            d = np.diff(np.concatenate(([0], occ[r].astype(np.int8), [0])))
            starts, ends = np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]
            runs = {(int(a), int(b)) for a, b in zip(starts, ends, strict=True)}
        for key in [k for k in active if k not in runs]:
            rects.append((active.pop(key), r, key[0], key[1]))
        for key in runs:
            active.setdefault(key, r)
    return rects


def load_ros_map(path: str | Path, height: float = 2.0) -> Scene:
    """Load a ROS ``map.yaml`` and its image as a scene of wall boxes.

    The YAML fields are ``image`` (path relative to the YAML's folder), ``resolution``
    (metres per pixel), ``origin`` ``[x, y, yaw]`` of the lower-left pixel, and the optional
    ``negate`` (0), ``occupied_thresh`` (0.65), ``free_thresh`` (0.196) and ``mode``
    (``trinary``, ``scale`` or ``raw``). A pixel of value v has occupancy
    p = (255 - v) / 255, or v / 255 with ``negate``; in ``raw`` mode p = v / 100, values
    over 100 meaning unknown. Cells with p > ``occupied_thresh`` are occupied; **unknown
    cells** (p between the thresholds, or transparent in ``scale`` mode) **are treated as
    occupied too**, so only cells with p < ``free_thresh`` are free.

    Args:
        path: The ``map.yaml`` file.
        height: Height in metres of the extruded wall boxes and perimeter walls.

    Returns:
        A scene whose bounds are the image extent in world coordinates, with one
        ``SemanticClass.WALL`` box per merged rectangle of occupied pixels, plus the
        perimeter walls and the floor.

    Raises:
        ConfigError: On a missing or malformed file, a missing or invalid field, a missing
            or unreadable image, a non-zero origin yaw (rotated maps are unsupported), or an
            image without free cells. The message names the file and the field.

    """
    path = Path(path)
    where = str(path)
    data = load_yaml(path)
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping with 'image', 'resolution', 'origin'")
    unknown = sorted(set(data) - set(_KNOWN))
    if unknown:
        raise ConfigError(f"{where}: unknown field '{unknown[0]}' (known: {', '.join(_KNOWN)})")
    if not height > 0:
        raise ConfigError(f"{where}: wall height must be > 0, got {height!r}")
    image = data.get("image")
    if not isinstance(image, str) or not image.strip():
        raise ConfigError(f"{where}.image: expected an image file name, got {image!r}")
    res = _number(data, "resolution", where)
    if res <= 0:
        raise ConfigError(f"{where}.resolution: must be > 0, got {res}")
    origin = data.get("origin")
    if (
        not isinstance(origin, list)
        or len(origin) != 3
        or any(isinstance(v, bool) or not isinstance(v, int | float) for v in origin)
        or not all(math.isfinite(v) for v in origin)
    ):
        raise ConfigError(f"{where}.origin: expected [x, y, yaw] (3 numbers), got {origin!r}")
    ox, oy, yaw = (float(v) for v in origin)
    if yaw != 0.0:
        raise ConfigError(f"{where}.origin: yaw {yaw} != 0; rotated maps are unsupported")
    occ_th = _number(data, "occupied_thresh", where, 0.65)
    free_th = _number(data, "free_thresh", where, 0.196)
    for key, th in (("occupied_thresh", occ_th), ("free_thresh", free_th)):
        if not 0.0 <= th <= 1.0:
            raise ConfigError(f"{where}.{key}: must be in [0, 1], got {th}")
    if free_th > occ_th:
        raise ConfigError(f"{where}.free_thresh: {free_th} > occupied_thresh {occ_th}")
    negate = data.get("negate", 0)
    if negate not in (0, 1) or isinstance(negate, float):
        raise ConfigError(f"{where}.negate: expected 0 or 1, got {negate!r}")
    mode = data.get("mode", "trinary")
    if mode not in _MODES:
        raise ConfigError(f"{where}.mode: expected one of {list(_MODES)}, got {mode!r}")

    grey = _read_image(path.parent / image, where, mode)
    unknown_px = grey < 0
    value = 255.0 - grey if negate else grey
    p = value / 100.0 if mode == "raw" else (255.0 - value) / 255.0
    free = (p < free_th) & ~unknown_px
    if mode == "raw":
        free &= value <= 100.0
    if not free.any():
        raise ConfigError(f"{where}.image: map {path.parent / image} has no free cells")

    h, w = free.shape
    check_scene_size((ox, oy, ox + w * res, oy + h * res), f"{where} ({w} x {h} cells of {res:g} m)")
    b = SceneBuilder((ox, oy, ox + w * res, oy + h * res), np.random.default_rng(0))
    for r0, r1, c0, c1 in _rectangles(~free):
        x0, x1 = ox + c0 * res, ox + c1 * res
        y0, y1 = oy + (h - r1) * res, oy + (h - r0) * res  # row 0 is the top of the image
        b.box(0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.0, x1 - x0, y1 - y0, height, SemanticClass.WALL)
    return b.build(path.stem, wall_height=height)
