"""ROS 2 messages in, the model's inputs out, and the command back: one home, no ROS, no torch.

Functions read messages by their field names only, so the same code converts ``rclpy``
messages (the ROS 2 node in ``deploy/ros2``) and ``rosbags`` messages (bag replay,
``compass replay``). Each returns its value or raises ``MessageError`` with a one-line
reason that names the topic's message and field.

- ``sensor_msgs/Image`` (rgb8, bgr8, rgba8, bgra8, mono8; any ``step`` padding) and
  ``sensor_msgs/CompressedImage`` (jpeg, png) -> (H, W, 3) uint8 RGB at the model's size
  (nearest-neighbour resize);
- ``nav_msgs/Odometry`` -> pose (x, y, yaw) in its frame, body velocity (vx, vy, wz) in
  ``child_frame_id``, stamp;
- ``nav_msgs/Path`` -> (K, 2) route poses, in the path's frame (must be the odometry's);
- ``geometry_msgs/PoseStamped`` -> goal (x, y, yaw);
- a ``Command`` -> ``geometry_msgs/Twist`` values.

Images and odometry arrive at different rates: ``OdometryBuffer.at(t)`` gives the latest
odometry whose stamp is not newer than the image's (an image is never paired with a pose
from after it was taken); an image older than every odometry kept gets none.
"""

from __future__ import annotations

import io
import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from compass.runtime.navigator import Command


class MessageError(ValueError):
    """A message cannot be converted; the text names the field and the reason."""


CHANNELS = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1}
"""Image encodings understood, with their channel counts (8 bits each)."""


def stamp_seconds(header: Any) -> float:
    """``header.stamp`` (sec + nanosec) as float seconds."""
    stamp = header.stamp
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def stamp_parts(t: float) -> tuple[int, int]:
    """Float seconds as (sec, nanosec) of a ``builtin_interfaces/Time``."""
    ns = int(round(t * 1e9))
    return ns // 1_000_000_000, ns % 1_000_000_000


def yaw_of(q: Any) -> float:
    """Yaw (rad) of a quaternion with fields x, y, z, w."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def quaternion_of(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``yaw`` about z."""
    return 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)


def resize_nearest(img: np.ndarray, height: int, width: int) -> np.ndarray:
    """Nearest-neighbour resize of an (H, W, C) image (a no-op at the right size)."""
    if img.shape[:2] == (height, width):
        return img
    rows = (np.arange(height) * img.shape[0] / height).astype(int)
    cols = (np.arange(width) * img.shape[1] / width).astype(int)
    return img[rows][:, cols]


def image_to_rgb(msg: Any, size: tuple[int, int]) -> np.ndarray:
    """``sensor_msgs/Image`` -> (H, W, 3) uint8 RGB of ``size`` (height, width)."""
    enc = str(msg.encoding).lower()
    if enc not in CHANNELS:
        raise MessageError(f"image.encoding: '{msg.encoding}' unsupported (use one of {', '.join(CHANNELS)})")
    h, w, c = int(msg.height), int(msg.width), CHANNELS[enc]
    step = int(msg.step)
    data = np.frombuffer(bytes(msg.data), np.uint8)
    if h < 1 or w < 1 or step < w * c or data.size < h * step:
        raise MessageError(f"image: {data.size} bytes do not hold {h}x{w} {enc} with step {step}")
    img = data[: h * step].reshape(h, step)[:, : w * c].reshape(h, w, c)
    if c == 1:
        img = np.repeat(img, 3, axis=2)
    elif enc.startswith("bgr"):
        img = img[..., 2::-1]
    return np.ascontiguousarray(resize_nearest(img[..., :3], *size))


def compressed_to_rgb(msg: Any, size: tuple[int, int]) -> np.ndarray:
    """``sensor_msgs/CompressedImage`` (jpeg / png) -> (H, W, 3) uint8 RGB of ``size``."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(bytes(msg.data))) as im:
            img = np.asarray(im.convert("RGB"))
    except (UnidentifiedImageError, OSError) as err:
        raise MessageError(f"compressed image: cannot decode '{msg.format}' data ({err})") from None
    return np.ascontiguousarray(resize_nearest(img, *size))


@dataclass(frozen=True)
class Odometry:
    """One odometry reading: pose in ``frame``, body velocity, stamp (s)."""

    stamp: float
    pose: np.ndarray
    """(3,) x m, y m, yaw rad in ``frame``."""
    speed: np.ndarray
    """(3,) vx m/s, vy m/s, wz rad/s in the robot's own frame."""
    frame: str


def odometry(msg: Any) -> Odometry:
    """``nav_msgs/Odometry`` -> ``Odometry`` (the twist is in ``child_frame_id``, the body)."""
    p, t = msg.pose.pose, msg.twist.twist
    pose = np.array([p.position.x, p.position.y, yaw_of(p.orientation)], dtype=np.float64)
    speed = np.array([t.linear.x, t.linear.y, t.angular.z], dtype=np.float64)
    return Odometry(stamp_seconds(msg.header), pose, speed, str(msg.header.frame_id))


def path_to_route(msg: Any, odom_frame: str | None) -> np.ndarray:
    """``nav_msgs/Path`` -> (K, 2) poses; refused unless it is in the odometry frame."""
    frame = str(msg.header.frame_id)
    if odom_frame is not None and frame != odom_frame:
        raise MessageError(f"route.header.frame_id: '{frame}' is not the odometry frame '{odom_frame}'")
    return np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses], dtype=np.float64).reshape(
        -1, 2
    )


def pose_to_goal(msg: Any) -> np.ndarray:
    """``geometry_msgs/PoseStamped`` -> (3,) goal x, y, yaw in its frame."""
    p = msg.pose
    return np.array([p.position.x, p.position.y, yaw_of(p.orientation)], dtype=np.float64)


def twist_values(command: Command) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """A ``Command`` as ``geometry_msgs/Twist`` (linear xyz, angular xyz)."""
    return (command.vx, command.vy, 0.0), (0.0, 0.0, command.wz)


class OdometryBuffer:
    """Recent odometry, to pair each image with the latest reading not newer than it."""

    def __init__(self, keep: int = 64):
        self.readings: deque[Odometry] = deque(maxlen=keep)

    def add(self, reading: Odometry) -> None:
        """Keep a reading (out-of-order ones are kept in stamp order)."""
        if self.readings and reading.stamp < self.readings[-1].stamp:
            items = sorted([*self.readings, reading], key=lambda r: r.stamp)
            self.readings = deque(items, maxlen=self.readings.maxlen)
        else:
            self.readings.append(reading)

    def at(self, stamp: float) -> Odometry | None:
        """The latest reading with a stamp <= ``stamp`` (None: none that old is kept)."""
        found = None
        for reading in self.readings:
            if reading.stamp <= stamp + 1e-9:
                found = reading
            else:
                break
        return found
