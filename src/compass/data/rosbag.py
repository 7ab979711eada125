"""ROS 2 bags from the simulator, and bag replay through ``Navigator`` as the ROS 2 node runs it.

``record_sim_bag`` drives one simulated robot (with an exported model through
``Navigator``, as ``compass play`` does, or with the teacher) and writes what the robot
would publish, as one ``.mcap`` file (opens in Foxglove; rosbags and ``ros2 bag`` read it):

====================  ============================  ==========================================
topic                 type                          what
====================  ============================  ==========================================
``/camera/image_raw``  ``sensor_msgs/Image`` rgb8   the camera, 10 Hz, frame ``camera``
``/odom``              ``nav_msgs/Odometry``        pose in ``odom``, body twist in
                                                    ``base_link``; 20 Hz (every image's time
                                                    and half a step later, extrapolated)
``/goal_pose``         ``geometry_msgs/PoseStamped`` each new goal, in ``odom``
``/route``             ``nav_msgs/Path``            each plan of the global planner, in ``odom``
``/cmd_vel``           ``geometry_msgs/TwistStamped`` the command that drove the robot
====================  ============================  ==========================================

The simulator's scene frame is the odometry frame. ``replay_bag`` feeds a bag through
``Navigator`` with the conversions of ``compass.runtime.messages`` (what the ROS 2 node
uses): goals and routes as they come, each image paired with the latest odometry not newer
than it, and writes ``/cmd_vel`` (TwistStamped, stamped as the image) plus
``/cmd_vel/status`` (``std_msgs/String``: ``ok`` or why the robot was stopped).
"""

from __future__ import annotations

import contextlib
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from compass.config import ConfigError
from compass.files import atomic_output
from compass.runtime.messages import (
    MessageError,
    OdometryBuffer,
    compressed_to_rgb,
    image_to_rgb,
    odometry,
    path_to_route,
    pose_to_goal,
    quaternion_of,
    stamp_parts,
    stamp_seconds,
    twist_values,
)

TOPICS = {
    "image": "/camera/image_raw",
    "odom": "/odom",
    "goal": "/goal_pose",
    "route": "/route",
    "cmd": "/cmd_vel",
    "status": "/cmd_vel/status",
}
TYPES = {
    "image": "sensor_msgs/msg/Image",
    "odom": "nav_msgs/msg/Odometry",
    "goal": "geometry_msgs/msg/PoseStamped",
    "route": "nav_msgs/msg/Path",
    "cmd": "geometry_msgs/msg/TwistStamped",
    "status": "std_msgs/msg/String",
}
ODOM_FRAME, BASE_FRAME, CAMERA_FRAME = "odom", "base_link", "camera"


class BagError(ConfigError):
    """A bag cannot be read or lacks what replay needs."""


def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


