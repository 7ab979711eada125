"""Deployment runtime: run an exported COMPASS policy on ONNX Runtime, no PyTorch needed.

``Navigator`` is the API a robot uses (and what ``compass play`` and the ROS 2 node in
``deploy/ros2`` drive)::

    nav = Navigator("g1.onnx", "g1")
    nav.set_goal((4.0, 2.0, 0.0))                  # x, y, yaw in the odometry frame
    nav.set_route(path_xy)                         # optional: a global planner's (K, 2) path
    cmd = nav.step(rgb, speed, robot_pose, stamp)  # every 0.1 s
    robot.send(cmd.vx, cmd.vy, cmd.wz) if cmd.ok else robot.stop(cmd.reason)

Without a route the model sees the straight line to the goal; with one, the rest of the
path cut into robot-frame segments exactly as in the simulator (``compass.sim.route``).
``set_goal`` clears the route; call ``set_route`` again after it and on every replan.

Every input is validated; an invalid one (wrong shape or dtype, out of range, NaN/Inf,
out-of-order or stale timestamp, no goal, a rejected route) gives a zero-velocity command
that says why, and ``step`` never raises (``set_goal`` / ``set_route`` raise ``ValueError``
on bad input, and the robot stops until it is replaced).
"""

from compass.runtime.navigator import Command, ModelInfo, Navigator, Status

__all__ = ["Command", "ModelInfo", "Navigator", "Status"]
