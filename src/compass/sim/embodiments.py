"""Embodiment specs: size, footprint, camera mount, velocity limits and locomotion model.

An embodiment is pure data. The built-in robots live as YAML files in ``compass/sim/robots``;
a user's robot file loads the same way (see the README for the schema)::

    from compass.sim.embodiments import get_embodiment, load_embodiment
    h1 = get_embodiment("h1")
    mine = load_embodiment("my_robot.yaml")
"""

from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Literal

import numpy as np

from compass.config import ConfigError, from_dict, load_yaml

MAX_FOOTPRINT = 5.0
"""Largest footprint radius / length / width and camera offset, metres."""
MAX_SPEED = 10.0
"""Largest velocity limit, m/s."""
MAX_YAW_RATE = 2 * math.pi
"""Largest yaw-rate limit, rad/s."""


@dataclass(frozen=True)
class Footprint:
    """Robot outline on the ground plane, centred on the base frame."""

    shape: Literal["circle", "box"]
    radius: float = 0.0
    """Circle radius in metres (``shape: circle``)."""
    length: float = 0.0
    """Box extent along the robot's x (forward) axis in metres (``shape: box``)."""
    width: float = 0.0
    """Box extent along the robot's y (left) axis in metres (``shape: box``)."""

    def __post_init__(self) -> None:
        if self.shape == "circle" and self.radius <= 0:
            raise ValueError("footprint.radius must be > 0 for a circle")
        if self.shape == "box" and (self.length <= 0 or self.width <= 0):
            raise ValueError("footprint.length and footprint.width must be > 0 for a box")
        if min(self.radius, self.length, self.width) < 0:
            raise ValueError("footprint: radius, length and width must be >= 0")
        if max(self.radius, self.length, self.width) > MAX_FOOTPRINT:
            raise ValueError(f"footprint: radius, length and width must be <= {MAX_FOOTPRINT} m")

    @property
    def inscribed_radius(self) -> float:
        """Radius of the largest circle inside the footprint."""
        return self.radius if self.shape == "circle" else 0.5 * min(self.length, self.width)

    @property
    def half_width(self) -> float:
        """Half the footprint's extent across the robot (its y axis)."""
        return self.radius if self.shape == "circle" else 0.5 * self.width

    @property
    def circumscribed_radius(self) -> float:
        """Radius of the smallest circle around the footprint."""
        return self.radius if self.shape == "circle" else 0.5 * math.hypot(self.length, self.width)

    def sample_points(self, spacing: float) -> np.ndarray:
        """Points (P, 2) covering the footprint in the body frame, at most ``spacing`` apart."""
        half = (self.radius, self.radius) if self.shape == "circle" else (0.5 * self.length, 0.5 * self.width)
        nx = max(2, math.ceil(2 * half[0] / spacing) + 1)
        ny = max(2, math.ceil(2 * half[1] / spacing) + 1)
        xs, ys = np.meshgrid(np.linspace(-half[0], half[0], nx), np.linspace(-half[1], half[1], ny))
        pts = np.stack([xs.ravel(), ys.ravel()], axis=1)
        if self.shape == "circle":
            inside = np.hypot(pts[:, 0], pts[:, 1]) <= self.radius + 1e-9
            angles = np.linspace(0, 2 * np.pi, max(8, math.ceil(2 * np.pi * self.radius / spacing)))
            rim = self.radius * np.stack([np.cos(angles), np.sin(angles)], axis=1)
            pts = np.concatenate([pts[inside], rim])
        return pts.astype(np.float32)


@dataclass(frozen=True)
class CameraMount:
    """Where the camera sits on the robot base frame."""

    height: float
    """Optical centre above the ground, metres."""
    forward: float = 0.0
    """Offset ahead of the base centre, metres."""
    pitch_deg: float = 0.0
    """Downward pitch in degrees (positive looks down)."""

    def __post_init__(self) -> None:
        if abs(self.forward) > MAX_FOOTPRINT:
            raise ValueError(f"camera.forward must be within +-{MAX_FOOTPRINT} m of the base centre")
        if not -90.0 <= self.pitch_deg <= 90.0:
            raise ValueError(f"camera.pitch_deg must be in [-90, 90], got {self.pitch_deg}")