class _Messages:
    """Builders of the typed messages written to bags."""

    def __init__(self) -> None:
        self.ts = _typestore()
        t = self.ts.types
        self.Header, self.Time = t["std_msgs/msg/Header"], t["builtin_interfaces/msg/Time"]
        self.Pose, self.Point, self.Quat = t["geometry_msgs/msg/Pose"], t["geometry_msgs/msg/Point"], t["geometry_msgs/msg/Quaternion"]  # fmt: skip
        self.Vec, self.Twist = t["geometry_msgs/msg/Vector3"], t["geometry_msgs/msg/Twist"]
        self.types = t

    def header(self, stamp: float, frame: str) -> Any:
        sec, nsec = stamp_parts(stamp)
        return self.Header(stamp=self.Time(sec=sec, nanosec=nsec), frame_id=frame)

    def pose(self, x: float, y: float, yaw: float) -> Any:
        qx, qy, qz, qw = quaternion_of(yaw)
        return self.Pose(position=self.Point(x=x, y=y, z=0.0), orientation=self.Quat(x=qx, y=qy, z=qz, w=qw))

    def image(self, stamp: float, rgb: np.ndarray) -> Any:
        h, w, _ = rgb.shape
        data = np.ascontiguousarray(rgb, dtype=np.uint8).reshape(-1)
        return self.types["sensor_msgs/msg/Image"](
            header=self.header(stamp, CAMERA_FRAME), height=h, width=w, encoding="rgb8",
            is_bigendian=0, step=3 * w, data=data,
        )  # fmt: skip

    def odometry(self, stamp: float, pose: np.ndarray, speed: np.ndarray) -> Any:
        t = self.types
        cov = np.zeros(36, dtype=np.float64)
        return t["nav_msgs/msg/Odometry"](
            header=self.header(stamp, ODOM_FRAME),
            child_frame_id=BASE_FRAME,
            pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=self.pose(*map(float, pose)), covariance=cov),
            twist=t["geometry_msgs/msg/TwistWithCovariance"](
                twist=self.twist(float(speed[0]), float(speed[1]), float(speed[2])), covariance=cov.copy()
            ),
        )

    def twist(self, vx: float, vy: float, wz: float) -> Any:
        return self.Twist(linear=self.Vec(x=vx, y=vy, z=0.0), angular=self.Vec(x=0.0, y=0.0, z=wz))

    def pose_stamped(self, stamp: float, x: float, y: float, yaw: float) -> Any:
        return self.types["geometry_msgs/msg/PoseStamped"](
            header=self.header(stamp, ODOM_FRAME), pose=self.pose(x, y, yaw)
        )

    def path(self, stamp: float, xy: np.ndarray) -> Any:
        poses = [self.pose_stamped(stamp, float(x), float(y), 0.0) for x, y in xy]
        return self.types["nav_msgs/msg/Path"](header=self.header(stamp, ODOM_FRAME), poses=poses)

    def twist_stamped(self, stamp: float, linear: tuple, angular: tuple) -> Any:
        twist = self.Twist(linear=self.Vec(*linear), angular=self.Vec(*angular))
        return self.types["geometry_msgs/msg/TwistStamped"](
            header=self.header(stamp, BASE_FRAME), twist=twist
        )

    def string(self, text: str) -> Any:
        return self.types["std_msgs/msg/String"](data=text)


class _McapOut:
    """A rosbag2 writer whose one ``.mcap`` file becomes ``tmp`` when its ``with`` block ends.

    ``tmp`` is ``compass.files.atomic_output``'s temporary, so the bag appears at its path
    complete or not at all; rosbags writes its folder (``<tmp>.d``) beside it meanwhile. A
    block that raises keeps nothing (``close(keep=False)``), and its error is the one raised.
    """

    def __init__(self, tmp: Path, kinds: tuple[str, ...], msgs: _Messages):
        from rosbags.rosbag2 import StoragePlugin, Writer

        self.tmp, self.msgs = tmp, msgs
        self.folder = tmp.with_name(tmp.name + ".d")
        self.writer = Writer(self.folder, version=9, storage_plugin=StoragePlugin.MCAP)
        try:
            self.writer.open()
            self.conns = {
                k: self.writer.add_connection(TOPICS[k], TYPES[k], typestore=msgs.ts) for k in kinds
            }
        except BaseException:
            self.close(keep=False)
            raise

    def __enter__(self) -> _McapOut:
        return self

    def __exit__(self, kind: type[BaseException] | None, *_: object) -> None:
        self.close(keep=kind is None)

    def write(self, kind: str, stamp: float, msg: Any) -> None:
        data = self.msgs.ts.serialize_cdr(msg, TYPES[kind])
        self.writer.write(self.conns[kind], int(round(stamp * 1e9)), data)

    def close(self, keep: bool = True) -> None:
        """Close the writer and (``keep``) move its ``.mcap`` file onto ``tmp``; the folder is removed.

        With ``keep=False`` (the recording failed) nothing is moved and a failure to close is
        ignored, so the recording's own error is the one raised.
        """
        try:
            self.writer.close()
            if keep:
                (mcap,) = self.folder.glob("*.mcap")
                mcap.replace(self.tmp)
        except Exception:
            if keep:
                raise
        finally:
            shutil.rmtree(self.folder, ignore_errors=True)


