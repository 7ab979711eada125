"""Minimal ROS 2 node around ``compass.runtime.Navigator`` (NOT TESTED: no ROS 2 on our machines).

Topics, as the COMPASS authors' ``compass_inference`` node:

- in  ``image`` (sensor_msgs/Image: rgb8, bgr8, rgba8, bgra8 or mono8; resized to the
  model's image size)
- in  ``odom`` (nav_msgs/Odometry: pose in the odometry frame, body twist)
- in  ``goal_pose`` (geometry_msgs/PoseStamped, in the odometry frame; resets the memory
  and drops the route)
- in  ``route`` (nav_msgs/Path from a global planner, in the odometry frame; optional:
  without one the policy sees the straight line to the goal; publish it after the goal
  and on every replan)
- out ``cmd_vel`` (geometry_msgs/Twist: linear.x, linear.y, angular.z)

Every conversion is ``compass.runtime.messages`` (the code ``compass replay`` runs on bags,
tested there). A timer runs the policy at the model's control rate (10 Hz) on the newest
image, paired with the latest odometry whose stamp is not newer than the image's; the
image's stamp is the step's. Every invalid or stale input
makes ``Navigator.step`` return a zero command, which is published (the robot stops) and
logged with its reason. A route whose ``header.frame_id`` is not the odometry's is
rejected with a warning (the robot keeps its previous route); an invalid one (no poses,
NaN) makes the robot stop until a valid route or a new goal arrives. What this node wraps
is what ``tests/runtime/test_navigator.py`` and ``tests/runtime/test_navigator_route.py`` cover.

    ros2 run compass_navigator compass_navigator_node --ros-args \
        -p model:=/path/to/g1.onnx -p embodiment:=g1
"""

from __future__ import annotations

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from sensor_msgs.msg import Image

from compass.runtime import Navigator
from compass.runtime.messages import (
    MessageError,
    OdometryBuffer,
    image_to_rgb,
    odometry,
    path_to_route,
    pose_to_goal,
    stamp_seconds,
    twist_values,
)


class CompassNavigatorNode(Node):
    """Image + odometry + goal (+ route) in, cmd_vel out."""

    def __init__(self) -> None:
        super().__init__("compass_navigator")
        model = self.declare_parameter("model", "").value
        embodiment = self.declare_parameter("embodiment", "").value or None
        self.nav = Navigator(model, embodiment, max_gap_s=0.5)
        self.image: tuple[float, np.ndarray] | None = None
        self.odom = OdometryBuffer()
        self.odom_frame: str | None = None
        self.create_subscription(Image, "image", self._on_image, 1)
        self.create_subscription(Odometry, "odom", self._on_odom, 10)
        self.create_subscription(PoseStamped, "goal_pose", self._on_goal, 1)
        self.create_subscription(Path, "route", self._on_route, 1)
        self.cmd = self.create_publisher(Twist, "cmd_vel", 1)
        self.create_timer(1.0 / self.nav.info.control_hz, self._on_timer)

    def _on_image(self, msg: Image) -> None:
        try:
            self.image = (stamp_seconds(msg.header), image_to_rgb(msg, self.nav.info.image))
        except MessageError as err:
            self.image = None
            self.get_logger().warn(f"rejected image: {err}", throttle_duration_sec=2.0)

    def _on_odom(self, msg: Odometry) -> None:
        reading = odometry(msg)
        self.odom.add(reading)
        self.odom_frame = reading.frame

    def _on_goal(self, msg: PoseStamped) -> None:
        try:
            self.nav.set_goal(pose_to_goal(msg))
        except ValueError as err:
            self.get_logger().warn(f"rejected goal: {err}")

    def _on_route(self, msg: Path) -> None:
        if self.odom_frame is None:
            self.get_logger().warn("rejected route: no odometry yet (its frame is unknown)")
            return
        try:
            route = path_to_route(msg, self.odom_frame)
        except MessageError as err:  # wrong frame: keep the previous route
            self.get_logger().warn(f"rejected route: {err}")
            return
        try:
            self.nav.set_route(route)
        except ValueError as err:  # the navigator now stops until a valid route or goal
            self.get_logger().warn(f"rejected route: {err}")

    def _on_timer(self) -> None:
        twist = Twist()
        reading = self.odom.at(self.image[0]) if self.image is not None else None
        if self.image is None or reading is None:
            self.cmd.publish(twist)
            return
        stamp, rgb = self.image
        command = self.nav.step(rgb, reading.speed, reading.pose, stamp)
        if not command.ok:
            self.get_logger().info(f"stop: {command.reason}", throttle_duration_sec=2.0)
        (twist.linear.x, twist.linear.y, _), (_, _, twist.angular.z) = twist_values(command)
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
