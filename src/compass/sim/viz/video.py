"""Rollout videos and images: frames of camera and a robot-following map, written atomically.

``VideoFrames`` redraws only what moves (blitting over a cached background);
``record_video`` rolls a policy out and encodes one frame per step as .mp4 or .gif.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path

import imageio.v3 as iio
import imageio_ffmpeg
import numpy as np
import torch
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image

from compass.files import VIDEO_SUFFIXES, atomic_output
from compass.sim.env import NavVecEnv
from compass.sim.viz.drawing import TopDownMap, canvas_rgb
from compass.sim.viz.scripted import Obs, Policy


def _follow_window(
    centre: np.ndarray, extent: tuple[float, float, float, float], size: float
) -> tuple[float, float, float, float]:
    """A ``size`` m square around ``centre``, shifted inside ``extent`` where it fits."""
    window = []
    for axis, (lo, hi) in enumerate(((extent[0], extent[1]), (extent[2], extent[3]))):
        start = (lo + hi - size) / 2 if hi - lo <= size else centre[axis] - size / 2
        start = float(np.clip(start, min(lo, hi - size), max(lo, hi - size)))
        window += [start, start + size]
    return window[0], window[1], window[2], window[3]


class VideoFrames:
    """Composes small frames (camera RGB + a robot-following map), redrawing only what moves."""

    def __init__(self, env: NavVecEnv, env_id: int = 0, size_px: tuple[int, int] = (640, 320)):
        self.env, self.env_id = env, env_id
        self.fig = Figure(figsize=(size_px[0] / 100, size_px[1] / 100), dpi=100)
        self.canvas = FigureCanvasAgg(self.fig)
        ax_cam = self.fig.add_axes((0.01, 0.02, 0.56, 0.86))
        ax_map = self.fig.add_axes((0.59, 0.02, 0.40, 0.86))
        for ax in (ax_cam, ax_map):
            ax.set_xticks([])
            ax.set_yticks([])
        self.camera = ax_cam.imshow(
            np.zeros((env.cfg.camera.height, env.cfg.camera.width, 3), np.uint8), animated=True
        )
        self.map = TopDownMap(ax_map, env, fov_reach=2.5, animated=True)
        self.window_size = max(8.0, env.cfg.goal_max_distance + 5.0)
        self.status = self.fig.text(0.01, 0.94, "", fontsize=8, va="center", animated=True)
        self.event = self.fig.text(0.99, 0.94, "", fontsize=8, va="center", ha="right",
                                   weight="bold", animated=True)  # fmt: skip
        self._background: object | None = None

    def _recentre(self, obs: Obs) -> None:
        """Full redraw with the map window around robot and goal; keeps it for blitting."""
        i = self.env_id
        centre = 0.5 * (obs["pose"][i, :2] + obs["goal"][i, :2]).double().numpy()
        x0, x1, y0, y1 = _follow_window(centre, self.map.full_extent(), self.window_size)
        self.map.ax.set_xlim(x0, x1)
        self.map.ax.set_ylim(y0, y1)
        self.canvas.draw()
        self._background = self.canvas.copy_from_bbox(self.fig.bbox)

    def _needs_recentre(self, obs: Obs, new_episode: bool) -> bool:
        if self._background is None or new_episode:
            return True
        (x0, x1), (y0, y1) = self.map.ax.get_xlim(), self.map.ax.get_ylim()
        margin = 1.0 + self.env.embodiment.footprint.circumscribed_radius
        for key in ("pose", "goal"):
            x, y = obs[key][self.env_id, :2].tolist()
            if not (x0 + margin <= x <= x1 - margin and y0 + margin <= y <= y1 - margin):
                return True
        return False

    def frame(self, obs: Obs, status: str, event: str = "", new_episode: bool = False) -> np.ndarray:
        """(H, W, 3) uint8 frame of ``obs``."""
        changed = self.map.set_instance(int(self.env.instance[self.env_id]))
        if changed or self._needs_recentre(obs, new_episode):
            self._recentre(obs)
        self.canvas.restore_region(self._background)
        if "rgb" in obs:
            self.camera.set_data(obs["rgb"][self.env_id].numpy())
        self.map.update(obs, self.env_id)
        self.status.set_text(status)
        self.event.set_text(event)
        self.event.set_color("green" if event.startswith("success") else "firebrick")
        for artist in [self.camera, *self.map.artists, self.status, self.event]:
            self.fig.draw_artist(artist)
        return canvas_rgb(self.canvas)


def save_png(image: np.ndarray, path: str | Path) -> None:
    """Write an RGB uint8 image as PNG, atomically."""
    with atomic_output(path) as tmp:
        iio.imwrite(tmp, image, extension=".png")


def rollout_frames(env: NavVecEnv, policy: Policy, steps: int) -> Iterator[np.ndarray]:
    """Reset ``env`` and yield one frame of env 0 per step, before each command is applied."""
    frames = VideoFrames(env)
    obs, _ = env.reset()
    episode, event, event_frames, new_episode = 1, "", 0, True
    for t in range(steps):
        dist = float(torch.linalg.norm(obs["goal"][0, :2] - obs["pose"][0, :2]))
        speed = round(float(obs["speed"][0, 0]), 2) + 0.0  # no "-0.00"
        scene = env.instances[int(env.instance[0])].scene.name
        status = (
            f"{scene} | {env.embodiment.name} | episode {episode} | step {t} | "
            f"goal {dist:.1f} m | v {speed:.2f} m/s"
        )
        yield frames.frame(obs, status, event if event_frames else "", new_episode)
        event_frames = max(0, event_frames - 1)
        obs, _, _, _, infos = env.step(policy(obs, env))
        new_episode = "episode" in infos and bool((infos["episode"]["env_ids"] == 0).any())
        if new_episode:
            name = next(k for k in ("success", "collision", "fall", "time_outs") if infos[k][0])
            event, event_frames = f"{name.replace('_', ' ')} (episode {episode})", 8
            episode += 1


def write_video(frames: Iterable[np.ndarray], path: str | Path, fps: int = 10) -> None:
    """Encode equal-sized RGB uint8 frames as .mp4 (H.264) or .gif by suffix, atomically."""
    path = Path(path)
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise ValueError(f"video output must end in .mp4 or .gif, got '{path.name}'")
    with atomic_output(path) as tmp:
        if path.suffix.lower() == ".gif":
            images = [Image.fromarray(f).quantize(colors=256) for f in frames]
            if not images:
                raise ValueError("no frames to write")
            first, *rest = images
            first.save(tmp, save_all=True, append_images=rest, duration=round(1000 / fps), loop=0)
            return
        writer = None
        try:
            for frame in frames:
                if writer is None:
                    size = (frame.shape[1], frame.shape[0])
                    writer = imageio_ffmpeg.write_frames(
                        str(tmp), size, fps=fps, codec="libx264", quality=7, macro_block_size=16
                    )
                    writer.send(None)
                writer.send(np.ascontiguousarray(frame))
            if writer is None:
                raise ValueError("no frames to write")
        finally:
            if writer is not None:
                writer.close()


def record_video(env: NavVecEnv, policy: Policy, steps: int, out_path: str | Path, fps: int = 10) -> Path:
    """Roll ``policy`` out for ``steps`` steps from a reset; write one frame per step.

    The suffix of ``out_path`` picks the format: ``.mp4`` (H.264 via imageio-ffmpeg) or
    ``.gif``. Nothing is left at ``out_path`` if anything fails.
    """
    out_path = Path(out_path)
    if out_path.suffix.lower() not in VIDEO_SUFFIXES:
        raise ValueError(f"video output must end in .mp4 or .gif, got '{out_path.name}'")
    if steps < 1 or fps < 1:
        raise ValueError("steps and fps must be >= 1")
    write_video(rollout_frames(env, policy, steps), out_path, fps)
    return out_path
