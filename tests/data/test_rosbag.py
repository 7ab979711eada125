"""ROS 2 bags: the simulator writes what a robot publishes; replay through Navigator gives the same commands."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from compass.cli import main
from compass.config import to_dict
from compass.data.rosbag import BagError, _McapOut, _Messages, read_commands, record_sim_bag, replay_bag
from compass.export import export_onnx
from compass.models.world_model import BaseNavigator
from compass.policies.runs import save_checkpoint
from compass.train.config import ILCfg
from tests.conftest import TINY


@pytest.fixture(scope="module")
def model(tmp_path_factory) -> Path:
    """An exported (untrained, tiny) base policy: its commands are as good as any for replay."""
    import torch

    root = tmp_path_factory.mktemp("bag")
    torch.manual_seed(0)
    save_checkpoint(
        root / "base", 1, BaseNavigator(TINY), meta={"kind": "base", "config": to_dict(ILCfg(model=TINY))}
    )
    return export_onnx(root / "base", root / "base.onnx", "g1")


@pytest.fixture(scope="module")
def bag(model, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("bag") / "run.mcap"
    record_sim_bag(out, "g1", "office", steps=40, model=model, seed=2)  # what it holds: the test below
    return out


def test_a_sim_bag_holds_what_a_robot_publishes(bag):
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        frames = {}
        for conn, _, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            frames.setdefault(conn.topic, msg.header.frame_id)
    assert types == {
        "/camera/image_raw": "sensor_msgs/msg/Image",
        "/odom": "nav_msgs/msg/Odometry",
        "/goal_pose": "geometry_msgs/msg/PoseStamped",
        "/route": "nav_msgs/msg/Path",
        "/cmd_vel": "geometry_msgs/msg/TwistStamped",
    }
    assert counts["/camera/image_raw"] == counts["/cmd_vel"] == 40
    assert counts["/odom"] == 80  # odometry at twice the camera's rate
    assert frames["/odom"] == frames["/route"] == frames["/goal_pose"] == "odom"
    assert frames["/camera/image_raw"] == "camera"


def test_replaying_a_sim_bag_gives_the_commands_that_drove_the_robot(bag, model, tmp_path):
    out = tmp_path / "cmd.mcap"
    summary = replay_bag(bag, model, out, "g1")
    assert summary.steps == 40 and summary.stops == {}
    t_rec, recorded = read_commands(bag)
    t_rep, replayed = read_commands(out)
    assert np.array_equal(t_rec, t_rep)  # stamped as the images
    assert np.abs(recorded).max() > 0.01  # the robot moved
    np.testing.assert_allclose(replayed, recorded, atol=1e-5)


def _bag(tmp_path: Path, kinds: tuple[str, ...], write) -> Path:
    out = tmp_path / "made.mcap"
    msgs = _Messages()
    bag = _McapOut(out, kinds, msgs)
    write(bag, msgs)
    bag.close()
    return out


def test_bad_bags_give_one_line_errors_or_stop_commands_with_reasons(model, tmp_path, capsys):
    odom_only = _bag(
        tmp_path, ("odom",), lambda b, m: b.write("odom", 0.1, m.odometry(0.1, np.zeros(3), np.zeros(3)))
    )
    with pytest.raises(BagError, match="no '/camera/image_raw' topic"):
        replay_bag(odom_only, model, tmp_path / "a.mcap")

    def bad_frames(b, m):
        b.write("goal", 0.05, m.pose_stamped(0.05, 2.0, 0.0, 0.0))
        b.write("odom", 0.1, m.odometry(0.1, np.zeros(3), np.zeros(3)))
        img = m.image(0.1, np.zeros((32, 48, 3), np.uint8))
        img.encoding = "16UC1"
        b.write("image", 0.1, img)
        for t, stamp in ((0.2, 0.2), (0.3, 0.15)):  # the second image is stamped before the first
            b.write("image", t, m.image(stamp, np.zeros((32, 48, 3), np.uint8)))

    summary = replay_bag(_bag(tmp_path, ("goal", "odom", "image"), bad_frames), model, tmp_path / "b.mcap")
    assert summary.steps == 3
    assert set(summary.stops) == {"image.encoding", "stamp"}
    truncated = tmp_path / "cut.mcap"
    data = Path(odom_only).read_bytes()
    truncated.write_bytes(data[: len(data) // 2])
    assert (
        main(["replay", "--bag", str(truncated), "--model", str(model), "--out", str(tmp_path / "c.mcap")])
        == 2
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and ("cannot read the bag" in err[0] or "truncated" in err[0]), err
    assert not (tmp_path / "c.mcap").exists()