@dataclass(frozen=True)
class VelocityLimits:
    """Command limits: vx in [vx_min, vx_max] m/s, |vy| <= vy_max m/s, |wz| <= wz_max rad/s."""

    vx_max: float
    vy_max: float
    wz_max: float
    vx_min: float = -0.5

    def __post_init__(self) -> None:
        if self.vx_max <= 0 or self.vy_max < 0 or self.wz_max <= 0 or self.vx_min > 0:
            raise ValueError("limits: need vx_max > 0, vy_max >= 0, wz_max > 0, vx_min <= 0")
        if max(self.vx_max, self.vy_max, -self.vx_min) > MAX_SPEED or self.wz_max > MAX_YAW_RATE:
            raise ValueError(f"limits: speeds must be <= {MAX_SPEED} m/s and wz_max <= {MAX_YAW_RATE} rad/s")

    def as_array(self) -> np.ndarray:
        """Upper limits (3,) for (vx, vy, wz)."""
        return np.array([self.vx_max, self.vy_max, self.wz_max], dtype=np.float32)


@dataclass(frozen=True)
class LocomotionParams:
    """Parameters of the low-level controller model (``compass.sim.locomotion``).

    The robot's joint-level gait cannot run here, so its effect on a velocity command is
    modelled: clipping, a command delay, a first-order lag with acceleration limits,
    tracking noise, gait oscillation of body and camera, and falls when the commanded
    change exceeds what the gait can take.
    """

    lag_tau: float = 0.0
    """Time constant (s) of the first-order velocity response; 0 = immediate."""
    accel_limit: float = 100.0
    """Maximum linear acceleration, m/s^2."""
    ang_accel_limit: float = 100.0
    """Maximum yaw acceleration, rad/s^2."""
    command_delay_steps: int = 0
    """Control steps (0.1 s each) between a command and its effect."""
    tracking_noise: float = 0.0
    """Std of velocity tracking noise as a fraction of the current speed (plus 2% of limits)."""
    gait_frequency: float = 0.0
    """Step frequency in Hz at full speed (0 = no gait oscillation)."""
    bob_amplitude: float = 0.0
    """Vertical camera bob amplitude, metres."""
    sway_amplitude: float = 0.0
    """Lateral body/camera sway amplitude, metres."""
    yaw_wobble: float = 0.0
    """Camera yaw wobble amplitude, radians."""
    can_fall: bool = False
    """Whether the fall conditions below are active."""
    max_brake_decel: float = math.inf
    """A braking demand (|dv| / lag) above this (m/s^2) while moving makes the robot fall."""
    max_lateral_accel: float = math.inf
    """A sideways velocity demand (|dvy| / lag) above this (m/s^2) makes the robot fall."""
    max_centripetal: float = math.inf
    """Turning at speed: |vx * wz| above this (m/s^2) makes the robot fall."""

    def __post_init__(self) -> None:
        if self.lag_tau < 0 or self.command_delay_steps < 0 or self.tracking_noise < 0:
            raise ValueError("locomotion: lag_tau, command_delay_steps, tracking_noise must be >= 0")
        if self.accel_limit <= 0 or self.ang_accel_limit <= 0:
            raise ValueError("locomotion: acceleration limits must be > 0")
        if self.lag_tau > 5.0 or self.command_delay_steps > 50 or self.tracking_noise > 1.0:
            raise ValueError(
                "locomotion: need lag_tau <= 5 s, command_delay_steps <= 50, tracking_noise <= 1"
            )
        amplitudes = (self.gait_frequency, self.bob_amplitude, self.sway_amplitude, self.yaw_wobble)
        if min(amplitudes) < 0 or self.gait_frequency > 10.0 or max(amplitudes[1:]) > 1.0:
            raise ValueError(
                "locomotion: gait_frequency must be in [0, 10] Hz and bob, sway, yaw_wobble in [0, 1]"
            )
        if min(self.max_brake_decel, self.max_lateral_accel, self.max_centripetal) <= 0:
            raise ValueError("locomotion: fall thresholds must be > 0 (.inf: never)")