# ----------------------------------------------------------------------------- recording
@dataclass
class BagSummary:
    """What was written or replayed."""

    path: Path
    steps: int = 0
    episodes: int = 0
    stops: dict[str, int] = field(default_factory=dict)
    """Replay: stop reasons (their first words) and how often."""


def record_sim_bag(
    out: str | Path,
    embodiment: str,
    scene: str,
    steps: int,
    model: str | Path | None = None,
    seed: int = 0,
    progress: Callable[[int], None] | None = None,
) -> BagSummary:
    """Drive one robot ``steps`` control steps and write its bag to ``out`` (.mcap).

    ``model``: an exported ONNX model drives through ``Navigator`` (as ``compass play``);
    None: the teacher drives.
    """
    import torch

    from compass.eval.play import NavigatorPolicy, model_camera
    from compass.policies.closed_loop import TeacherPolicy
    from compass.sim.env import NavVecEnv
    from compass.sim.locomotion import integrate_pose
    from compass.sim.simcfg import CameraCfg, SimCfg

    out = Path(out)
    camera = CameraCfg(*model_camera(model)) if model is not None else CameraCfg()
    env = NavVecEnv(SimCfg(num_envs=1, embodiment=embodiment, scene=scene, camera=camera, seed=seed))
    policy: Any = NavigatorPolicy(env, model) if model is not None else TeacherPolicy(env)
    msgs = _Messages()
    summary = BagSummary(out)
    dt = env.cfg.dt
    kinds = ("image", "odom", "goal", "route", "cmd")
    with contextlib.closing(env), atomic_output(out) as tmp, _McapOut(tmp, kinds, msgs) as bag:
        obs, _ = env.reset()
        policy.reset(torch.ones(1, dtype=torch.bool))
        goal_sent: np.ndarray | None = None
        path_sent: np.ndarray | None = None
        for k in range(steps):
            t = (k + 1) * dt  # NavigatorPolicy's clock
            goal = env.goal[0].numpy().astype(np.float64)
            if goal_sent is None or not np.array_equal(goal, goal_sent):
                bag.write("goal", t - 0.002, msgs.pose_stamped(t - 0.002, *map(float, goal)))
                goal_sent = goal
                summary.episodes += 1
            path = env.planner.paths[0] if env.planner is not None else None
            if path is not None and path is not path_sent:
                bag.write("route", t - 0.001, msgs.path(t - 0.001, path))
                path_sent = path
            pose = env.pose[0].numpy().astype(np.float64)
            speed = obs["speed"][0].numpy().astype(np.float64)
            bag.write("odom", t, msgs.odometry(t, pose, speed))
            bag.write("image", t, msgs.image(t, obs["rgb"][0].numpy()))
            command = policy.act(obs)
            vx, vy, wz = (float(v) for v in command[0])
            bag.write("cmd", t, msgs.twist_stamped(t, (vx, vy, 0.0), (0.0, 0.0, wz)))
            # odometry runs at twice the camera's rate: half a step later, extrapolated
            ahead = integrate_pose(env.pose[:1], obs["speed"][:1], 0.5 * dt)[0].numpy()
            bag.write("odom", t + 0.5 * dt, msgs.odometry(t + 0.5 * dt, ahead, speed))
            obs, _, term, trunc, _ = env.step(command)
            done = term | trunc
            if bool(done[0]):
                policy.reset(done)
            summary.steps += 1
            if progress is not None:
                progress(k + 1)
    return summary


