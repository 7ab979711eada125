"""Recorded vs replayed commands of a bag: a plot and the largest difference as JSON.

compass sim bag --model g1.onnx --embodiment g1 --scene office --out run.mcap
compass replay --bag run.mcap --model g1.onnx --embodiment g1 --out cmd.mcap
python benchmarks/plot_bag_replay.py --bag run.mcap --replay cmd.mcap --out docs/img/bag_replay_g1.png
"""

from __future__ import annotations

import argparse
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from compass.data.rosbag import read_commands  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bag", required=True, help="the recorded bag (its /cmd_vel drove the robot)")
    parser.add_argument("--replay", required=True, help="compass replay's output bag")
    parser.add_argument("--out", required=True, help="output .png")
    args = parser.parse_args()
    t_rec, rec = read_commands(args.bag)
    t_rep, rep = read_commands(args.replay)
    n = min(len(t_rec), len(t_rep))
    fig, axes = plt.subplots(2, 1, figsize=(8, 4.5), sharex=True)
    for ax, col, label in ((axes[0], 0, "vx (m/s)"), (axes[1], 2, "wz (rad/s)")):
        ax.plot(t_rec[:n], rec[:n, col], lw=3, alpha=0.4, label="recorded (drove the robot)")
        ax.plot(t_rep[:n], rep[:n, col], lw=1, color="k", label="replayed through Navigator")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[1].set_xlabel("bag time (s)")
    fig.suptitle("compass replay: /cmd_vel from the bag's images, odometry, goal and route")
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    diff = float(np.abs(rec[:n] - rep[:n]).max()) if n else None
    print(
        json.dumps(
            {"commands": n, "max_abs_diff": diff, "stamps_equal": bool(np.array_equal(t_rec[:n], t_rep[:n]))}
        )
    )


if __name__ == "__main__":
    main()
