"""Scene files: a box list in YAML or JSON (``load_scene_file``), and the size every scene must fit.

``scene_from_dict`` holds the schema; ``check_scene_size`` is shared with ROS maps
(``compass.sim.rosmap``), which load through the same builder.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from compass.config import ConfigError, load_yaml
from compass.sim.scenes.builder import Scene, SceneBuilder
from compass.sim.semantics import SemanticClass

C = SemanticClass

_CLASS_NAMES = {c.name.lower(): c for c in SemanticClass}

MOVABLE_CLASSES = (C.LOW_OBSTACLE, C.PERSON_CART)
"""Classes whose boxes in a scene file are movable objects (maps may miss them)."""


MAX_SCENE_SIDE = 200.0
"""Largest scene side, metres. At the simulator's 5 cm cells a 200 m side is 4,000 cells, and
each scene instance keeps several grids of it per robot (about 0.2 GB at 200 x 200 m)."""


def check_scene_size(bounds: Sequence[float], where: str) -> None:
    """Refuse, in one line, a scene too large for the simulator's grids."""
    w, h = bounds[2] - bounds[0], bounds[3] - bounds[1]
    if max(w, h) > MAX_SCENE_SIDE:
        raise ConfigError(
            f"{where}: the scene is {w:g} x {h:g} m; the simulator takes scenes up to "
            f"{MAX_SCENE_SIDE:g} m a side (5 cm occupancy cells); crop or split the map"
        )


def scene_from_dict(data: object, where: str) -> Scene:
    """Build a scene from ``{name, bounds: [xmin, ymin, xmax, ymax], boxes: [...]}``.

    Each box: ``{center: [x, y, z], size: [sx, sy, sz], class: rack, yaw: 0.0,
    color: [r, g, b]}``; ``yaw`` and ``color`` are optional. Walls around the bounds and the
    floor are added. Boxes of a ``MOVABLE_CLASSES`` class are each a movable object.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping with 'bounds' and 'boxes'")
    unknown = sorted(set(data) - {"name", "bounds", "boxes"})
    if unknown:
        raise ConfigError(f"{where}: unknown field '{unknown[0]}' (known: name, bounds, boxes)")
    bounds = _floats(data.get("bounds"), 4, f"{where}.bounds")
    if bounds[2] <= bounds[0] or bounds[3] <= bounds[1]:
        raise ConfigError(f"{where}.bounds: need xmin < xmax and ymin < ymax")
    check_scene_size(bounds, f"{where}.bounds")
    boxes = data.get("boxes")
    if not isinstance(boxes, list):
        raise ConfigError(f"{where}.boxes: expected a list of boxes")
    b = SceneBuilder((bounds[0], bounds[1], bounds[2], bounds[3]), np.random.default_rng(0))
    for i, box in enumerate(boxes):
        w = f"{where}.boxes[{i}]"
        if not isinstance(box, dict):
            raise ConfigError(f"{w}: expected a mapping")
        unknown = sorted(set(box) - {"center", "size", "class", "yaw", "color"})
        if unknown:
            raise ConfigError(f"{w}: unknown field '{unknown[0]}'")
        c = _floats(box.get("center"), 3, f"{w}.center")
        s = _floats(box.get("size"), 3, f"{w}.size")
        if min(s) <= 0:
            raise ConfigError(f"{w}.size: all extents must be > 0")
        cls_name = str(box.get("class", "other")).lower()
        if cls_name not in _CLASS_NAMES:
            raise ConfigError(f"{w}.class: unknown class '{cls_name}' (known: {', '.join(_CLASS_NAMES)})")
        yaw = _floats([box.get("yaw", 0.0)], 1, f"{w}.yaw")[0]
        color = tuple(_floats(box["color"], 3, f"{w}.color")) if "color" in box else None
        cls = _CLASS_NAMES[cls_name]
        with b.movable() if cls in MOVABLE_CLASSES else contextlib.nullcontext():
            b.box(c[0], c[1], c[2] - s[2] / 2, s[0], s[1], s[2], cls, yaw, color)  # type: ignore[arg-type]
    return b.build(str(data.get("name", Path(where).stem)))


def _floats(value: object, n: int, where: str) -> list[float]:
    if not isinstance(value, list | tuple) or len(value) != n:
        raise ConfigError(f"{where}: expected a list of {n} numbers, got {value!r}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
            raise ConfigError(f"{where}: expected finite numbers, got {value!r}")
        out.append(float(v))
    return out


def load_scene_file(path: str | Path) -> Scene:
    """Load a box-list scene from YAML or JSON (see ``scene_from_dict`` for the schema)."""
    path = Path(path)
    if path.suffix == ".json":
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as err:
            raise ConfigError(f"{path}: malformed JSON (line {err.lineno}: {err.msg})") from err
    else:
        data = load_yaml(path)
    return scene_from_dict(data, str(path))