# ----------------------------------------------------------------------------- replay
def _read(path: Path) -> Iterator[tuple[str, float, Any]]:
    """(topic, log time s, message) of every message of the bag, in time order."""
    from rosbags.highlevel import AnyReader

    try:
        reader = AnyReader([path], default_typestore=_typestore())
        reader.open()
    except Exception as err:  # rosbags raises several types for unreadable files
        raise BagError(f"{path}: cannot read the bag ({type(err).__name__}: {err})") from None
    try:
        topics = {c.topic for c in reader.connections}
        for kind in ("image", "odom"):
            if TOPICS[kind] not in topics:
                raise BagError(
                    f"{path}: no '{TOPICS[kind]}' topic (topics: {', '.join(sorted(topics)) or 'none'})"
                )
        wanted = [
            c
            for c in reader.connections
            if c.topic in {TOPICS[k] for k in ("image", "odom", "goal", "route")}
        ]
        try:
            for conn, timestamp, raw in reader.messages(connections=wanted):
                yield conn.topic, timestamp * 1e-9, reader.deserialize(raw, conn.msgtype)
        except BagError:
            raise
        except Exception as err:
            raise BagError(f"{path}: the bag is truncated or corrupt ({type(err).__name__}: {err})") from None
    finally:
        reader.close()


def replay_bag(
    bag: str | Path,
    model: str | Path,
    out: str | Path,
    embodiment: str | None = None,
) -> BagSummary:
    """Feed ``bag`` through ``Navigator`` as the ROS 2 node does; write the commands to ``out``."""
    from compass.runtime import Command, Navigator, Status

    bag, out = Path(bag), Path(out)
    if not bag.exists():
        raise BagError(f"{bag}: no such bag")
    nav = Navigator(model, embodiment)
    msgs = _Messages()
    odom = OdometryBuffer()
    odom_frame: str | None = None
    summary = BagSummary(out)
    size = nav.info.image

    def emit(t: float, command: Command) -> None:
        writer.write("cmd", t, msgs.twist_stamped(t, *twist_values(command)))
        writer.write("status", t, msgs.string("ok" if command.ok else command.reason))
        summary.steps += 1
        if not command.ok:
            key = command.reason.split(":")[0]
            summary.stops[key] = summary.stops.get(key, 0) + 1

    with atomic_output(out) as tmp, _McapOut(tmp, ("cmd", "status"), msgs) as writer:
        for topic, _, msg in _read(bag):
            if topic == TOPICS["odom"]:
                reading = odometry(msg)
                odom.add(reading)
                odom_frame = reading.frame
            elif topic == TOPICS["goal"]:
                try:
                    nav.set_goal(pose_to_goal(msg))
                    summary.episodes += 1
                except ValueError:
                    pass  # the navigator now has no goal: its steps stop with the reason
            elif topic == TOPICS["route"]:
                try:
                    nav.set_route(path_to_route(msg, odom_frame))
                except ValueError:
                    pass  # rejected routes make the navigator stop until a valid one arrives
            else:
                t = stamp_seconds(msg.header)
                try:
                    rgb = (compressed_to_rgb if hasattr(msg, "format") else image_to_rgb)(msg, size)
                except MessageError as err:
                    emit(t, Command(0.0, 0.0, 0.0, Status.INVALID_INPUT, str(err)))
                    continue
                reading_at = odom.at(t)
                if reading_at is None:
                    emit(
                        t,
                        Command(0.0, 0.0, 0.0, Status.INVALID_INPUT, "odom: none at or before the image"),
                    )
                    continue
                emit(t, nav.step(rgb, reading_at.speed, reading_at.pose, t))
    return summary


def read_commands(path: str | Path, topic: str = TOPICS["cmd"]) -> tuple[np.ndarray, np.ndarray]:
    """(stamps (K,), commands (K, 3) vx, vy, wz) of the TwistStamped messages on ``topic``."""
    from rosbags.highlevel import AnyReader

    stamps, cmds = [], []
    with AnyReader([Path(path)], default_typestore=_typestore()) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, _, raw in reader.messages(connections=conns):
            msg: Any = reader.deserialize(raw, conn.msgtype)
            stamps.append(stamp_seconds(msg.header))
            cmds.append((msg.twist.linear.x, msg.twist.linear.y, msg.twist.angular.z))
    return np.array(stamps), np.array(cmds, dtype=np.float64).reshape(-1, 3)
