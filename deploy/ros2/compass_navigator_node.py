"""Minimal ROS 2 node around ``compass.runtime.Navigator`` (NOT TESTED: no ROS 2 on our machines).

Topics, as the COMPASS authors' ``compass_inference`` node:

- in  ``image`` (sensor_msgs/Image, rgb8 or bgr8, resized to the model's image size)
- in  ``odom`` (nav_msgs/Odometry: pose in the odometry frame, body twist)
- in  ``goal_pose`` (geometry_msgs/PoseStamped, in the odometry frame; resets the memory
  and drops the route)
- in  ``route`` (nav_msgs/Path from a global planner, in the odometry frame; optional:
  without one the policy sees the straight line to the goal; publish it after the goal
  and on every replan)
- out ``cmd_vel`` (geometry_msgs/Twist: linear.x, linear.y, angular.z)

A timer runs the policy at the model's control rate (10 Hz). Every invalid or stale input
makes ``Navigator.step`` return a zero command, which is published (the robot stops) and
logged with its reason. A route whose ``header.frame_id`` is not the odometry's is
rejected with a warning (the robot keeps its previous route); an invalid one (no poses,
NaN) makes the robot stop until a valid route or a new goal arrives. What this node wraps
is what ``tests/test_export.py`` and ``tests/test_navigator_route.py`` cover.

    ros2 run compass_navigator compass_navigator_node --ros-args \
        -p model:=/path/to/g1.onnx -p embodiment:=g1
"""

from __future__ import annotations

import math

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from sensor_msgs.msg import Image

from compass.runtime import Navigator


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _resize_nearest(img: np.ndarray, height: int, width: int) -> np.ndarray:
    rows = (np.arange(height) * img.shape[0] / height).astype(int)
    cols = (np.arange(width) * img.shape[1] / width).astype(int)
    return img[rows][:, cols]


class CompassNavigatorNode(Node):
    """Image + odometry + goal in, cmd_vel out."""

    def __init__(self) -> None:
        super().__init__("compass_navigator")
        model = self.declare_parameter("model", "").value
        embodiment = self.declare_parameter("embodiment", "").value or None
        self.nav = Navigator(model, embodiment, max_gap_s=0.5)
        self.rgb: np.ndarray | None = None
        self.odom: Odometry | None = None
        self.create_subscription(Image, "image", self._on_image, 1)
        self.create_subscription(Odometry, "odom", self._on_odom, 1)
        self.create_subscription(PoseStamped, "goal_pose", self._on_goal, 1)
        self.create_subscription(Path, "route", self._on_route, 1)
        self.cmd = self.create_publisher(Twist, "cmd_vel", 1)
        self.create_timer(1.0 / self.nav.info.control_hz, self._on_timer)

    def _on_image(self, msg: Image) -> None:
        img = np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.width, -1)[..., :3]
        if msg.encoding == "bgr8":
            img = img[..., ::-1]
        self.rgb = _resize_nearest(img, *self.nav.info.image)

    def _on_odom(self, msg: Odometry) -> None:
        self.odom = msg

    def _on_goal(self, msg: PoseStamped) -> None:
        p = msg.pose
        try:
            self.nav.set_goal((p.position.x, p.position.y, _yaw(p.orientation)))
        except ValueError as err:
            self.get_logger().warn(f"rejected goal: {err}")

    def _on_route(self, msg: Path) -> None:
        frame = self.odom.header.frame_id if self.odom is not None else None
        if frame is None:
            self.get_logger().warn("rejected route: no odometry yet (its frame is unknown)")
            return
        if msg.header.frame_id != frame:
            self.get_logger().warn(
                f"rejected route: frame '{msg.header.frame_id}' is not the odometry frame '{frame}'"
            )
            return
        xy = [(p.pose.position.x, p.pose.position.y) for p in msg.poses]
        try:
            self.nav.set_route(xy)
        except ValueError as err:  # the navigator now stops until a valid route or goal
            self.get_logger().warn(f"rejected route: {err}")

    def _on_timer(self) -> None:
        twist = Twist()
        if self.rgb is None or self.odom is None:
            self.cmd.publish(twist)
            return
        o = self.odom
        pose = (o.pose.pose.position.x, o.pose.pose.position.y, _yaw(o.pose.pose.orientation))
        speed = (o.twist.twist.linear.x, o.twist.twist.linear.y, o.twist.twist.angular.z)
        stamp = o.header.stamp.sec + 1e-9 * o.header.stamp.nanosec
        command = self.nav.step(self.rgb, speed, pose, stamp)
        if not command.ok:
            self.get_logger().info(f"stop: {command.reason}", throttle_duration_sec=2.0)
        twist.linear.x, twist.linear.y, twist.angular.z = command.vx, command.vy, command.wz
        self.cmd.publish(twist)


def main() -> None:
    """Spin the node."""
    rclpy.init()
    node = CompassNavigatorNode()
    try:
        rclpy.spin(node)
    finally:
        node.cmd.publish(Twist())
        node.destroy_node()
        rclpy.shutdown()


if __name__ == "__main__":
    main()