@dataclass(frozen=True)
class Embodiment:
    """One robot, as data."""

    name: str
    kind: Literal["wheeled", "humanoid", "quadruped", "other"]
    height: float
    """Top of the robot above the ground, metres: obstacles below this height block it."""
    footprint: Footprint
    camera: CameraMount
    limits: VelocityLimits
    locomotion: LocomotionParams = field(default_factory=LocomotionParams)
    ground_clearance: float = 0.02
    """Obstacles entirely below this height (e.g. floor markings) are ignored, metres."""
    description: str = ""

    def __post_init__(self) -> None:
        if not self.name:
            raise ValueError("name must not be empty")
        if not 0 < self.height <= 4.0:
            raise ValueError(f"height must be in (0, 4] m, got {self.height}")
        if not 0 < self.camera.height <= self.height + 0.5:
            raise ValueError("camera.height must be > 0 and near the robot's height")
        if not 0 <= self.ground_clearance < self.height:
            raise ValueError("ground_clearance must be in [0, height)")


_ROBOT_DIR = "robots"


def same_robot(wanted: str, entry: str) -> bool:
    """Whether ``wanted`` (a robot name or YAML path) names the robot ``entry`` was recorded as.

    The same name, the same YAML file (however its path is written), or a YAML robot's stem
    (a body's file is ``<name>.yaml``).
    """
    if wanted == entry:
        return True
    if not entry.endswith((".yaml", ".yml")):
        return False
    if wanted.endswith((".yaml", ".yml")):
        return Path(wanted).resolve() == Path(entry).resolve()
    return wanted == Path(entry).stem


def builtin_embodiments() -> list[str]:
    """Names of the embodiments shipped with the package."""
    root = resources.files("compass.sim").joinpath(_ROBOT_DIR)
    return sorted(p.name.removesuffix(".yaml") for p in root.iterdir() if p.name.endswith(".yaml"))


def embodiment_from_dict(data: object, where: str = "embodiment") -> Embodiment:
    """Build an ``Embodiment`` from parsed YAML, with errors naming the bad field."""
    return from_dict(Embodiment, data, where)


def load_embodiment(path: str | Path) -> Embodiment:
    """Load a robot description from a YAML file (schema: the ``Embodiment`` dataclass)."""
    return embodiment_from_dict(load_yaml(path), where=str(path))


def get_embodiment(name_or_path: str | Path) -> Embodiment:
    """A built-in embodiment by name, or a user's YAML file by path."""
    text = str(name_or_path)
    if text.endswith((".yaml", ".yml")) or Path(text).is_file():
        data = load_yaml(text)
        emb = embodiment_from_dict(data, where=text)
        _check_ranges(emb, data, text)
        return emb
    names = builtin_embodiments()
    if text not in names:
        raise ConfigError(f"unknown embodiment '{text}' (built-in: {', '.join(names)}; or a YAML path)")
    with resources.as_file(resources.files("compass.sim").joinpath(_ROBOT_DIR, f"{text}.yaml")) as p:
        return load_embodiment(p)


_WARNED: set[str] = set()


def stated(data: object, field: str) -> bool:
    """Whether parsed robot YAML gives ``field`` (dotted, e.g. ``locomotion.lag_tau``)."""
    for part in field.split("."):
        if not isinstance(data, dict) or part not in data:
            return False
        data = data[part]
    return True


def _check_ranges(emb: Embodiment, data: object, where: str) -> None:
    """Refuse a robot file giving a value beyond its kind's documented ranges, in one line.

    The line names the field and the range; with ``COMPASS_ALLOW_OUTSIDE_RANGES`` set, warn
    once and go on. Fields the file leaves out keep their defaults unchecked.
    """
    from compass.sim.bodies import ALLOW_OUTSIDE_ENV, outside_ranges  # bodies imports this module

    bad = outside_ranges(emb, lambda field: stated(data, field))
    if not bad:
        return
    more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
    if os.environ.get(ALLOW_OUTSIDE_ENV):
        if where not in _WARNED:
            _WARNED.add(where)
            print(
                f"warning: {where}: {bad[0]}{more}; the physical embedding reads it as the range's end",
                file=sys.stderr,
            )
        return
    raise ConfigError(
        f"{where}: {bad[0]}{more} (compass.sim.bodies.BODY_RANGES, what the generalists are trained on); "
        "`compass --allow-outside-ranges` goes on with a warning"
    )
