"""Deployment runtime: run an exported COMPASS policy on ONNX Runtime, no PyTorch needed.

``Navigator`` is the API a robot uses (and what ``compass play`` and the ROS 2 node in
``deploy/ros2`` drive)::

    nav = Navigator("g1.onnx", "g1")
    nav.set_goal((4.0, 2.0, 0.0))                  # x, y, yaw in the odometry frame
    cmd = nav.step(rgb, speed, robot_pose, stamp)  # every 0.1 s
    robot.send(cmd.vx, cmd.vy, cmd.wz) if cmd.ok else robot.stop(cmd.reason)

Every input is validated; an invalid one (wrong shape or dtype, out of range, NaN/Inf,
out-of-order or stale timestamp, no goal) gives a zero-velocity command that says why,
and ``step`` never raises.
"""

from compass.runtime.navigator import Command, ModelInfo, Navigator, Status

__all__ = ["Command", "ModelInfo", "Navigator", "Status"]
